//! The report of a workflow run: `report.md`, `summary.json`, PNG plots
//! (`tracks.png`, `residuals.png`, `exposure.png`) and `augmented.toml` (the
//! scenario with the chosen effects as `[effects]` keys). The three runs
//! (measured, nominal, augmented) are also available as plain data,
//! [`ReportRuns`], for other sinks (e.g. a rerun `.rrd`).

use super::analysis::{ClassGap, GuiderGap, velocity};
use super::library::{self, Exposure};
use super::measured::{Measured, Quantity};
use super::plot::{self, Panel, Series, Style};
use super::workflow::{Candidate, Outcome};
use crate::sim::Scenario;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

/// The measured, nominal and augmented runs side by side, per observed guider,
/// at the measured times.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReportRuns {
    /// Sample times, s.
    pub times: Vec<f64>,
    /// Observed guiders, 1-based.
    pub guiders: Vec<usize>,
    /// `measured[g][k]`: guider `guiders[g]` at `times[k]`, [x, y, z] in m,
    /// `None` per axis where not measured.
    pub measured: Vec<Vec<[Option<f64>; 3]>>,
    /// The nominal model, same layout, m.
    pub nominal: Vec<Vec<[f64; 3]>>,
    /// The augmented model, same layout, m.
    pub augmented: Vec<Vec<[f64; 3]>>,
    /// Start of the held-out window, s.
    pub holdout_from: f64,
}

impl ReportRuns {
    pub fn new(m: &Measured, out: &Outcome) -> Self {
        let guiders = m.guiders();
        let mut measured = Vec::new();
        let mut nominal = Vec::new();
        let mut augmented = Vec::new();
        for &g in &guiders {
            let mut mg = vec![[None; 3]; m.times.len()];
            for c in m
                .channels
                .iter()
                .filter(|c| c.guider == g && c.quantity.is_position())
            {
                for (k, v) in c.values.iter().enumerate() {
                    mg[k][c.quantity.index()] = *v;
                }
            }
            measured.push(mg);
            let pick = |p: &super::predict::Prediction| {
                p.iter()
                    .map(|s| [s[g - 1][0], s[g - 1][1], s[g - 1][2]])
                    .collect::<Vec<_>>()
            };
            nominal.push(pick(&out.nominal));
            augmented.push(pick(&out.augmented));
        }
        Self {
            times: m.times.clone(),
            guiders,
            measured,
            nominal,
            augmented,
            holdout_from: out.split,
        }
    }
}

/// The `summary.json` of a report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// The first effect added, or null when none was found.
    pub effect: Option<String>,
    /// Every effect added, in order.
    pub effects: Vec<String>,
    /// Fitted parameters of the added effects, by `[effects]` key (SI units).
    pub parameters: serde_json::Map<String, serde_json::Value>,
    /// 95% half-widths of those parameters.
    pub ci95: serde_json::Map<String, serde_json::Value>,
    /// Held-out RMSE of the observed guiders, nominal and augmented, mm.
    pub gap_before_mm: f64,
    pub gap_after_mm: f64,
    /// Training RMSE, nominal and augmented, mm.
    pub train_before_mm: f64,
    pub train_after_mm: f64,
    pub verdict: String,
    /// Effects that explain the data about as well as the chosen one.
    pub ambiguous_with: Vec<String>,
    /// The first round's candidates, best first.
    pub candidates: Vec<Candidate>,
    /// Later rounds' candidates.
    pub later_rounds: Vec<Vec<Candidate>>,
    pub noise_pos_m: f64,
    pub noise_theta_rad: f64,
    pub holdout_from_s: f64,
    pub simulations: usize,
    pub wall_s: f64,
}

/// Build the summary.
pub fn summary(out: &Outcome) -> Summary {
    let mut parameters = serde_json::Map::new();
    let mut ci = serde_json::Map::new();
    if let Some(last) = out
        .rounds
        .iter()
        .rev()
        .find_map(|r| r.chosen.map(|i| &r.candidates[i]))
    {
        for p in last.refit.iter().chain(&last.params) {
            parameters.insert(p.name.clone(), serde_json::json!(p.value));
            ci.insert(p.name.clone(), serde_json::json!(p.ci95));
        }
    }
    Summary {
        effect: out.chosen.first().cloned(),
        effects: out.chosen.clone(),
        parameters,
        ci95: ci,
        gap_before_mm: out.nominal_holdout.1,
        gap_after_mm: out.augmented_holdout.1,
        train_before_mm: out.nominal_train.1,
        train_after_mm: out.augmented_train.1,
        verdict: out.verdict(),
        ambiguous_with: out
            .rounds
            .first()
            .map(|r| r.ambiguous_with.clone())
            .unwrap_or_default(),
        candidates: out
            .rounds
            .first()
            .map(|r| r.candidates.clone())
            .unwrap_or_default(),
        later_rounds: out
            .rounds
            .iter()
            .skip(1)
            .map(|r| r.candidates.clone())
            .collect(),
        noise_pos_m: out.noise.pos,
        noise_theta_rad: out.noise.theta,
        holdout_from_s: out.split,
        simulations: out.simulations,
        wall_s: out.wall_s,
    }
}

fn fmt_param(p: &super::workflow::FittedParam) -> String {
    let unit = if p.unit.is_empty() {
        String::new()
    } else {
        format!(" {}", p.unit)
    };
    if p.ci95.is_finite() {
        format!("{} = {:.4e} ± {:.1e}{unit}", p.name, p.value, p.ci95)
    } else {
        format!("{} = {:.4e} (undetermined){unit}", p.name, p.value)
    }
}

fn gap_rows(s: &mut String, label: &str, gaps: &[GuiderGap]) {
    for g in gaps {
        let ax = |i: usize| {
            g.axis_rmse_mm[i]
                .map(|v| format!("{v:.2}"))
                .unwrap_or_else(|| "–".into())
        };
        let th = match (g.theta_rmse_deg, g.theta_max_deg) {
            (Some(a), Some(b)) => format!("{a:.2} / {b:.2}"),
            _ => "–".into(),
        };
        let _ = writeln!(
            s,
            "| {label} | {} | {:.2} | {:.2} | {} | {} | {} | {th} |",
            g.guider,
            g.rmse_mm,
            g.max_mm,
            ax(0),
            ax(1),
            ax(2)
        );
    }
}

fn class_table(s: &mut String, title: &str, rows: &[ClassGap]) {
    let _ = writeln!(s, "| {title} | samples | RMSE (mm) |\n|---|---:|---:|");
    for r in rows {
        let _ = writeln!(s, "| {} | {} | {:.2} |", r.class, r.samples, r.rmse_mm);
    }
    s.push('\n');
}

/// The Markdown report.
pub fn markdown(sc: &Scenario, m: &Measured, out: &Outcome) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Discrepancy report: {}\n", sc.name);
    let _ = writeln!(s, "**Verdict: {}.**\n", out.verdict());
    let _ = writeln!(
        s,
        "Held-out gap (RMSE of the observed guiders, t ≥ {:.3} s): **{:.2} mm → {:.2} mm**; training window: {:.2} mm → {:.2} mm.\n",
        out.split,
        out.nominal_holdout.1,
        out.augmented_holdout.1,
        out.nominal_train.1,
        out.augmented_train.1
    );
    let cols: Vec<String> = m.channels.iter().map(|c| c.name()).collect();
    let _ = writeln!(
        s,
        "Measured: {} samples from {:.3} s to {:.3} s, columns {}. Noise estimated from the data: {:.3} mm per axis, {:.3}° in θ. {} simulations, {:.1} s.\n",
        m.times.len(),
        m.times[0],
        m.times.last().copied().unwrap_or(0.0),
        cols.join(", "),
        out.noise.pos * 1e3,
        out.noise.theta.to_degrees(),
        out.simulations,
        out.wall_s
    );
    for (r, round) in out.rounds.iter().enumerate() {
        if let Some(i) = round.chosen {
            let c = &round.candidates[i];
            let words = library::spec(&c.effect).map(|e| e.words).unwrap_or("");
            let _ = writeln!(
                s,
                "## Effect {}: `{}`\n\n{}. Fitted: {}.{}\n",
                r + 1,
                c.effect,
                capitalise(words),
                c.params
                    .iter()
                    .map(fmt_param)
                    .collect::<Vec<_>>()
                    .join(", "),
                if round.ambiguous_with.is_empty() {
                    String::new()
                } else {
                    format!(
                        " **{} explain(s) the data about equally well** (ΔBIC within {}): the choice between them is not certain on this run; a run that separates them would decide.",
                        round.ambiguous_with.join(", "),
                        10
                    )
                }
            );
        }
    }
    if out.chosen.is_empty() {
        let _ = writeln!(
            s,
            "No candidate passed all three safeguards (ΔBIC < -10, held-out mean square error down by at least 5%, confidence interval excluding \"off\"): **no missing effect found**.\n"
        );
    } else {
        let mut aug = sc.clone();
        aug.effects = out.effects.clone();
        let toml_text = toml::to_string(&aug.effects).unwrap_or_default();
        let _ = writeln!(
            s,
            "The augmented model is in `augmented.toml`; its `[effects]` table:\n\n```toml\n[effects]\n{toml_text}```\n"
        );
    }
    let _ = writeln!(s, "## Gap per observed guider\n");
    let _ = writeln!(
        s,
        "| window / model | guider | RMSE (mm) | max (mm) | x RMSE | y RMSE | z RMSE | θ RMSE / max (°) |\n|---|---:|---:|---:|---:|---:|---:|---:|"
    );
    gap_rows(&mut s, "training, nominal", &out.nominal_train.0);
    gap_rows(&mut s, "held-out, nominal", &out.nominal_holdout.0);
    gap_rows(&mut s, "training, augmented", &out.augmented_train.0);
    gap_rows(&mut s, "held-out, augmented", &out.augmented_holdout.0);
    s.push('\n');
    let l = &out.localisation;
    let _ = writeln!(s, "## Where the nominal model disagrees (whole run)\n");
    class_table(&mut s, "phase", &l.phase);
    class_table(&mut s, "load change", &l.loading);
    class_table(
        &mut s,
        "nominal motion of the top observed guider",
        &l.motion,
    );
    class_table(&mut s, "load level", &l.load_level);
    let _ = writeln!(
        s,
        "- Residual structure: lag-1 autocorrelation {:.3} (white noise would stay below {:.3}): the residual is {}.",
        l.lag1,
        l.lag1_limit,
        if l.lag1 > l.lag1_limit {
            "structured, a model error"
        } else {
            "white, consistent with noise"
        }
    );
    let _ = writeln!(
        s,
        "- Best time shift of the nominal run: {:+.0} ms (RMSE {:.2} mm{}).",
        l.best_shift_s * 1e3,
        l.best_shift_rmse_mm,
        if l.best_shift_s != 0.0 {
            "; a shift that helps points to a delay or lag"
        } else {
            ""
        }
    );
    let _ = writeln!(
        s,
        "- Correlation of the residual (top observed guider, signed along its displacement) with its nominal velocity {:.2}, with its displacement {:.2}, with the total cable force {:.2}.\n",
        l.corr_velocity, l.corr_displacement, l.corr_force
    );
    for (r, round) in out.rounds.iter().enumerate() {
        let _ = writeln!(
            s,
            "## Candidates, round {}{}\n",
            r + 1,
            if round.base.is_empty() {
                " (against the nominal model)".to_string()
            } else {
                format!(" (on top of {}, refitted jointly)", round.base.join(", "))
            }
        );
        let _ = writeln!(
            s,
            "| rank | effect | parameters ± 95% CI | ΔBIC | held-out RMSE before → after (mm) | verdict |\n|---:|---|---|---:|---|---|"
        );
        for (i, c) in round.candidates.iter().enumerate() {
            let verdict = if round.chosen == Some(i) {
                "**chosen**".to_string()
            } else if c.significant {
                "significant".to_string()
            } else if let Some(e) = &c.error {
                format!("failed: {e}")
            } else {
                format!("rejected: {}", c.rejected_because.join("; "))
            };
            let _ = writeln!(
                s,
                "| {} | `{}` | {} | {:.1} | {:.2} → {:.2} | {} |",
                i + 1,
                c.effect,
                c.params
                    .iter()
                    .map(fmt_param)
                    .collect::<Vec<_>>()
                    .join("; "),
                c.delta_bic,
                c.holdout_before_mm,
                c.holdout_after_mm,
                verdict
            );
        }
        s.push('\n');
    }
    let _ = writeln!(
        s,
        "## Plots\n\n- Measured (grey), nominal (blue) and augmented (red), held-out window shaded:\n\n![tracks](tracks.png)\n\n- Position error over time:\n\n![residuals](residuals.png)\n\n- Residual against the quantity that exposes the effect:\n\n![exposure](exposure.png)\n"
    );
    let _ = writeln!(
        s,
        "How the choice is made, and what the effects mean: `docs/discrepancy.md`."
    );
    s
}

fn capitalise(s: &str) -> String {
    let mut c = s.chars();
    match c.next() {
        Some(f) => f.to_uppercase().collect::<String>() + c.as_str(),
        None => String::new(),
    }
}

fn tracks_png(m: &Measured, out: &Outcome) -> image::RgbImage {
    let runs = ReportRuns::new(m, out);
    let mut panels = Vec::new();
    // The top observed guider first, then at most two more.
    let order: Vec<usize> = (0..runs.guiders.len()).rev().take(3).collect();
    for gi in order {
        let g = runs.guiders[gi];
        for (a, q) in [Quantity::X, Quantity::Y, Quantity::Z].iter().enumerate() {
            if !m.channels.iter().any(|c| c.guider == g && c.quantity == *q) {
                continue;
            }
            let meas: Vec<f64> = runs.measured[gi]
                .iter()
                .map(|v| v[a].map_or(f64::NAN, |x| x * 1e3))
                .collect();
            panels.push(Panel {
                title: format!("guider {g} {}", q.suffix()),
                ylabel: "mm".into(),
                shade: Some((out.split, f64::INFINITY)),
                series: vec![
                    Series {
                        label: "measured".into(),
                        color: plot::GREY,
                        style: Style::Points,
                        xs: runs.times.clone(),
                        ys: meas,
                    },
                    Series {
                        label: "nominal".into(),
                        color: plot::BLUE,
                        style: Style::Line,
                        xs: runs.times.clone(),
                        ys: runs.nominal[gi].iter().map(|v| v[a] * 1e3).collect(),
                    },
                    Series {
                        label: "augmented".into(),
                        color: plot::RED,
                        style: Style::Line,
                        xs: runs.times.clone(),
                        ys: runs.augmented[gi].iter().map(|v| v[a] * 1e3).collect(),
                    },
                ],
            });
        }
    }
    plot::figure(&panels, "T (S)", 1100, 190)
}

fn error_norm(m: &Measured, p: &super::predict::Prediction, g: usize) -> Vec<f64> {
    (0..m.times.len())
        .map(|k| {
            super::analysis::position_error_sq(m, p, g, k).map_or(f64::NAN, |e2| e2.sqrt() * 1e3)
        })
        .collect()
}

fn residuals_png(m: &Measured, out: &Outcome) -> image::RgbImage {
    let g = *m.guiders().last().unwrap_or(&1);
    let panel = Panel {
        title: format!("guider {g}: position error"),
        ylabel: "mm".into(),
        shade: Some((out.split, f64::INFINITY)),
        series: vec![
            Series {
                label: "nominal".into(),
                color: plot::BLUE,
                style: Style::Line,
                xs: m.times.clone(),
                ys: error_norm(m, &out.nominal, g),
            },
            Series {
                label: "augmented".into(),
                color: plot::RED,
                style: Style::Line,
                xs: m.times.clone(),
                ys: error_norm(m, &out.augmented, g),
            },
        ],
    };
    plot::figure(&[panel], "T (S)", 1100, 300)
}

fn exposure_png(sc: &Scenario, m: &Measured, out: &Outcome) -> image::RgbImage {
    let g = *m.guiders().last().unwrap_or(&1);
    let exposure = out
        .chosen
        .first()
        .and_then(|n| library::spec(n))
        .map(|e| e.exposure)
        .unwrap_or(Exposure::Velocity);
    // The observed position axis with the largest nominal residual.
    let mut best = (0.0, Quantity::X);
    for c in m
        .channels
        .iter()
        .filter(|c| c.guider == g && c.quantity.is_position())
    {
        let ss: f64 = c
            .values
            .iter()
            .enumerate()
            .filter_map(|(k, v)| v.map(|v| (v - out.nominal[k][g - 1][c.quantity.index()]).powi(2)))
            .sum();
        if ss > best.0 {
            best = (ss, c.quantity);
        }
    }
    let q = best.1;
    let a = q.index();
    let ch = m.channels.iter().find(|c| c.guider == g && c.quantity == q);
    let (label, xs): (String, Vec<f64>) = match exposure {
        Exposure::Velocity => (
            format!("NOMINAL VELOCITY OF GUIDER {g} ALONG {} (M/S)", q.suffix()),
            (0..m.times.len())
                .map(|k| velocity(m, &out.nominal, g, a, k))
                .collect(),
        ),
        Exposure::Displacement => (
            format!(
                "NOMINAL DISPLACEMENT OF GUIDER {g} ALONG {} (MM)",
                q.suffix()
            ),
            (0..m.times.len())
                .map(|k| (out.nominal[k][g - 1][a] - out.nominal[0][g - 1][a]) * 1e3)
                .collect(),
        ),
        Exposure::Force => (
            "TOTAL COMMANDED CABLE FORCE (N)".into(),
            m.times
                .iter()
                .map(|t| sc.inputs_at(*t).motor_forces.iter().sum())
                .collect(),
        ),
    };
    let resid = |p: &super::predict::Prediction| -> Vec<f64> {
        (0..m.times.len())
            .map(|k| {
                ch.and_then(|c| c.values[k])
                    .map_or(f64::NAN, |v| (v - p[k][g - 1][a]) * 1e3)
            })
            .collect()
    };
    let panel = Panel {
        title: format!("guider {g}: residual along {}", q.suffix()),
        ylabel: "mm".into(),
        shade: None,
        series: vec![
            Series {
                label: "nominal".into(),
                color: plot::BLUE,
                style: Style::Points,
                xs: xs.clone(),
                ys: resid(&out.nominal),
            },
            Series {
                label: "augmented".into(),
                color: plot::RED,
                style: Style::Points,
                xs,
                ys: resid(&out.augmented),
            },
        ],
    };
    plot::figure(&[panel], &label, 800, 420)
}

/// Writes `path`, a rerun recording of the run side by side: the nominal
/// model's robot under `world/nominal`, the augmented one under
/// `world/augmented` (both re-simulated on the run's inputs, logged every
/// 10 ms of sim time), and the measured guider positions under
/// `world/measured`.
pub fn write_rrd(path: &Path, sc: &Scenario, m: &Measured, out: &Outcome) -> Result<(), String> {
    use crate::rr::{Recorder, RecorderOptions};
    let err = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let mut rec = Recorder::save(
        path,
        RecorderOptions {
            root: "world/nominal".into(),
            recording_id: Some("srcbot-discrepancy".into()),
            ..RecorderOptions::default()
        },
    )
    .map_err(|e| err(&e))?;
    let mut aug = sc.clone();
    aug.effects = out.effects.clone();
    for (root, scenario) in [("world/nominal", sc), ("world/augmented", &aug)] {
        rec.set_root(root).map_err(|e| err(&e))?;
        let model = scenario.model().map_err(|e| err(&e))?;
        let every = ((0.01 / model.integration().dt).round() as u64).max(1);
        let mut first_error = None;
        crate::sim::run::run_with(&model, scenario, every, |state, obs| {
            if first_error.is_none() {
                let inputs = scenario.inputs_at(state.t);
                if let Err(e) = rec.log_frame(&model, obs, &inputs, state.step, None) {
                    first_error = Some(e.to_string());
                }
            }
        })
        .map_err(|e| err(&e))?;
        if let Some(e) = first_error {
            return Err(err(&e));
        }
    }
    let runs = ReportRuns::new(m, out);
    for (g, track) in runs.guiders.iter().zip(&runs.measured) {
        for (t, p) in runs.times.iter().zip(track) {
            if let [Some(x), Some(y), Some(z)] = *p {
                rec.log_measured(*t, *g, nalgebra::Vector3::new(x, y, z))
                    .map_err(|e| err(&e))?;
            }
        }
    }
    rec.close().map_err(|e| err(&e))
}

/// Write the whole report into `dir` (created if needed); returns the file
/// names written.
pub fn write_report(
    dir: &Path,
    sc: &Scenario,
    m: &Measured,
    out: &Outcome,
) -> std::io::Result<Vec<String>> {
    std::fs::create_dir_all(dir)?;
    let mut files = Vec::new();
    let mut write = |name: &str, bytes: &[u8]| -> std::io::Result<()> {
        std::fs::write(dir.join(name), bytes)?;
        files.push(dir.join(name).display().to_string());
        Ok(())
    };
    write("report.md", markdown(sc, m, out).as_bytes())?;
    let json = serde_json::to_string_pretty(&summary(out)).map_err(std::io::Error::other)?;
    write("summary.json", json.as_bytes())?;
    let mut aug = sc.clone();
    aug.effects = out.effects.clone();
    let text = format!(
        "# Augmented by `srcbot discrepancy`: {}\n{}",
        out.verdict(),
        aug.to_toml()
    );
    write("augmented.toml", text.as_bytes())?;
    let png = |img: image::RgbImage| -> std::io::Result<Vec<u8>> {
        let mut buf = std::io::Cursor::new(Vec::new());
        img.write_to(&mut buf, image::ImageFormat::Png)
            .map_err(std::io::Error::other)?;
        Ok(buf.into_inner())
    };
    write("tracks.png", &png(tracks_png(m, out))?)?;
    write("residuals.png", &png(residuals_png(m, out))?)?;
    write("exposure.png", &png(exposure_png(sc, m, out))?)?;
    let rrd = dir.join("runs.rrd");
    write_rrd(&rrd, sc, m, out).map_err(std::io::Error::other)?;
    files.push(rrd.display().to_string());
    Ok(files)
}
