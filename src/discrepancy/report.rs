//! The report of a workflow run: `report.md`, `summary.json`, PNG plots
//! (`tracks.png`, `residuals.png`, `exposure.png`), `augmented.toml` (the
//! scenario with the chosen effects as `[effects]` keys), and the run it was
//! given (`scenario.toml`, `measured.csv`), so the folder stands alone. The three runs
//! (measured, nominal, augmented) are also available as plain data,
//! [`ReportRuns`], for other sinks (e.g. a rerun `.rrd`).

use super::analysis::{ClassGap, Gaps, velocity};
use super::library::{self, Exposure};
use super::measured::{Measured, Quantity};
use super::plot::{self, Panel, Series, Style};
use super::workflow::{Candidate, Equivalent, FittedParam, NotTestable, Outcome, fmt_num};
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
    /// The held-out (judging) windows, s.
    pub holdout_windows: Vec<(f64, f64)>,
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
                (0..p.len()).map(|k| p.position(k, g)).collect::<Vec<_>>()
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
            holdout_windows: out.validation.windows.clone(),
        }
    }
}

/// The `summary.json` of a report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// `agrees`, `explained`, `discovered` or `unexplained`.
    pub verdict_kind: String,
    pub verdict: String,
    /// The first effect named (the strongest), or null.
    pub effect: Option<String>,
    /// Every effect named, in order of discovery.
    pub effects: Vec<String>,
    /// Fitted parameters of the named effects that the data inform, by
    /// parameter name (SI units); these are what `augmented.toml` holds.
    pub parameters: serde_json::Map<String, serde_json::Value>,
    /// 95% half-widths of those parameters.
    pub ci95: serde_json::Map<String, serde_json::Value>,
    /// Parameters of the named effects that the data do not inform (kept at
    /// their nominal values, not written), with what would identify them.
    pub uninformed: Vec<FittedParam>,
    /// The camera frame fitted with `--register`.
    pub frame: Vec<FittedParam>,
    /// Judging-window gap of the observed guiders, nominal and augmented, mm.
    pub gap_before_mm: f64,
    pub gap_after_mm: f64,
    /// Fitting-window gap, nominal and augmented, mm.
    pub train_before_mm: f64,
    pub train_after_mm: f64,
    /// Whitened residual RMS over the whole run, nominal and augmented
    /// (1 = at the noise).
    pub whitened_rms_before: f64,
    pub whitened_rms_after: f64,
    /// Sets that explain the data as well as the one named.
    pub equivalent: Vec<Equivalent>,
    /// Effects this run cannot judge, and why.
    pub not_testable: Vec<NotTestable>,
    /// Every fitted set, best ΔBIC first.
    pub candidates: Vec<Candidate>,
    /// The best partial candidate of an unexplained gap.
    pub partial: Option<String>,
    /// The gaps per guider and cable.
    pub gaps: [Gaps; 4],
    pub noise_pos_m: f64,
    pub noise_theta_rad: f64,
    pub noise_per_channel: Vec<(String, f64)>,
    /// How the judging samples were chosen, and their windows (s).
    pub validation: String,
    pub holdout_windows: Vec<(f64, f64)>,
    /// The first time the nominal model's residual leaves the noise, s, and
    /// the channel it leaves on (null: it stays at the noise); how many
    /// noise σ that channel is off there; whether it is off from the start.
    pub onset_s: Option<f64>,
    pub onset_channel: Option<String>,
    pub onset_sigma: Option<f64>,
    pub onset_from_start: bool,
    /// The blocks between input events (`t0`, `t1`, whitened RMS `before`
    /// and `after`, `explained`, per channel kind).
    pub blocks: Vec<super::blocks::Block>,
    /// When no set explains the whole run: the set that explains its start
    /// and the window it holds for (its values are fitted on that window
    /// alone and are not in `parameters`).
    pub explains_until: Option<super::workflow::PartialWindow>,
    /// The discovery dictionary's terms of the named set (each with its
    /// location, kind, value, 95% half-width and physical reading); their
    /// values are also in `parameters`, by term name.
    pub terms: Vec<super::workflow::FoundTerm>,
    /// What the discovery searched (null when it did not run).
    pub discovery: Option<super::workflow::DiscoveryStats>,
    pub simulations: usize,
    pub wall_s: f64,
}

/// Build the summary.
pub fn summary(m: &Measured, out: &Outcome) -> Summary {
    let mut parameters = serde_json::Map::new();
    let mut ci = serde_json::Map::new();
    let finite = |v: f64| {
        if v.is_finite() {
            serde_json::json!(v)
        } else {
            serde_json::json!(v.to_string())
        }
    };
    for p in out.params.iter().filter(|p| p.informed) {
        parameters.insert(p.name.clone(), finite(p.value));
        ci.insert(p.name.clone(), finite(p.ci95));
    }
    Summary {
        verdict_kind: out.kind.as_str().into(),
        verdict: out.verdict(),
        effect: out.chosen.first().cloned(),
        effects: out.chosen.clone(),
        parameters,
        ci95: ci,
        uninformed: out.params.iter().filter(|p| !p.informed).cloned().collect(),
        frame: out.frame.clone(),
        gap_before_mm: out.nominal_holdout.overall_mm,
        gap_after_mm: out.augmented_holdout.overall_mm,
        train_before_mm: out.nominal_train.overall_mm,
        train_after_mm: out.augmented_train.overall_mm,
        whitened_rms_before: super::analysis::whitened_rms(
            m,
            &out.nominal,
            &out.noise,
            super::analysis::Window::All,
        ),
        whitened_rms_after: super::analysis::whitened_rms(
            m,
            &out.augmented,
            &out.noise,
            super::analysis::Window::All,
        ),
        equivalent: out.equivalent.clone(),
        not_testable: out.not_testable.clone(),
        candidates: out.candidates.clone(),
        partial: out.partial.map(|i| out.candidates[i].label()),
        gaps: [
            out.nominal_train.clone(),
            out.nominal_holdout.clone(),
            out.augmented_train.clone(),
            out.augmented_holdout.clone(),
        ],
        noise_pos_m: out.noise.pos,
        noise_theta_rad: out.noise.theta,
        noise_per_channel: m
            .channels
            .iter()
            .zip(&out.noise.channels)
            .map(|(c, s)| (c.name(), *s))
            .collect(),
        validation: out.validation.scheme.clone(),
        holdout_windows: out.validation.windows.clone(),
        onset_s: out.onset.as_ref().map(|o| o.t),
        onset_channel: out.onset.as_ref().map(|o| o.channel.clone()),
        onset_sigma: out.onset.as_ref().map(|o| o.sigma),
        onset_from_start: out.onset.as_ref().is_some_and(|o| o.from_start),
        blocks: out.blocks.clone(),
        explains_until: out.explains_until.clone(),
        terms: out.terms.clone(),
        discovery: out.discovery.clone(),
        simulations: out.simulations,
        wall_s: out.wall_s,
    }
}

/// The onset in words: "the model agrees until 8.000 s; from 8.000 s
/// cable1_len is off by 40 noise σ", or that it is off from the start, or
/// that it stays at the noise.
pub fn onset_words(o: Option<&super::blocks::Onset>, model: &str) -> String {
    match o {
        None => format!("the {model} model stays at the noise on every channel"),
        Some(o) if o.from_start => format!(
            "the {model} model is off from the start: at {:.3} s {} is off by {:.0} noise σ",
            o.t, o.channel, o.sigma
        ),
        Some(o) => format!(
            "the {model} model agrees until {:.3} s; from {:.3} s {} is off by {:.0} noise σ",
            o.t, o.t, o.channel, o.sigma
        ),
    }
}

/// The "where and when" section: the onset, the window a partial set
/// explains, and the block table.
fn where_and_when(s: &mut String, out: &Outcome) {
    let _ = writeln!(
        s,
        "## Where and when
"
    );
    let _ = writeln!(
        s,
        "Onset: {}.\n",
        onset_words(out.onset.as_ref(), "nominal")
    );
    if let Some(w) = &out.explains_until {
        let _ = writeln!(
            s,
            "Partial explanation: {}. Its values are fitted on that window alone; nothing from the unexplained window is written as found.\n",
            w.words()
        );
    }
    if out.blocks.is_empty() {
        return;
    }
    let mut kinds: Vec<super::blocks::ChannelKind> = out
        .blocks
        .iter()
        .flat_map(|b| b.kinds.iter().map(|k| k.kind))
        .collect();
    kinds.sort();
    kinds.dedup();
    let after = match out.kind {
        super::workflow::VerdictKind::Explained | super::workflow::VerdictKind::Discovered => {
            "augmented"
        }
        _ if out.explains_until.is_some() => "partial set",
        _ if out.partial.is_some() => "best partial candidate",
        _ => "nominal",
    };
    let _ = write!(
        s,
        "Whitened RMS per block between input events (1 = noise), nominal → {after}:\n\n| block (s) |"
    );
    for k in &kinds {
        let _ = write!(s, " {} |", k.words());
    }
    let _ = writeln!(s, " all | explained |");
    let _ = write!(s, "|---|");
    for _ in &kinds {
        let _ = write!(s, "---|");
    }
    let _ = writeln!(s, "---|---|");
    for b in &out.blocks {
        let _ = write!(s, "| {:.3}–{:.3} |", b.t0, b.t1);
        for k in &kinds {
            match b.kinds.iter().find(|x| x.kind == *k) {
                Some(x) => {
                    let _ = write!(s, " {:.2} → {:.2} |", x.before, x.after);
                }
                None => {
                    let _ = write!(s, " |");
                }
            }
        }
        let _ = writeln!(
            s,
            " {:.2} → {:.2} | {} |",
            b.before,
            b.after,
            if b.explained { "yes" } else { "**no**" }
        );
    }
    s.push('\n');
}

fn fmt_param(p: &FittedParam) -> String {
    let unit = if p.unit.is_empty() {
        String::new()
    } else {
        format!(" {}", p.unit)
    };
    let ci = if p.ci95.is_finite() {
        format!(" ± {}", fmt_num(p.ci95))
    } else {
        " (undetermined)".into()
    };
    format!(
        "{} = {}{ci}{unit}{}",
        p.name,
        fmt_num(p.value),
        if p.informed { "" } else { " (not informed)" }
    )
}

fn gap_rows(s: &mut String, label: &str, gaps: &Gaps) {
    for g in &gaps.guiders {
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
    let what = match out.kind {
        super::workflow::VerdictKind::Agrees => {
            "The gap is at the noise level and the residual is white: the model agrees with the data, and no library effect is needed. (This does not show that an effect the run cannot test is absent: see \"not testable\" below.)"
        }
        super::workflow::VerdictKind::Explained => {
            "The named effect(s) of the library, added to the model, bring the residual down to the noise level."
        }
        super::workflow::VerdictKind::Discovered => {
            "No set of library effects explains the run; terms of the discovery dictionary (generalised forces at a place and of a form that no library effect names), alone or with library effects, bring the residual down to the noise level. They are written to `augmented.toml` as `[[effects.term]]` entries, which the simulator runs."
        }
        super::workflow::VerdictKind::Unexplained if out.discovery.is_some() => {
            "The gap stays above the noise (or the residual stays structured) and no effect of the library, nor any term of the discovery dictionary, alone or with one or two others, explains it: the missing effect is outside both. The localisation below says where and when the model fails; nothing is written as found (`augmented.toml` is the nominal model)."
        }
        super::workflow::VerdictKind::Unexplained => {
            "The gap stays above the noise (or the residual stays structured) and no effect of the library, alone or with one or two others, explains it: the missing effect is outside the library. The localisation below says where the model fails; nothing is written as found (`augmented.toml` is the nominal model)."
        }
    };
    let _ = writeln!(s, "{what}\n");
    let _ = writeln!(
        s,
        "Judging-window gap (RMSE of the observed guiders): **{:.2} mm → {:.2} mm**; fitting window: {:.2} mm → {:.2} mm. Whitened residual RMS over the run (1 = noise): {:.2} → {:.2}.\n",
        out.nominal_holdout.overall_mm,
        out.augmented_holdout.overall_mm,
        out.nominal_train.overall_mm,
        out.augmented_train.overall_mm,
        super::analysis::whitened_rms(m, &out.nominal, &out.noise, super::analysis::Window::All),
        super::analysis::whitened_rms(m, &out.augmented, &out.noise, super::analysis::Window::All),
    );
    let _ = writeln!(
        s,
        "Judging samples: {}; {} windows, {} of {} samples.\n",
        out.validation.scheme,
        out.validation.windows.len(),
        out.validation.holdout.iter().filter(|h| **h).count(),
        m.times.len()
    );
    let cols: Vec<String> = m
        .channels
        .iter()
        .zip(out.noise.channels.iter().zip(&out.noise.quanta))
        .enumerate()
        .map(|(i, (c, (n, q)))| match q {
            Some(q) => {
                // Counts that dither at rest: the jitter before the counting
                // and the quantiser's error together.
                let jitter = match out.noise.jitter.get(i).copied().flatten() {
                    Some(j) => format!(
                        ", counts jittering by {} {u} before the counting, so noise = √(jitter² + step²/12) ± {:.0}%",
                        fmt_num(j),
                        100.0 * out.noise.rel_se.get(i).copied().unwrap_or(0.0),
                        u = c.quantity.unit()
                    ),
                    None => String::new(),
                };
                format!(
                    "{} (noise {} {u}, quantised in steps of {} {u}{jitter})",
                    c.name(),
                    fmt_num(*n),
                    fmt_num(*q),
                    u = c.quantity.unit()
                )
            }
            None => format!("{} (noise {} {})", c.name(), fmt_num(*n), c.quantity.unit()),
        })
        .collect();
    let _ = writeln!(
        s,
        "Measured: {} samples from {:.3} s to {:.3} s, columns {}. {} simulations, {:.1} s.\n",
        m.times.len(),
        m.times[0],
        m.times.last().copied().unwrap_or(0.0),
        cols.join(", "),
        out.simulations,
        out.wall_s
    );
    if let Some(d) = &out.discovery {
        let _ = writeln!(
            s,
            "Discovery: {} dictionary terms screened ({} testable on this run), guider forces switched on at 0 s{}.\n",
            d.screened,
            d.testable,
            d.switch_on
                .iter()
                .map(|t| format!(", {} s", fmt_num(*t)))
                .collect::<String>()
        );
    }
    for (r, t) in out.terms.iter().enumerate() {
        let _ = writeln!(
            s,
            "## Discovered term {}: {}\n\n{}.\n",
            r + 1,
            t.location,
            capitalise(&t.words())
        );
    }
    for (r, name) in out.chosen.iter().enumerate() {
        if out.terms.iter().any(|t| t.name == *name) {
            continue;
        }
        let words = library::spec(name).map(|e| e.words).unwrap_or("");
        let own: Vec<String> = out
            .params
            .iter()
            .filter(|p| p.name == *name || p.name.starts_with(&format!("{name}[")))
            .map(fmt_param)
            .collect();
        let _ = writeln!(
            s,
            "## Effect {} (in order of discovery): `{name}`\n\n{}. Fitted: {}.\n",
            r + 1,
            capitalise(words),
            own.join(", ")
        );
    }
    let uninformed: Vec<&FittedParam> = out.params.iter().filter(|p| !p.informed).collect();
    if !uninformed.is_empty() {
        let _ = writeln!(s, "## Parameters this run does not inform\n");
        for p in uninformed {
            let _ = writeln!(
                s,
                "- `{}`: {}",
                p.name,
                p.note.as_deref().unwrap_or("not informed")
            );
        }
        s.push('\n');
    }
    if !out.equivalent.is_empty() {
        let _ = writeln!(s, "## Equivalent on this run\n");
        for e in &out.equivalent {
            let _ = writeln!(
                s,
                "- `{}` explains the data as well (ΔBIC {:.1}). What separates them: {}.",
                e.effects.join(" + "),
                e.delta_bic,
                e.separated_by
            );
        }
        s.push('\n');
    }
    if let Some(i) = out.partial {
        let c = &out.candidates[i];
        let _ = writeln!(
            s,
            "Best partial candidate: `{}`, judging-window gap {:.2} → {:.2} mm (held-out error {:.0}% of the nominal's), which leaves the residual above the noise.\n",
            c.label(),
            c.holdout_before_mm,
            c.holdout_after_mm,
            100.0 * c.holdout_ratio
        );
    }
    if !out.frame.is_empty() {
        let _ = writeln!(
            s,
            "Camera frame registered (`--register`): {}.\n",
            out.frame
                .iter()
                .map(fmt_param)
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if !out.chosen.is_empty() {
        let toml_text = toml::to_string(&out.effects).unwrap_or_default();
        let _ = writeln!(
            s,
            "The augmented model is in `augmented.toml`; its `[effects]` table:\n\n```toml\n[effects]\n{toml_text}```\n"
        );
    }
    if !out.not_testable.is_empty() {
        let _ = writeln!(s, "## Not testable on this run\n");
        for t in &out.not_testable {
            let _ = writeln!(s, "- `{}`: {}.", t.effect, t.reason);
        }
        s.push('\n');
    }
    let _ = writeln!(s, "## Gap per observed guider\n");
    let _ = writeln!(
        s,
        "| window / model | guider | RMSE (mm) | max (mm) | x RMSE | y RMSE | z RMSE | θ RMSE / max (°) |\n|---|---:|---:|---:|---:|---:|---:|---:|"
    );
    gap_rows(&mut s, "fitting, nominal", &out.nominal_train);
    gap_rows(&mut s, "judging, nominal", &out.nominal_holdout);
    gap_rows(&mut s, "fitting, augmented", &out.augmented_train);
    gap_rows(&mut s, "judging, augmented", &out.augmented_holdout);
    s.push('\n');
    if m.has_cables() {
        let _ = writeln!(
            s,
            "| window / model | cable | length RMSE (mm, up to a constant) | tension RMSE (N) |\n|---|---:|---:|---:|"
        );
        for (label, g) in [
            ("fitting, nominal", &out.nominal_train),
            ("judging, nominal", &out.nominal_holdout),
            ("fitting, augmented", &out.augmented_train),
            ("judging, augmented", &out.augmented_holdout),
        ] {
            for c in &g.cables {
                let f = |v: Option<f64>| v.map_or("–".into(), |v| format!("{v:.3}"));
                let _ = writeln!(
                    s,
                    "| {label} | {} | {} | {} |",
                    c.cable,
                    f(c.len_rmse_mm),
                    f(c.tension_rmse_n)
                );
            }
        }
        s.push('\n');
    }
    where_and_when(&mut s, out);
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
    if l.lag1_pairs == 0 {
        let _ = writeln!(
            s,
            "- Residual structure: not tested; every measured channel's error is mostly its quantisation, which is not white whatever the model."
        );
    } else {
        let _ = writeln!(
            s,
            "- Residual structure: lag-1 autocorrelation {:.3} over {} sample pairs (white noise would stay below {:.3}): the residual is {}.",
            l.lag1,
            l.lag1_pairs,
            l.lag1_limit,
            if l.lag1 > l.lag1_limit {
                "structured, a model error"
            } else {
                "white, consistent with noise"
            }
        );
    }
    let _ = writeln!(
        s,
        "- Best time shift of the nominal run: {:+.0} ms (RMSE {:.2} mm{}).",
        l.best_shift_s * 1e3,
        l.best_shift_rmse_mm,
        if l.best_shift_s != 0.0 {
            "; a shift that helps points to a delay, a lag or a clock offset"
        } else {
            ""
        }
    );
    let _ = writeln!(
        s,
        "- Correlation of the residual (top observed guider, signed along its displacement) with its nominal velocity {:.2}, with its displacement {:.2}, with the total cable force {:.2}.\n",
        l.corr_velocity, l.corr_displacement, l.corr_force
    );
    let _ = writeln!(
        s,
        "## Fitted sets\n\nEvery set the screening shortlisted, fitted jointly against the nominal model.\n"
    );
    let _ = writeln!(
        s,
        "| rank | effects | parameters ± 95% CI | ΔBIC (screening) | judging RMSE before → after (mm) | verdict |\n|---:|---|---|---:|---|---|"
    );
    for (i, c) in out.candidates.iter().enumerate() {
        let verdict =
            if out.chosen_set == Some(i) && out.kind != super::workflow::VerdictKind::Unexplained {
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
            "| {} | `{}` | {} | {:.1} ({:.1}) | {:.2} → {:.2} | {} |",
            i + 1,
            c.label(),
            c.params
                .iter()
                .map(fmt_param)
                .collect::<Vec<_>>()
                .join("; "),
            c.delta_bic,
            c.screening_delta_bic,
            c.holdout_before_mm,
            c.holdout_after_mm,
            verdict
        );
    }
    s.push('\n');
    let _ = writeln!(
        s,
        "## Plots\n\n- Measured (grey), nominal (blue) and augmented (red), judging windows shaded:\n\n![tracks](tracks.png)\n\n- Position error over time:\n\n![residuals](residuals.png)\n\n- Residual against the quantity that exposes the effect:\n\n![exposure](exposure.png)\n"
    );
    let _ = writeln!(
        s,
        "How the choice is made, the verdicts and what the effects mean: `docs/discrepancy.md`."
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

fn tracks_figure(m: &Measured, out: &Outcome) -> Result<plot::Figure, plot::PlotError> {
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
                shade: out.validation.windows.clone(),
                alerts: unexplained_windows(out),
                marks: onset_marks(out),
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
    plot::figure(&panels, "t (s)", 1100, 190)
}

fn error_norm(m: &Measured, p: &super::predict::Prediction, g: usize) -> Vec<f64> {
    (0..m.times.len())
        .map(|k| {
            super::analysis::position_error_sq(m, p, g, k).map_or(f64::NAN, |e2| e2.sqrt() * 1e3)
        })
        .collect()
}

/// The blocks the model after the effects does not explain, s.
fn unexplained_windows(out: &Outcome) -> Vec<(f64, f64)> {
    out.blocks
        .iter()
        .filter(|b| !b.explained)
        .map(|b| (b.t0, b.t1))
        .collect()
}

/// The onset of the nominal model's disagreement and, when a set explains
/// the run's start only, where that set stops holding, s.
fn onset_marks(out: &Outcome) -> Vec<f64> {
    out.onset
        .iter()
        .map(|o| o.t)
        .chain(out.explains_until.iter().map(|w| w.t1))
        .collect()
}

/// Per channel kind measured, the whitened residual (noise σ) of its
/// channel with the largest nominal RMS, nominal and augmented.
fn kind_panels(m: &Measured, out: &Outcome) -> Vec<Panel> {
    use super::blocks::ChannelKind;
    let z = |p: &super::predict::Prediction, ci: usize| -> Vec<f64> {
        let s = out.noise.of(ci);
        super::analysis::channel_residuals(m, p, ci)
            .into_iter()
            .map(|e| e.map_or(f64::NAN, |e| e / s))
            .collect()
    };
    let mut panels = Vec::new();
    for kind in ChannelKind::ALL {
        let best = (0..m.channels.len())
            .filter(|&ci| ChannelKind::of(m.channels[ci].quantity) == kind)
            .map(|ci| {
                let v: Vec<f64> = z(&out.nominal, ci)
                    .into_iter()
                    .filter(|x| x.is_finite())
                    .collect();
                let rms = (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt();
                (ci, rms)
            })
            .max_by(|a, b| a.1.total_cmp(&b.1));
        let Some((ci, _)) = best else { continue };
        panels.push(over_time_panel(
            m,
            out,
            format!(
                "{}: {} whitened residual",
                kind.words(),
                m.channels[ci].name()
            ),
            "noise σ",
            [z(&out.nominal, ci), z(&out.augmented, ci)],
        ));
    }
    panels
}

fn residuals_figure(m: &Measured, out: &Outcome) -> Result<plot::Figure, plot::PlotError> {
    let mut panels = Vec::new();
    if let Some(&g) = m.guiders().last() {
        panels.push(position_error_panel(m, out, g));
    }
    panels.extend(kind_panels(m, out));
    plot::figure(&panels, "t (s)", 1100, 260)
}

fn position_error_panel(m: &Measured, out: &Outcome, g: usize) -> Panel {
    over_time_panel(
        m,
        out,
        format!("guider {g}: position error"),
        "mm",
        [
            error_norm(m, &out.nominal, g),
            error_norm(m, &out.augmented, g),
        ],
    )
}

/// A panel over the run's time of the nominal (blue) and augmented (red)
/// values `ys`, with the judging windows shaded, the unexplained blocks in
/// red and the onset marked.
fn over_time_panel(
    m: &Measured,
    out: &Outcome,
    title: String,
    ylabel: &str,
    ys: [Vec<f64>; 2],
) -> Panel {
    let [nominal, augmented] = ys;
    let line = |label: &str, color, ys| Series {
        label: label.into(),
        color,
        style: Style::Line,
        xs: m.times.clone(),
        ys,
    };
    Panel {
        title,
        ylabel: ylabel.into(),
        shade: out.validation.windows.clone(),
        alerts: unexplained_windows(out),
        marks: onset_marks(out),
        series: vec![
            line("nominal", plot::BLUE, nominal),
            line("augmented", plot::RED, augmented),
        ],
    }
}

fn exposure_figure(
    sc: &Scenario,
    m: &Measured,
    out: &Outcome,
) -> Result<plot::Figure, plot::PlotError> {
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
            .filter_map(|(k, v)| {
                v.map(|v| (v - out.nominal.guider(k, g - 1)[c.quantity.index()]).powi(2))
            })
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
            format!("nominal velocity of guider {g} along {} (m/s)", q.suffix()),
            (0..m.times.len())
                .map(|k| velocity(m, &out.nominal, g, a, k))
                .collect(),
        ),
        Exposure::Displacement => (
            format!(
                "nominal displacement of guider {g} along {} (mm)",
                q.suffix()
            ),
            (0..m.times.len())
                .map(|k| (out.nominal.guider(k, g - 1)[a] - out.nominal.guider(0, g - 1)[a]) * 1e3)
                .collect(),
        ),
        Exposure::Force => (
            "total commanded cable force (N)".into(),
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
                    .map_or(f64::NAN, |v| (v - p.guider(k, g - 1)[a]) * 1e3)
            })
            .collect()
    };
    let panel = Panel {
        title: format!("guider {g}: residual along {}", q.suffix()),
        ylabel: "mm".into(),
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
        ..Panel::default()
    };
    plot::figure(&[panel], &label, 800, 420)
}

/// Why [`write_rrd`] did not write its recording; each message starts with
/// the recording's path.
#[cfg(feature = "rerun")]
#[derive(Debug, thiserror::Error)]
pub enum RrdError {
    /// Creating, logging to or closing the recording failed.
    #[error("{}: {err}", path.display())]
    Record {
        /// The recording's path.
        path: std::path::PathBuf,
        /// The recorder's error.
        err: crate::rr::RrError,
    },
    /// The nominal or the augmented model does not build.
    #[error("{}: {err}", path.display())]
    Model {
        /// The recording's path.
        path: std::path::PathBuf,
        /// The parameter that makes the model fail.
        err: crate::sim::ParamError,
    },
    /// Re-simulating a model on the run's inputs failed.
    #[error("{}: {err}", path.display())]
    Run {
        /// The recording's path.
        path: std::path::PathBuf,
        /// The simulation's error.
        err: crate::sim::SimError,
    },
}

/// Writes `path`, a rerun recording of the run side by side: the nominal
/// model's robot under `world/nominal`, the augmented one under
/// `world/augmented` (both re-simulated on the run's inputs, logged every
/// 10 ms of sim time), and the measured guider positions under
/// `world/measured`. Only with the `rerun` feature.
#[cfg(feature = "rerun")]
pub fn write_rrd(path: &Path, sc: &Scenario, m: &Measured, out: &Outcome) -> Result<(), RrdError> {
    use crate::rr::{Recorder, RecorderOptions};
    let record = |err| RrdError::Record {
        path: path.to_path_buf(),
        err,
    };
    let mut rec = Recorder::save(
        path,
        RecorderOptions {
            root: "world/nominal".into(),
            recording_id: Some("srcbot-discrepancy".into()),
            ..RecorderOptions::default()
        },
    )
    .map_err(record)?;
    let mut aug = sc.clone();
    aug.effects = out.effects.clone();
    for (root, scenario) in [("world/nominal", sc), ("world/augmented", &aug)] {
        rec.set_root(root).map_err(record)?;
        let model = scenario.model().map_err(|err| RrdError::Model {
            path: path.to_path_buf(),
            err,
        })?;
        let every = ((0.01 / model.integration().dt).round() as u64).max(1);
        let mut first_error = None;
        crate::sim::run::run_with(&model, scenario, every, |state, obs| {
            if first_error.is_none() {
                let inputs = scenario.inputs_at(state.t);
                if let Err(e) = rec.log_frame(&model, obs, &inputs, state.step, None) {
                    first_error = Some(e);
                }
            }
        })
        .map_err(|err| RrdError::Run {
            path: path.to_path_buf(),
            err,
        })?;
        if let Some(e) = first_error {
            return Err(record(e));
        }
    }
    let runs = ReportRuns::new(m, out);
    for (g, track) in runs.guiders.iter().zip(&runs.measured) {
        for (t, p) in runs.times.iter().zip(track) {
            if let [Some(x), Some(y), Some(z)] = *p {
                rec.log_measured(*t, *g, nalgebra::Vector3::new(x, y, z))
                    .map_err(record)?;
            }
        }
    }
    rec.close().map_err(record)
}

/// The files of a report folder, besides `scenario.toml` and
/// `measured.csv` (which are skipped where an input already is that file).
pub const REPORT_FILES: [&str; 10] = [
    "report.md",
    "summary.json",
    "augmented.toml",
    "tracks.png",
    "tracks.svg",
    "residuals.png",
    "residuals.svg",
    "exposure.png",
    "exposure.svg",
    "runs.rrd",
];

/// Checks, before any work, that a report into `dir` would replace none of
/// `inputs` (its own files other than `scenario.toml` and `measured.csv`,
/// which are left as they are where they are inputs).
pub fn check_report_dir(dir: &Path, inputs: &[&Path]) -> Result<(), crate::files::OutputError> {
    for name in REPORT_FILES {
        crate::files::check_not_input(&dir.join(name), inputs)?;
    }
    Ok(())
}

/// Write the whole report into `dir` (created if needed); returns the file
/// names written. The report is made in a temporary folder beside `dir`
/// and moved into place only when every file is complete: a missing `dir`
/// is that folder renamed in one step; an existing one is swapped with it,
/// its other files (inputs among them) moved into the new folder. Any
/// failure before that leaves `dir` exactly as it was.
pub fn write_report(
    dir: &Path,
    sc: &Scenario,
    m: &Measured,
    out: &Outcome,
    inputs: &[&Path],
) -> std::io::Result<Vec<String>> {
    check_report_dir(dir, inputs).map_err(std::io::Error::other)?;
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "report".into());
    let parent = match dir.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(d) => d.to_path_buf(),
        None => std::path::PathBuf::from("."),
    };
    std::fs::create_dir_all(&parent)?;
    let staging = parent.join(format!(".{name}.{}.partial", std::process::id()));
    let _ = std::fs::remove_dir_all(&staging);
    std::fs::create_dir(&staging)?;
    let written = match write_report_files(&staging, sc, m, out, dir, inputs) {
        Ok(names) => names,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&staging);
            return Err(e);
        }
    };
    if let Err(e) = move_into_place(&staging, dir, &parent, &name) {
        let _ = std::fs::remove_dir_all(&staging);
        return Err(e);
    }
    Ok(written
        .iter()
        .map(|n| dir.join(n).display().to_string())
        .collect())
}

/// Puts the complete report folder `staging` at `dir`.
fn move_into_place(staging: &Path, dir: &Path, parent: &Path, name: &str) -> std::io::Result<()> {
    if !dir.exists() {
        return std::fs::rename(staging, dir);
    }
    // Swap: the old folder aside, the new one in, then whatever of the old
    // one the new report does not replace (an input, the user's notes) back.
    let old = parent.join(format!(".{name}.{}.old", std::process::id()));
    let _ = std::fs::remove_dir_all(&old);
    std::fs::rename(dir, &old)?;
    if let Err(e) = std::fs::rename(staging, dir) {
        std::fs::rename(&old, dir)?;
        return Err(e);
    }
    for e in std::fs::read_dir(&old)?.flatten() {
        let target = dir.join(e.file_name());
        if !target.exists() {
            std::fs::rename(e.path(), &target)?;
        }
    }
    std::fs::remove_dir_all(&old)
}

/// Writes every report file into `staging`; `dir` is the report's final
/// folder, where an input may already be `scenario.toml` or `measured.csv`.
/// Returns the names written.
fn write_report_files(
    staging: &Path,
    sc: &Scenario,
    m: &Measured,
    out: &Outcome,
    dir: &Path,
    inputs: &[&Path],
) -> std::io::Result<Vec<String>> {
    let mut files = Vec::new();
    let mut write = |name: &str, bytes: &[u8]| -> std::io::Result<()> {
        std::fs::write(staging.join(name), bytes)?;
        files.push(name.to_owned());
        Ok(())
    };
    write("report.md", markdown(sc, m, out).as_bytes())?;
    let json = serde_json::to_string_pretty(&summary(m, out)).map_err(std::io::Error::other)?;
    write("summary.json", json.as_bytes())?;
    let mut aug = sc.clone();
    aug.effects = out.effects.clone();
    let text = format!(
        "# Augmented by `srcbot discrepancy`: {}\n{}",
        out.verdict(),
        aug.to_toml().map_err(std::io::Error::other)?
    );
    write("augmented.toml", text.as_bytes())?;
    // The run itself, so that the folder stands alone (`srcbot app --report`);
    // where an input already is that file, it stays as it is.
    for (name, text) in [
        (
            "scenario.toml",
            sc.to_toml().map_err(std::io::Error::other)?,
        ),
        ("measured.csv", m.to_csv()),
    ] {
        if crate::files::check_not_input(&dir.join(name), inputs).is_ok() {
            write(name, text.as_bytes())?;
        }
    }
    let figures = [
        ("tracks", tracks_figure(m, out)),
        ("residuals", residuals_figure(m, out)),
        ("exposure", exposure_figure(sc, m, out)),
    ];
    for (name, fig) in figures {
        let fig = fig.map_err(std::io::Error::other)?;
        let mut png = std::io::Cursor::new(Vec::new());
        fig.png
            .write_to(&mut png, image::ImageFormat::Png)
            .map_err(std::io::Error::other)?;
        write(&format!("{name}.png"), png.get_ref())?;
        write(&format!("{name}.svg"), fig.svg.as_bytes())?;
    }
    // The recording needs rerun (the `rerun` feature, on by default).
    #[cfg(feature = "rerun")]
    {
        write_rrd(&staging.join("runs.rrd"), sc, m, out).map_err(std::io::Error::other)?;
        files.push("runs.rrd".to_owned());
    }
    Ok(files)
}
