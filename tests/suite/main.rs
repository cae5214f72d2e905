//! The integration tests, as modules of one test binary (one link of the
//! whole stack instead of one per file). Each module is one area; run one
//! with `cargo test --release --test suite -- MODULE::`.

mod app_measured;
mod app_replay;
mod app_smoke;
mod app_ui;
mod architecture;
mod discrepancy_discovery;
mod discrepancy_effects;
mod discrepancy_encoders;
mod discrepancy_files;
mod discrepancy_tpu;
mod discrepancy_workflow;
mod effects_terms;
mod effects_tpu;
mod fuzz_cli;
mod hw_bridge;
mod hw_cli;
mod hw_codec;
mod hw_config;
mod hw_emulator;
mod hw_loop;
mod hw_runner;
mod loop_e2e;
mod render_compare;
mod render_snapshots;
mod rerun_cli;
mod rerun_recording;
mod rerun_server;
mod robot_files;
mod sim_files;
mod sim_physics;
mod snapshots_sim;
