//! Report figures drawn with `plotters`: stacked panels sharing the x axis,
//! each with axes, ticks, lines or points, shaded intervals and a legend.
//! Every figure is written twice from the same drawing code: a PNG (bitmap
//! backend, text in the Hack font that egui bundles) and an SVG.

use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Style {
    Line,
    Points,
}

/// One data series. NaN values break a line and are skipped as points.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    pub label: String,
    pub color: [u8; 3],
    pub style: Style,
    pub xs: Vec<f64>,
    pub ys: Vec<f64>,
}

/// One panel of a figure.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Panel {
    pub title: String,
    /// The y axis' label with its unit, e.g. "mm".
    pub ylabel: String,
    pub series: Vec<Series>,
    /// X intervals to shade (e.g. the judging windows).
    pub shade: Vec<(f64, f64)>,
    /// X intervals to shade as a warning (the windows the model does not
    /// explain), drawn over `shade`.
    pub alerts: Vec<(f64, f64)>,
    /// X positions marked by a vertical line (the onset of a disagreement).
    pub marks: Vec<f64>,
}

pub const GREY: [u8; 3] = [150, 150, 150];
pub const BLUE: [u8; 3] = [31, 119, 180];
pub const RED: [u8; 3] = [214, 39, 40];
pub const GREEN: [u8; 3] = [44, 160, 44];

/// A figure could not be drawn (a backend error, text as plotters gives it).
#[derive(Debug, thiserror::Error)]
#[error("drawing a plot: {0}")]
pub struct PlotError(String);

/// A figure in both formats.
pub struct Figure {
    pub png: image::RgbImage,
    pub svg: String,
}

/// The font family every text of a figure uses.
const FONT: &str = "sans-serif";

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // Hack is a complete Latin font (lower case, digits, µ, °); the bytes
        // are egui's, so no font file ships with srcbot. A font that fails to
        // parse leaves plotters without one, and drawing text then reports
        // an error instead of panicking.
        let _ = plotters::style::register_font(
            FONT,
            FontStyle::Normal,
            epaint_default_fonts::HACK_REGULAR,
        );
    });
}

/// The data range of `vals` padded by 5% (a unit range when empty, a small
/// one around a constant).
fn range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        let d = lo.abs().max(1.0) * 0.05;
        return (lo - d, hi + d);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

fn rgb(c: [u8; 3]) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

/// Runs of consecutive finite points (a NaN ends a run).
fn runs(xs: &[f64], ys: &[f64]) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for (&x, &y) in xs.iter().zip(ys) {
        if x.is_finite() && y.is_finite() {
            out.last_mut().expect("never empty").push((x, y));
        } else if !out.last().expect("never empty").is_empty() {
            out.push(Vec::new());
        }
    }
    out.retain(|r| !r.is_empty());
    out
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    panels: &[Panel],
    xlabel: &str,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let (xlo, xhi) = range(
        panels
            .iter()
            .flat_map(|p| p.series.iter().flat_map(|s| s.xs.iter().copied())),
    );
    let areas = root.split_evenly((panels.len().max(1), 1));
    let last = panels.len().saturating_sub(1);
    for (pi, (p, area)) in panels.iter().zip(&areas).enumerate() {
        let (ylo, yhi) = range(p.series.iter().flat_map(|s| s.ys.iter().copied()));
        let mut chart = ChartBuilder::on(area)
            .caption(&p.title, (FONT, 15))
            .margin(6)
            .margin_right(140)
            .x_label_area_size(if pi == last { 38 } else { 22 })
            .y_label_area_size(64)
            .build_cartesian_2d(xlo..xhi, ylo..yhi)?;
        let mut mesh = chart.configure_mesh();
        mesh.light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(215, 215, 215))
            .label_style((FONT, 12))
            .axis_desc_style((FONT, 13))
            .y_desc(p.ylabel.as_str())
            .x_labels(8)
            .y_labels(5);
        if pi == last {
            mesh.x_desc(xlabel);
        }
        mesh.draw()?;
        chart.draw_series(p.shade.iter().map(|&(a, b)| {
            Rectangle::new(
                [(a.max(xlo), ylo), (b.min(xhi), yhi)],
                RGBColor(230, 230, 242).filled(),
            )
        }))?;
        chart.draw_series(p.alerts.iter().map(|&(a, b)| {
            Rectangle::new(
                [(a.max(xlo), ylo), (b.min(xhi), yhi)],
                RGBColor(250, 222, 222).filled(),
            )
        }))?;
        for &x in p.marks.iter().filter(|x| (xlo..=xhi).contains(*x)) {
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(x, ylo), (x, yhi)],
                RGBColor(120, 0, 0).stroke_width(2),
            )))?;
        }
        // Lines first, points on top: measured samples stay visible where a
        // model's line runs through them.
        let order = p
            .series
            .iter()
            .filter(|s| s.style == Style::Line)
            .chain(p.series.iter().filter(|s| s.style == Style::Points));
        for s in order {
            let color = rgb(s.color);
            match s.style {
                Style::Line => {
                    for run in runs(&s.xs, &s.ys) {
                        chart.draw_series(LineSeries::new(run, color.stroke_width(1)))?;
                    }
                }
                Style::Points => {
                    let pts = runs(&s.xs, &s.ys).into_iter().flatten();
                    chart.draw_series(pts.map(|pt| Circle::new(pt, 2, color.filled())))?;
                }
            }
        }
        // The legend sits in the right margin, beside the curves, drawn on
        // the panel's own area in pixels.
        let x = area.dim_in_pixel().0 as i32 - 134;
        for (k, s) in p.series.iter().enumerate() {
            let y = 34 + 16 * k as i32;
            let color = rgb(s.color);
            area.draw(&PathElement::new(
                vec![(x, y), (x + 16, y)],
                color.stroke_width(3),
            ))?;
            area.draw(&Text::new(
                s.label.as_str(),
                (x + 22, y - 7),
                (FONT, 12).into_font().color(&BLACK),
            ))?;
        }
    }
    root.present()?;
    Ok(())
}

/// Draw stacked panels sharing the x axis, `width` × `panel_height` pixels
/// each, as a PNG image and an SVG document.
pub fn figure(
    panels: &[Panel],
    xlabel: &str,
    width: u32,
    panel_height: u32,
) -> Result<Figure, PlotError> {
    register_font();
    let size = (width, panel_height * panels.len().max(1) as u32);
    let mut buf = vec![255u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        draw(&root, panels, xlabel).map_err(|e| PlotError(e.to_string()))?;
    }
    let png = image::RgbImage::from_raw(size.0, size.1, buf)
        .ok_or_else(|| PlotError("the bitmap has the wrong size".into()))?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        draw(&root, panels, xlabel).map_err(|e| PlotError(e.to_string()))?;
    }
    Ok(Figure { png, svg })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn panel() -> Panel {
        Panel {
            title: "guider 5 x".into(),
            ylabel: "mm".into(),
            shade: vec![(0.2, 0.4)],
            alerts: vec![(0.6, 0.8)],
            marks: vec![0.6],
            series: vec![
                Series {
                    label: "measured".into(),
                    color: GREY,
                    style: Style::Points,
                    xs: (0..50).map(|k| k as f64 * 0.02).collect(),
                    ys: (0..50).map(|k| (k as f64 * 0.1).sin()).collect(),
                },
                Series {
                    label: "nominal".into(),
                    color: BLUE,
                    style: Style::Line,
                    xs: vec![0.0, 0.5, f64::NAN, 0.7, 1.0],
                    ys: vec![0.0, 1.0, 0.0, 0.5, -1.0],
                },
            ],
        }
    }

    #[test]
    fn runs_break_at_nan() {
        let r = runs(
            &[0.0, 1.0, f64::NAN, 2.0, 3.0, 4.0],
            &[0.0, 1.0, 0.0, 2.0, f64::NAN, 4.0],
        );
        assert_eq!(
            r,
            vec![
                vec![(0.0, 0.0), (1.0, 1.0)],
                vec![(2.0, 2.0)],
                vec![(4.0, 4.0)]
            ]
        );
    }

    /// Both formats come out of one drawing: the PNG has the requested size
    /// and the series' colours; the SVG carries the lower-case units, the
    /// title and the legend as text.
    #[test]
    fn figure_draws_png_and_svg() {
        let f = figure(&[panel(), panel()], "t (s)", 600, 200).unwrap();
        if let Ok(dir) = std::env::var("SRCBOT_PLOT_DUMP") {
            f.png
                .save(std::path::Path::new(&dir).join("plot_test.png"))
                .unwrap();
        }
        assert_eq!(f.png.dimensions(), (600, 400));
        // Lines are anti-aliased: count pixels near the series' colour.
        let near = |p: &image::Rgb<u8>, c: [u8; 3]| {
            p.0.iter()
                .zip(c)
                .map(|(&a, b)| (a as i32 - b as i32).abs())
                .sum::<i32>()
                < 60
        };
        // Left of the legend (which starts 134 px from the right edge), the
        // two panels' lines cross about 560 pixel columns; an anti-aliased
        // 1 px line leaves at least one near-colour pixel in a third of them.
        let blue = f
            .png
            .enumerate_pixels()
            .filter(|(x, _, p)| *x < 600 - 140 && near(p, BLUE))
            .count();
        assert!(blue > 100, "{blue} blue pixels: the line was not drawn");
        // Text is drawn: dark pixels well beyond the axes' lines.
        let dark = f
            .png
            .pixels()
            .filter(|p| p.0.iter().all(|&c| c < 80))
            .count();
        assert!(dark > 500, "{dark} dark pixels: no text");
        for needle in ["t (s)", "mm", "guider 5 x", "measured", "nominal"] {
            assert!(f.svg.contains(needle), "`{needle}` missing from the SVG");
        }
    }

    #[test]
    fn empty_and_constant_data_still_draw() {
        let empty = Panel {
            title: "nothing".into(),
            ..Panel::default()
        };
        let flat = Panel {
            series: vec![Series {
                label: "flat".into(),
                color: RED,
                style: Style::Line,
                xs: vec![1.0, 1.0],
                ys: vec![2.0, 2.0],
            }],
            ..Panel::default()
        };
        assert!(figure(&[empty, flat], "t (s)", 300, 150).is_ok());
        assert!(figure(&[], "t (s)", 300, 150).is_ok());
    }
}
