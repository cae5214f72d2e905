//! PNG plots drawn with `image`: stacked panels with axes, ticks, polylines or
//! points, a shaded interval, a legend, and a tiny built-in 5x7 bitmap font
//! (upper case, digits and a little punctuation; lower case prints as upper).

use image::{Rgb, RgbImage};

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Style {
    Line,
    Points,
}

/// One data series. NaN values break a line.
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
    pub ylabel: String,
    pub series: Vec<Series>,
    /// X intervals to shade (e.g. the held-out windows).
    pub shade: Vec<(f64, f64)>,
}

pub const GREY: [u8; 3] = [150, 150, 150];
pub const BLUE: [u8; 3] = [31, 119, 180];
pub const RED: [u8; 3] = [214, 39, 40];
pub const GREEN: [u8; 3] = [44, 160, 44];

/// 5x7 glyphs, one byte per row, bit 4 = leftmost column.
fn glyph(c: char) -> [u8; 7] {
    match c.to_ascii_uppercase() {
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        'A' => [0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'B' => [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E],
        'C' => [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E],
        'D' => [0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C],
        'E' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F],
        'F' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10],
        'G' => [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F],
        'H' => [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'I' => [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'J' => [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C],
        'K' => [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        'M' => [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11],
        'N' => [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11],
        'O' => [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'P' => [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10],
        'Q' => [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D],
        'R' => [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11],
        'S' => [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E],
        'T' => [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04],
        'U' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'V' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'W' => [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A],
        'X' => [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11],
        'Y' => [0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04],
        'Z' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F],
        '.' => [0, 0, 0, 0, 0, 0x0C, 0x0C],
        ',' => [0, 0, 0, 0, 0x0C, 0x04, 0x08],
        '-' => [0, 0, 0, 0x1F, 0, 0, 0],
        '+' => [0, 0x04, 0x04, 0x1F, 0x04, 0x04, 0],
        ':' => [0, 0x0C, 0x0C, 0, 0x0C, 0x0C, 0],
        '(' => [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02],
        ')' => [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08],
        '[' => [0x0E, 0x08, 0x08, 0x08, 0x08, 0x08, 0x0E],
        ']' => [0x0E, 0x02, 0x02, 0x02, 0x02, 0x02, 0x0E],
        '/' => [0, 0x01, 0x02, 0x04, 0x08, 0x10, 0],
        '_' => [0, 0, 0, 0, 0, 0, 0x1F],
        '=' => [0, 0, 0x1F, 0, 0x1F, 0, 0],
        '%' => [0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03],
        '>' => [0x08, 0x04, 0x02, 0x01, 0x02, 0x04, 0x08],
        '<' => [0x02, 0x04, 0x08, 0x10, 0x08, 0x04, 0x02],
        '*' => [0, 0x04, 0x15, 0x0E, 0x15, 0x04, 0],
        '\'' => [0x04, 0x04, 0x08, 0, 0, 0, 0],
        '|' => [0x04; 7],
        '?' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0, 0x04],
        _ => [0; 7],
    }
}

/// Draw `text` with its top-left corner at (x, y), glyphs scaled by `s`.
pub fn text(img: &mut RgbImage, x: i32, y: i32, s: i32, color: [u8; 3], text: &str) {
    for (i, c) in text.chars().enumerate() {
        let g = glyph(c);
        let x0 = x + i as i32 * 6 * s;
        for (row, bits) in g.iter().enumerate() {
            for col in 0..5 {
                if bits & (0x10 >> col) != 0 {
                    for dy in 0..s {
                        for dx in 0..s {
                            put(img, x0 + col * s + dx, y + row as i32 * s + dy, color);
                        }
                    }
                }
            }
        }
    }
}

/// Width of `text` in pixels at scale `s`.
pub fn text_width(text: &str, s: i32) -> i32 {
    text.chars().count() as i32 * 6 * s
}

fn put(img: &mut RgbImage, x: i32, y: i32, c: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, Rgb(c));
    }
}

fn line(img: &mut RgbImage, (x0, y0): (i32, i32), (x1, y1): (i32, i32), c: [u8; 3]) {
    let (dx, dy) = ((x1 - x0).abs(), -(y1 - y0).abs());
    let (sx, sy) = (if x0 < x1 { 1 } else { -1 }, if y0 < y1 { 1 } else { -1 });
    let (mut x, mut y, mut err) = (x0, y0, dx + dy);
    let mut guard = 0;
    loop {
        put(img, x, y, c);
        if (x == x1 && y == y1) || guard > 20_000 {
            break;
        }
        guard += 1;
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

/// About five round tick values covering [lo, hi].
pub fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    let ordered = hi > lo;
    if !ordered || !lo.is_finite() || !hi.is_finite() {
        return vec![lo];
    }
    let raw = (hi - lo) / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let mut v = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while v <= hi + 1e-9 * step && out.len() < 20 {
        out.push(if v.abs() < 1e-12 * step { 0.0 } else { v });
        v += step;
    }
    out
}

fn fmt_tick(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(0.01..1000.0).contains(&a) {
        format!("{v:.1e}")
    } else if a >= 10.0 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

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

/// Draw stacked panels sharing the x axis; `width` × `panel_height` each.
pub fn figure(panels: &[Panel], xlabel: &str, width: u32, panel_height: u32) -> RgbImage {
    let top_pad = 8;
    let h = panel_height * panels.len().max(1) as u32 + 30;
    let mut img = RgbImage::from_pixel(width, h, Rgb([255, 255, 255]));
    let (left, right) = (78i32, 12i32);
    let (xlo, xhi) = range(
        panels
            .iter()
            .flat_map(|p| p.series.iter().flat_map(|s| s.xs.iter().copied())),
    );
    let (xlo, xhi) = (
        xlo + 0.05 / 1.1 * (xhi - xlo),
        xhi - 0.05 / 1.1 * (xhi - xlo),
    );
    let axis = [60, 60, 60];
    for (pi, p) in panels.iter().enumerate() {
        let y0 = pi as i32 * panel_height as i32 + top_pad + 14;
        let y1 = y0 + panel_height as i32 - 40;
        let (x0, x1) = (left, width as i32 - right);
        let (ylo, yhi) = range(p.series.iter().flat_map(|s| s.ys.iter().copied()));
        let px = |x: f64| x0 + ((x - xlo) / (xhi - xlo) * (x1 - x0) as f64).round() as i32;
        let py = |y: f64| y1 - ((y - ylo) / (yhi - ylo) * (y1 - y0) as f64).round() as i32;
        for &(a, b) in &p.shade {
            let (ax, bx) = (px(a.max(xlo)), px(b.min(xhi)));
            for x in ax.max(x0)..=bx.min(x1) {
                for y in y0..=y1 {
                    put(&mut img, x, y, [238, 238, 245]);
                }
            }
        }
        for t in ticks(ylo, yhi) {
            let y = py(t);
            for x in (x0..x1).step_by(4) {
                put(&mut img, x, y, [225, 225, 225]);
            }
            line(&mut img, (x0 - 4, y), (x0, y), axis);
            let s = fmt_tick(t);
            text(&mut img, x0 - 6 - text_width(&s, 1), y - 3, 1, axis, &s);
        }
        for t in ticks(xlo, xhi) {
            let x = px(t);
            line(&mut img, (x, y1), (x, y1 + 4), axis);
            let s = fmt_tick(t);
            text(&mut img, x - text_width(&s, 1) / 2, y1 + 7, 1, axis, &s);
        }
        line(&mut img, (x0, y0), (x0, y1), axis);
        line(&mut img, (x0, y1), (x1, y1), axis);
        line(&mut img, (x0, y0), (x1, y0), [200, 200, 200]);
        line(&mut img, (x1, y0), (x1, y1), [200, 200, 200]);
        text(&mut img, x0, y0 - 12, 1, [0, 0, 0], &p.title);
        // y label, written horizontally at the top left.
        text(&mut img, 2, y0 - 12, 1, axis, &p.ylabel);
        for s in &p.series {
            let mut last: Option<(i32, i32)> = None;
            for (x, y) in s.xs.iter().zip(&s.ys) {
                if !(x.is_finite() && y.is_finite()) {
                    last = None;
                    continue;
                }
                let pt = (px(*x).clamp(x0, x1), py(*y).clamp(y0, y1));
                match s.style {
                    Style::Points => {
                        put(&mut img, pt.0, pt.1, s.color);
                        put(&mut img, pt.0 + 1, pt.1, s.color);
                        put(&mut img, pt.0, pt.1 + 1, s.color);
                    }
                    Style::Line => {
                        if let Some(l) = last {
                            line(&mut img, l, pt, s.color);
                        }
                    }
                }
                last = Some(pt);
            }
        }
        // Legend, top right.
        let mut ly = y0 + 4;
        for s in &p.series {
            let w = text_width(&s.label, 1);
            let lx = x1 - w - 26;
            for x in lx..lx + 14 {
                put(&mut img, x, ly + 3, s.color);
                put(&mut img, x, ly + 4, s.color);
            }
            text(&mut img, lx + 18, ly, 1, [0, 0, 0], &s.label);
            ly += 11;
        }
    }
    let w = text_width(xlabel, 1);
    text(
        &mut img,
        (width as i32 - w) / 2,
        h as i32 - 12,
        1,
        [0, 0, 0],
        xlabel,
    );
    img
}
