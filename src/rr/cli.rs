//! The command-line side of rerun logging: the `simulate` flags
//! ([`RecordArgs`]) and the `srcbot rrd …` commands ([`RrdCommand`]), kept
//! here so that the binary's `cli` module only wires them in.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::read::Recording;
use super::{DEFAULT_LOG_EVERY, Recorder, RecorderOptions, RrError, Target, paths};

/// `simulate` flags that log the run to rerun.
#[derive(clap::Args, Clone, Debug, Default, PartialEq)]
pub struct RecordArgs {
    /// Save a rerun recording (.rrd) of the run.
    #[arg(long, value_name = "FILE")]
    pub rrd: Option<PathBuf>,
    /// Stream the run to a running rerun viewer.
    #[arg(long)]
    pub rerun: bool,
    /// Viewer address for --rerun (default rerun+http://127.0.0.1:9876/proxy).
    #[arg(long, value_name = "URL")]
    pub rerun_url: Option<String>,
    /// Log one frame per this much simulated time, s (default 0.01).
    #[arg(long, value_name = "S")]
    pub log_every: Option<f64>,
}

impl RecordArgs {
    /// The recorder these flags ask for, `None` without `--rrd`/`--rerun`.
    /// `--rerun-url` alone implies `--rerun`.
    pub fn recorder(&self) -> Result<Option<Recorder>, RrError> {
        let mut targets = Vec::new();
        if let Some(p) = &self.rrd {
            targets.push(Target::File(p.clone()));
        }
        if self.rerun || self.rerun_url.is_some() {
            targets.push(Target::Viewer(self.rerun_url.clone()));
        }
        if targets.is_empty() {
            return Ok(None);
        }
        let options = RecorderOptions {
            log_every: self.log_every.unwrap_or(DEFAULT_LOG_EVERY),
            ..RecorderOptions::default()
        };
        Recorder::new(&targets, options).map(Some)
    }

    /// Sim steps between observations so that both the CSV (every
    /// `csv_every` steps) and the logger (every `log_every` s at `dt`) get
    /// theirs: the gcd of the two step counts.
    /// `None`: no CSV is written.
    pub fn sample_every(&self, csv_every: Option<u64>, dt: f64) -> u64 {
        let log_every = self.log_every.unwrap_or(DEFAULT_LOG_EVERY);
        let k = if log_every > 0.0 && dt > 0.0 {
            ((log_every / dt).round() as u64).max(1)
        } else {
            1
        };
        csv_every.map_or(k, |c| gcd(c.max(1), k))
    }
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 { a } else { gcd(b, a % b) }
}

/// `srcbot rrd …`: read recordings.
#[derive(clap::Subcommand, Clone, Debug, PartialEq)]
pub enum RrdCommand {
    /// Print a recording's entities and time range.
    Info {
        /// The .rrd file.
        file: PathBuf,
    },
    /// Write the logged tip trajectory as CSV: t (s), step, x, y, z (m, world).
    Tip {
        /// The .rrd file.
        file: PathBuf,
        /// Output CSV.
        #[arg(long)]
        out: PathBuf,
        /// Entity root of the robot.
        #[arg(long, default_value = paths::DEFAULT_ROOT)]
        root: String,
    },
}

impl RrdCommand {
    /// Runs the command, printing to `out`.
    pub fn run(&self, out: &mut impl Write) -> Result<(), RrError> {
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |e: std::io::Error| RrError::Write {
                path,
                reason: e.to_string(),
            }
        };
        let stdout = Path::new("<stdout>");
        match self {
            RrdCommand::Info { file } => {
                let rec = Recording::open(file)?;
                let entities = rec.entity_paths();
                writeln!(
                    out,
                    "{}: {} recording(s), {} entities",
                    file.display(),
                    rec.num_recordings(),
                    entities.len()
                )
                .map_err(io(stdout))?;
                match (rec.time_range(paths::SIM_TIME), rec.time_range(paths::STEP)) {
                    (Some((a, b)), steps) => {
                        let steps = steps
                            .map(|(s0, s1)| format!(", steps {s0} .. {s1}"))
                            .unwrap_or_default();
                        writeln!(
                            out,
                            "  {}: {} .. {} s{steps}",
                            paths::SIM_TIME,
                            a as f64 / 1e9,
                            b as f64 / 1e9
                        )
                    }
                    (None, _) => writeln!(out, "  no data on the {} timeline", paths::SIM_TIME),
                }
                .map_err(io(stdout))?;
                for e in entities {
                    writeln!(out, "  /{e}").map_err(io(stdout))?;
                }
                Ok(())
            }
            RrdCommand::Tip {
                file,
                out: csv,
                root,
            } => {
                crate::files::check_not_input(csv, &[file.as_path()]).map_err(|e| {
                    RrError::Write {
                        path: csv.clone(),
                        reason: e.to_string(),
                    }
                })?;
                let rec = Recording::open(file)?;
                let tip = paths::RobotPaths::new(root)?.tip();
                let samples = rec.scalars(&tip);
                if samples.is_empty() {
                    return Err(RrError::Read {
                        path: file.clone(),
                        reason: format!("no tip scalars at /{tip}"),
                    });
                }
                let write = |w: &mut dyn Write| {
                    let mut csv = crate::csvio::Writer::new(w);
                    csv.names(&["t", "step", "x", "y", "z"])?;
                    for s in &samples {
                        let step = s.step.map(|k| k as f64);
                        let row = [Some(s.t), step]
                            .into_iter()
                            .chain(s.values.iter().map(|&x| Some(x)));
                        csv.values(row)?;
                    }
                    csv.into_inner().map(|_| ())
                };
                crate::files::write_atomic(csv, &[file.as_path()], write).map_err(|e| {
                    RrError::Write {
                        path: csv.clone(),
                        reason: match e {
                            crate::files::OutputError::Io { err, .. } => err.to_string(),
                            other => other.to_string(),
                        },
                    }
                })?;
                writeln!(
                    out,
                    "{}: wrote {} tip samples to {}",
                    file.display(),
                    samples.len(),
                    csv.display()
                )
                .map_err(io(stdout))?;
                Ok(())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sampling_serves_both_csv_and_logger() {
        let a = RecordArgs::default();
        // 10 ms at 1 ms is every 10 steps; CSV every step: 1.
        assert_eq!(a.sample_every(Some(1), 1e-3), 1);
        assert_eq!(a.sample_every(Some(10), 1e-3), 10);
        assert_eq!(a.sample_every(Some(4), 1e-3), 2);
        assert_eq!(a.sample_every(Some(100), 1e-3), 10);
        assert_eq!(a.sample_every(None, 1e-3), 10);
        // A period shorter than dt logs every step.
        let fine = RecordArgs {
            log_every: Some(1e-4),
            ..RecordArgs::default()
        };
        assert_eq!(fine.sample_every(Some(7), 1e-3), 1);
    }
}
