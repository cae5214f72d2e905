//! The paper's §6.2 stiffness identification (eq 38) for one unit: from
//! force/torque against displacement/angle, EI = τ_θ L0 / Δθ,
//! GA = τ_φ L0 / Δφ, K = f_L / ΔL.
//!
//! Input CSV, one row per measured point: `kind,load,displacement` with kind
//! `bending` (torque N·m, angle rad), `torsion` (torque N·m, angle rad) or
//! `linear` (force N, elongation m). Lines starting with `#` are skipped.
//! Each kind is fitted by least squares through the origin (eq 38 is a
//! proportionality); the report gives the stiffness with its 95% confidence
//! interval, the paper's per-point average of eq 38, R², the RMS residual, and
//! the intercept a free line would need (a large one means an offset in the
//! sensor or the rest pose).

use super::measured::MeasuredError;
use std::fmt::Write as _;
use std::path::Path;

/// Which stiffness a row measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Bending,
    Torsion,
    Linear,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Bending => "bending",
            Kind::Torsion => "torsion",
            Kind::Linear => "linear",
        }
    }
}

/// The identified stiffness of one kind.
#[derive(Clone, Debug, PartialEq)]
pub struct Identified {
    pub kind: Kind,
    /// Points used.
    pub points: usize,
    /// EI or GA (N·m²) or K (N/m).
    pub stiffness: f64,
    /// 95% half-width.
    pub ci95: f64,
    /// The paper's average of eq 38 over the points.
    pub mean_ratio: f64,
    /// Coefficient of determination of the line through the origin.
    pub r2: f64,
    /// RMS residual of the load, N·m or N.
    pub rmse: f64,
    /// Intercept of a free least-squares line, N·m or N.
    pub intercept: f64,
}

/// Parse the CSV.
pub fn parse(src: &str, file: &str) -> Result<Vec<(Kind, f64, f64)>, MeasuredError> {
    let err = |line, column, message: String| MeasuredError {
        file: file.into(),
        line: Some(line),
        column,
        message,
    };
    let mut rows = Vec::new();
    let mut header_seen = false;
    for row in crate::csvio::rows(src) {
        let row = row.map_err(|e| err(e.line, None, e.message))?;
        let no = row.line;
        let cells = &row.cells;
        if !header_seen {
            header_seen = true;
            let names: Vec<&str> = cells.iter().map(|c| c.text.as_str()).collect();
            if names != ["kind", "load", "displacement"] {
                return Err(err(
                    no,
                    Some(1),
                    format!(
                        "header `{}`: expected `kind,load,displacement`",
                        names.join(",")
                    ),
                ));
            }
            continue;
        }
        if cells.len() != 3 {
            return Err(err(
                no,
                None,
                format!("{} cells: expected 3 (kind,load,displacement)", cells.len()),
            ));
        }
        let kind = match cells[0].text.as_str() {
            "bending" => Kind::Bending,
            "torsion" => Kind::Torsion,
            "linear" => Kind::Linear,
            k => {
                return Err(err(
                    no,
                    Some(cells[0].column),
                    format!("kind `{k}`: expected `bending`, `torsion` or `linear`"),
                ));
            }
        };
        let num = |c: &crate::csvio::Cell, what: &str| {
            c.text
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| err(no, Some(c.column), format!("`{}`: expected {what}", c.text)))
        };
        let (lu, du) = match kind {
            Kind::Linear => ("a force in N", "an elongation in m"),
            _ => ("a torque in N·m", "an angle in rad"),
        };
        let load = num(&cells[1], lu)?;
        let disp = num(&cells[2], du)?;
        rows.push((kind, load, disp));
    }
    if !header_seen {
        return Err(MeasuredError {
            file: file.into(),
            line: None,
            column: None,
            message: "empty file: expected a header `kind,load,displacement`".into(),
        });
    }
    Ok(rows)
}

/// Identify each kind present. `segment_length` is L0, m.
pub fn identify(rows: &[(Kind, f64, f64)], segment_length: f64) -> Vec<Identified> {
    let mut out = Vec::new();
    for kind in [Kind::Bending, Kind::Torsion, Kind::Linear] {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r.0 == kind)
            .map(|r| (r.1, r.2))
            .collect();
        let n = pts.len();
        // Fit in units of the largest |load| and |displacement|, so that
        // squares and sums of values near the ends of f64's range (1e200)
        // neither overflow nor underflow; the results are scaled back.
        let load_scale = pts.iter().map(|p| p.0.abs()).fold(0.0, f64::max);
        let disp_scale = pts.iter().map(|p| p.1.abs()).fold(0.0, f64::max);
        if n < 2 || disp_scale <= 0.0 {
            continue;
        }
        let ls = if load_scale > 0.0 { load_scale } else { 1.0 };
        let pts: Vec<(f64, f64)> = pts.iter().map(|p| (p.0 / ls, p.1 / disp_scale)).collect();
        let unit_slope = ls / disp_scale;
        let sdd: f64 = pts.iter().map(|p| p.1 * p.1).sum();
        let sld: f64 = pts.iter().map(|p| p.0 * p.1).sum();
        let slope = sld / sdd;
        let sse: f64 = pts.iter().map(|p| (p.0 - slope * p.1).powi(2)).sum();
        let mean_l = pts.iter().map(|p| p.0).sum::<f64>() / n as f64;
        let sst: f64 = pts.iter().map(|p| (p.0 - mean_l).powi(2)).sum();
        let se = (sse / (n - 1) as f64 / sdd).sqrt();
        let factor = if kind == Kind::Linear {
            1.0
        } else {
            segment_length
        };
        let ratios: Vec<f64> = pts
            .iter()
            .filter(|p| p.1 != 0.0)
            .map(|p| p.0 / p.1 * unit_slope * factor)
            .collect();
        let mean_d = pts.iter().map(|p| p.1).sum::<f64>() / n as f64;
        let sxx: f64 = pts.iter().map(|p| (p.1 - mean_d).powi(2)).sum();
        let sxy: f64 = pts.iter().map(|p| (p.1 - mean_d) * (p.0 - mean_l)).sum();
        let intercept = if sxx > 0.0 {
            mean_l - sxy / sxx * mean_d
        } else {
            0.0
        };
        out.push(Identified {
            kind,
            points: n,
            stiffness: slope * unit_slope * factor,
            ci95: t95(n - 1) * se * unit_slope * factor,
            mean_ratio: ratios.iter().sum::<f64>() / ratios.len().max(1) as f64,
            r2: if sst > 0.0 { 1.0 - sse / sst } else { 1.0 },
            rmse: (sse / n as f64).sqrt() * ls,
            intercept: intercept * ls,
        });
    }
    out
}

/// Two-sided 95% quantile of Student's t with `dof` degrees of freedom
/// (table to 30, then the normal 1.96 + 2.4/dof approximation): with few
/// points the interval is wider than ±1.96 standard errors.
fn t95(dof: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match dof {
        0 => f64::INFINITY,
        d if d <= 30 => T[d - 1],
        d => 1.96 + 2.4 / d as f64,
    }
}

/// Number of distinct displacements among `rows` of `kind`.
fn distinct_displacements(rows: &[(Kind, f64, f64)], kind: Kind) -> usize {
    let mut d: Vec<f64> = rows.iter().filter(|r| r.0 == kind).map(|r| r.2).collect();
    d.sort_by(f64::total_cmp);
    d.dedup();
    d.len()
}

/// Read, identify and describe (the text `srcbot identify-stiffness` prints).
/// Refuses what cannot give a stiffness (every load 0, a result that is not
/// a finite number); says when the interval cannot be estimated (all points
/// at one displacement, or residuals exactly 0) and warns of a negative
/// stiffness (load and displacement of opposite signs: a sign convention).
pub fn identify_file(path: &Path, segment_length: f64) -> Result<String, MeasuredError> {
    let file = path.display().to_string();
    let fail = |message: String| MeasuredError {
        file: file.clone(),
        line: None,
        column: None,
        message,
    };
    if !(segment_length.is_finite() && segment_length > 0.0 && segment_length <= 10.0) {
        return Err(fail(format!(
            "--segment-length {}: expected a positive length in m, at most 10 m (L0 of the paper's unit is 0.057 m)",
            crate::text::num(segment_length)
        )));
    }
    let src = crate::files::read_input(path).map_err(|e| fail(e.to_string()))?;
    let src = crate::text::source_text(&src);
    let rows = parse(&src, &file)?;
    for kind in [Kind::Bending, Kind::Torsion, Kind::Linear] {
        let mut it = rows.iter().filter(|r| r.0 == kind).peekable();
        if it.peek().is_some() && it.all(|r| r.1 == 0.0) {
            return Err(fail(format!(
                "every {} load is 0: expected measured loads (a stiffness needs a load that is not 0)",
                kind.name()
            )));
        }
    }
    let ids = identify(&rows, segment_length);
    for i in &ids {
        let values = [i.stiffness, i.mean_ratio, i.r2, i.rmse, i.intercept];
        if values.iter().any(|v| !v.is_finite()) || i.ci95.is_nan() {
            return Err(fail(format!(
                "{}: the fit gives no finite stiffness (loads far larger than the displacements, or L0 too large): expected loads in N·m or N and displacements in rad or m",
                i.kind.name()
            )));
        }
    }
    if ids.is_empty() {
        return Err(fail(
            "no kind has two points with a non-zero displacement: expected at least two rows of bending, torsion or linear".into(),
        ));
    }
    let mut s = String::new();
    for i in &ids {
        let (sym, unit, paper) = match i.kind {
            Kind::Bending => ("EI", "N·m²", 0.1006),
            Kind::Torsion => ("GA", "N·m²", 0.2106),
            Kind::Linear => ("K", "N/m", 5136.0),
        };
        let distinct = distinct_displacements(&rows, i.kind);
        let ci = if distinct < 2 {
            format!(
                "(no 95% interval: all {} points are at one displacement; measure at several)",
                i.points
            )
        } else if i.ci95 == 0.0 || i.rmse == 0.0 {
            "(no 95% interval: the points fit exactly, so the scatter is unknown)".to_owned()
        } else if i.ci95.is_infinite() {
            "(no 95% interval: too few points)".to_owned()
        } else {
            format!("± {} {unit} (95%)", short(i.ci95))
        };
        let _ = writeln!(
            s,
            "{:<8} {sym} = {} {ci}, {} points; eq 38 per-point mean {}; R² = {:.5}, RMS residual {:.4e}, free-line intercept {:.4e} (paper §6.2: {paper})",
            i.kind.name(),
            short(i.stiffness),
            i.points,
            short(i.mean_ratio),
            i.r2,
            i.rmse,
            i.intercept
        );
        if i.stiffness <= 0.0 {
            let _ = writeln!(
                s,
                "warning: {} {sym} = {} is not positive: loads and displacements have opposite signs (a sign convention?) or the unit is unstable",
                i.kind.name(),
                short(i.stiffness)
            );
        }
    }
    Ok(s)
}

/// Six decimals for ordinary magnitudes (the paper's EI is 0.1006 N·m²),
/// scientific notation for very large or small ones:
/// [`crate::text::Num::Fixed6`].
fn short(v: f64) -> String {
    crate::text::fmt(v, crate::text::Num::Fixed6)
}
