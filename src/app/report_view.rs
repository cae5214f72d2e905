//! A discrepancy report opened in the app (`srcbot app --report DIR`): the
//! folder `srcbot discrepancy --out DIR` writes holds the run's scenario
//! (`scenario.toml`, the nominal model), the measured run it was given
//! (`measured.csv`), the verdict (`summary.json`) and the augmented model
//! (`augmented.toml`). The panel switches the sim between the nominal and the
//! augmented model (the sim thread re-simulates the chosen one up to the
//! current time), and shows the chosen effects and their parameters.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::Deserialize;

use super::comparator::MeasuredRun;
use crate::sim::Scenario;

/// Which model the sim runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelChoice {
    /// The scenario as given to the workflow.
    Nominal,
    /// The scenario with the `[effects]` the workflow found.
    Augmented,
}

/// The part of `summary.json` the panel shows.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
pub struct ReportSummary {
    /// `agrees`, `explained` or `unexplained`.
    pub verdict_kind: String,
    /// The verdict in words.
    pub verdict: String,
    /// The effects named, strongest first.
    #[serde(default)]
    pub effects: Vec<String>,
    /// Fitted parameters by name (SI units).
    #[serde(default)]
    pub parameters: serde_json::Map<String, serde_json::Value>,
    /// Their 95% half-widths.
    #[serde(default)]
    pub ci95: serde_json::Map<String, serde_json::Value>,
    /// Judging-window gap, nominal and augmented, in the report's unit (mm
    /// for guider positions).
    #[serde(default)]
    pub gap_before_mm: f64,
    #[serde(default)]
    pub gap_after_mm: f64,
    /// Where the nominal model first leaves the noise, s, and on which
    /// channel (absent: it stays at the noise).
    #[serde(default)]
    pub onset_s: Option<f64>,
    #[serde(default)]
    pub onset_channel: Option<String>,
    /// The blocks between input events, each explained or not.
    #[serde(default)]
    pub blocks: Vec<BlockSummary>,
    /// A set that explains the run's start only, and its window.
    #[serde(default)]
    pub explains_until: Option<WindowSummary>,
}

/// A block of the report's table, as the panel shows it.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
pub struct BlockSummary {
    /// Start and end, s.
    pub t0: f64,
    pub t1: f64,
    /// Whether the model after the effects holds there.
    pub explained: bool,
}

/// The window a partial set explains, as the panel shows it.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
pub struct WindowSummary {
    /// The effects of the set.
    pub effects: Vec<String>,
    /// The window, s.
    pub t0: f64,
    pub t1: f64,
}

impl ReportSummary {
    /// The blocks the model does not explain, s.
    pub fn unexplained(&self) -> Vec<(f64, f64)> {
        self.blocks
            .iter()
            .filter(|b| !b.explained)
            .map(|b| (b.t0, b.t1))
            .collect()
    }
}

/// A report that cannot be opened: the file and what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct ReportError(pub String);

/// A loaded report.
#[derive(Clone, Debug)]
pub struct ReportView {
    /// The report folder.
    pub dir: PathBuf,
    /// `scenario.toml`: the nominal model and the run's inputs.
    pub nominal: Scenario,
    /// `augmented.toml`.
    pub augmented: Scenario,
    /// `measured.csv`.
    pub run: Arc<MeasuredRun>,
    /// `summary.json`.
    pub summary: ReportSummary,
    /// The model the sim runs now.
    pub model: ModelChoice,
}

/// The files of a report folder, in the order they are read.
pub const REPORT_FILES: [&str; 4] = [
    "scenario.toml",
    "augmented.toml",
    "measured.csv",
    "summary.json",
];

impl ReportView {
    /// Reads the report in `dir`.
    pub fn load(dir: &Path) -> Result<ReportView, ReportError> {
        if !dir.is_dir() {
            return Err(ReportError(format!(
                "{}: not a folder: expected the folder `srcbot discrepancy --out DIR` wrote",
                dir.display()
            )));
        }
        for f in REPORT_FILES {
            if !dir.join(f).is_file() {
                return Err(ReportError(format!(
                    "{}: missing: expected a report folder holding {} (written by `srcbot discrepancy --out`)",
                    dir.join(f).display(),
                    REPORT_FILES.join(", ")
                )));
            }
        }
        // Written by the workflow with the run's own duration, which may
        // have cut the schedule (`--duration`, Python's `duration`).
        let scenario = |name: &str| {
            Scenario::load_overridden(&dir.join(name)).map_err(|e| ReportError(e.to_string()))
        };
        let nominal = scenario("scenario.toml")?;
        let augmented = scenario("augmented.toml")?;
        if augmented.robot.guiders != nominal.robot.guiders {
            return Err(ReportError(format!(
                "{}: {} guiders, but scenario.toml has {}: expected the same robot",
                dir.join("augmented.toml").display(),
                augmented.robot.guiders,
                nominal.robot.guiders
            )));
        }
        let run = MeasuredRun::load(&dir.join("measured.csv"), nominal.robot.guiders)
            .map_err(|e| ReportError(e.to_string()))?;
        let path = dir.join("summary.json");
        let text = std::fs::read_to_string(&path)
            .map_err(|e| ReportError(format!("{}: cannot read: {e}", path.display())))?;
        let summary: ReportSummary = serde_json::from_str(&text).map_err(|e| {
            ReportError(format!(
                "{}:{}:{}: {e}: expected the summary.json `srcbot discrepancy` writes",
                path.display(),
                e.line(),
                e.column()
            ))
        })?;
        Ok(ReportView {
            dir: dir.to_path_buf(),
            nominal,
            augmented,
            run: Arc::new(run),
            summary,
            model: ModelChoice::Nominal,
        })
    }

    /// The scenario of `choice`.
    pub fn scenario(&self, choice: ModelChoice) -> &Scenario {
        match choice {
            ModelChoice::Nominal => &self.nominal,
            ModelChoice::Augmented => &self.augmented,
        }
    }

    /// The panel: the verdict, the effects and their parameters, and the
    /// model switch. Returns the model the user chose, when it changed.
    pub fn ui(&mut self, ui: &mut egui::Ui) -> Option<ModelChoice> {
        let s = &self.summary;
        ui.label(format!("{}", self.dir.display()));
        ui.label(egui::RichText::new(&s.verdict).strong());
        if s.effects.is_empty() {
            ui.label("no effect named: augmented.toml is the nominal model");
        } else {
            ui.label(format!("effects: {}", s.effects.join(", ")));
        }
        if !s.parameters.is_empty() {
            egui::Grid::new("report_params")
                .striped(true)
                .show(ui, |ui| {
                    for (name, v) in &s.parameters {
                        ui.monospace(name);
                        let ci = s
                            .ci95
                            .get(name)
                            .map(|c| format!(" +/- {}", json_num(c)))
                            .unwrap_or_default();
                        ui.monospace(format!("{}{ci}", json_num(v)));
                        ui.end_row();
                    }
                });
        }
        ui.label(format!(
            "report's judging-window gap: {:.2} mm nominal, {:.2} mm augmented",
            s.gap_before_mm, s.gap_after_mm
        ));
        match (&s.onset_s, &s.onset_channel) {
            (Some(t), Some(c)) => ui.label(format!(
                "onset: the nominal model leaves the noise at {t:.3} s on {c}"
            )),
            _ => ui.label("onset: none, the nominal model stays at the noise"),
        };
        if let Some(w) = &s.explains_until {
            ui.label(format!(
                "{} explains {:.3}–{:.3} s; unexplained after",
                w.effects.join(" + "),
                w.t0,
                w.t1
            ));
        }
        let bad = s.unexplained();
        if !bad.is_empty() {
            let list: Vec<String> = bad
                .iter()
                .map(|(a, b)| format!("{a:.2}–{b:.2} s"))
                .collect();
            ui.label(format!(
                "unexplained windows (red in the residual plot): {}",
                list.join(", ")
            ));
        }
        let mut choice = self.model;
        ui.horizontal(|ui| {
            ui.label("model");
            ui.selectable_value(&mut choice, ModelChoice::Nominal, "nominal");
            ui.selectable_value(&mut choice, ModelChoice::Augmented, "augmented");
        });
        if choice != self.model {
            self.model = choice;
            Some(choice)
        } else {
            None
        }
    }
}

fn json_num(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Number(n) => n.as_f64().map_or(n.to_string(), significant),
        serde_json::Value::Array(a) => format!(
            "[{}]",
            a.iter().map(json_num).collect::<Vec<_>>().join(", ")
        ),
        other => other.to_string(),
    }
}

/// `x` to 4 significant digits (the panel's numbers; the file keeps all):
/// [`crate::text::Num::Sig4Wide`].
fn significant(x: f64) -> String {
    crate::text::fmt(x, crate::text::Num::Sig4Wide)
}
