//! `srcbot snapshot`: the robot at a time, rendered offscreen to a PNG.

use anyhow::Result;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct SnapshotArgs {
    /// Built-in scenario name or a TOML file.
    scenario: String,
    /// Simulated time of the image, s.
    #[arg(long, default_value_t = 0.0)]
    time: f64,
    /// Output PNG.
    #[arg(long)]
    out: PathBuf,
    /// Image size WIDTHxHEIGHT in pixels (default 800x600).
    #[arg(long, value_parser = srcbot::viz::parse_size)]
    size: Option<(u32, u32)>,
    /// Camera yaw,pitch,distance (degrees, degrees, metres).
    #[arg(long, value_parser = srcbot::viz::parse_camera, allow_hyphen_values = true)]
    camera: Option<srcbot::viz::CameraArg>,
}

/// Renders the snapshot and prints what was written; a time past the
/// scenario's end is a note on stderr.
pub fn snapshot(a: SnapshotArgs) -> Result<()> {
    let SnapshotArgs {
        scenario,
        time,
        out,
        size,
        camera,
    } = a;
    let r = srcbot::viz::snapshot(&scenario, time, &out, size, camera)?;
    if let Some(end) = r.past_end {
        eprintln!(
            "note: t = {} s is after the scenario's end ({} s): its last inputs were held from there",
            srcbot::text::num(time),
            srcbot::text::num(end)
        );
    }
    srcbot::outln!(
        "{}: t = {} s, {}x{} px, wrote {} (adapter: {})",
        r.scenario,
        r.time,
        r.size.0,
        r.size.1,
        r.out.display(),
        r.adapter
    )?;
    Ok(())
}
