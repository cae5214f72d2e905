//! The app's outputs checked against its inputs before the session starts:
//! no output replaces an input, no two outputs share a path, and an export
//! folder never holds an input.

use std::path::{Path, PathBuf};

use super::AppOptions;

/// The files `--export-measured DIR` writes into DIR.
pub const EXPORT_FILES: [&str; 3] = ["scenario.toml", "measured.csv", "telemetry.csv"];

/// Refuses, before anything runs or is written, outputs of `opts` that would
/// replace an input or each other. `screenshots` are the script's
/// screenshot paths; `plant` is the plant file named by `--plant` or by a
/// `plant=` in `--hardware`.
pub fn check(
    opts: &AppOptions,
    screenshots: &[PathBuf],
    plant: Option<&Path>,
) -> Result<(), crate::files::OutputClash> {
    let mut inputs: Vec<(String, PathBuf)> = Vec::new();
    let mut add = |flag: &str, p: Option<&Path>| {
        if let Some(p) = p {
            inputs.push((flag.to_owned(), p.to_path_buf()));
        }
    };
    if crate::sim::scenario::builtin(&opts.scenario).is_none() && opts.report.is_none() {
        add("the scenario", Some(Path::new(&opts.scenario)));
    }
    add("--script", opts.script.as_deref());
    add("--replay", opts.replay.as_deref());
    add("--measured", opts.measured.as_deref());
    add("--hardware-config", opts.hardware_config.as_deref());
    add("--plant", plant);
    add("--report", opts.report.as_deref());
    // A tracker file that the emulated camera writes (--plant-tracker) is
    // that output read back, not an input of its own.
    if let Some(t) = &opts.tracker
        && !t.starts_with("udp://")
        && opts
            .plant_tracker
            .as_deref()
            .is_none_or(|p| crate::files::identity(p) != crate::files::identity(Path::new(t)))
    {
        add("--tracker", Some(Path::new(t)));
    }
    // Each file of a report folder is an input too.
    if let Some(dir) = &opts.report
        && let Ok(entries) = std::fs::read_dir(dir)
    {
        for e in entries.flatten() {
            inputs.push(("--report".to_owned(), e.path()));
        }
    }
    let mut files: Vec<(String, PathBuf)> = Vec::new();
    let mut out = |flag: &str, p: Option<&Path>| {
        if let Some(p) = p {
            files.push((flag.to_owned(), p.to_path_buf()));
        }
    };
    out("--trajectory-out", opts.trajectory_out.as_deref());
    out("--session-out", opts.session_out.as_deref());
    out("--rrd", opts.record.rrd.as_deref());
    out("--plant-tracker", opts.plant_tracker.as_deref());
    // A script may take several screenshots into one file (the last one
    // stays): one output.
    let mut shots: Vec<&PathBuf> = Vec::new();
    for s in screenshots {
        if !shots
            .iter()
            .any(|x| crate::files::identity(x) == crate::files::identity(s))
        {
            shots.push(s);
        }
    }
    for s in shots {
        out("the script's screenshot", Some(s));
    }
    let mut folders: Vec<(String, PathBuf)> = Vec::new();
    if let Some(d) = &opts.export_measured {
        folders.push(("--export-measured".to_owned(), d.clone()));
        for name in EXPORT_FILES {
            files.push(("--export-measured".to_owned(), d.join(name)));
        }
    }
    crate::files::check_outputs(&as_refs(&files), &as_refs(&folders), &as_refs(&inputs))
}

fn as_refs(v: &[(String, PathBuf)]) -> Vec<(&str, &Path)> {
    v.iter().map(|(f, p)| (f.as_str(), p.as_path())).collect()
}
