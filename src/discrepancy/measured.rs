//! The measured-run CSV format.
//!
//! The same column names as `srcbot simulate` writes: `t` (s, required, first
//! or anywhere), and per observed guider i (1 = bottom .. n = top) `g<i>_x`,
//! `g<i>_y`, `g<i>_z` (m, world frame) and optionally `g<i>_theta` (rad, the
//! bending angle of segment i); per cable k (1..12, up to the robot's cable count) optionally `cable<k>_len`
//! (m, from the motor encoders: compared up to a constant, since an encoder
//! counts from wherever it started) and `cable<k>_tension` (N, from the motor
//! currents: the pull at the motor). Any subset of guiders, coordinates and
//! cables may be present, a run with cable channels and no guider positions
//! included; the other columns `srcbot simulate` writes (`g<i>_phi`, `_psi`,
//! `_len`, `energy`) are accepted and ignored, so a simulated trajectory reads
//! as a perfect measurement. A missing sample is an empty cell. Times must
//! increase strictly but need not be evenly spaced. Lines starting with `#`
//! and blank lines are skipped.

use std::path::Path;

/// What a column measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Quantity {
    /// Position along world x, m.
    X,
    /// Position along world y, m.
    Y,
    /// Position along world z, m.
    Z,
    /// Bending angle θ of the guider's segment, rad.
    Theta,
    /// Length of a cable from the base plate to its end, m (encoder).
    CableLen,
    /// Tension of a cable at its motor, N (motor current).
    CableTension,
}

impl Quantity {
    /// The column of this quantity for guider (or cable) `index`.
    pub fn column(self, index: usize) -> crate::csvio::Column {
        use crate::csvio::{CableField, Column, GuiderField};
        match self {
            Quantity::X => Column::Guider(index, GuiderField::X),
            Quantity::Y => Column::Guider(index, GuiderField::Y),
            Quantity::Z => Column::Guider(index, GuiderField::Z),
            Quantity::Theta => Column::Guider(index, GuiderField::Theta),
            Quantity::CableLen => Column::Cable(index, CableField::Len),
            Quantity::CableTension => Column::Cable(index, CableField::Tension),
        }
    }
    /// Column suffix (after `g<i>_` or `cable<k>_`).
    pub fn suffix(self) -> &'static str {
        use crate::csvio::Column;
        match self.column(1) {
            Column::Guider(_, f) => f.suffix(),
            Column::Cable(_, f) => f.suffix(),
            Column::Time | Column::Energy => "",
        }
    }
    /// Index into a prediction's [x, y, z, θ] (guider quantities) or
    /// [length, tension] (cable quantities).
    pub fn index(self) -> usize {
        match self {
            Quantity::CableLen => 0,
            Quantity::CableTension => 1,
            q => q as usize,
        }
    }
    /// A guider position (x, y or z).
    pub fn is_position(self) -> bool {
        matches!(self, Quantity::X | Quantity::Y | Quantity::Z)
    }
    /// A cable quantity (length or tension).
    pub fn is_cable(self) -> bool {
        matches!(self, Quantity::CableLen | Quantity::CableTension)
    }
    /// Unit, for messages.
    pub fn unit(self) -> &'static str {
        match self {
            Quantity::X | Quantity::Y | Quantity::Z | Quantity::CableLen => "m",
            Quantity::Theta => "rad",
            Quantity::CableTension => "N",
        }
    }
}

/// One measured column.
#[derive(Clone, Debug, PartialEq)]
pub struct Channel {
    /// Guider (1-based) for guider quantities, cable (1-based) for cable
    /// quantities.
    pub guider: usize,
    pub quantity: Quantity,
    /// One value per row of [`Measured::times`]; `None` = missing sample.
    pub values: Vec<Option<f64>>,
    /// The smallest step the sensor resolves, in the channel's unit, when
    /// the file declares it (a `# resolution:` line); None otherwise.
    pub resolution: Option<f64>,
}

impl Channel {
    /// `g<i>_<q>` or `cable<k>_<q>`.
    pub fn name(&self) -> String {
        self.quantity.column(self.guider).to_string()
    }
    /// Number of samples present.
    pub fn count(&self) -> usize {
        self.values.iter().filter(|v| v.is_some()).count()
    }
}

/// A measured run: sample times and the observed channels.
#[derive(Clone, Debug, PartialEq)]
pub struct Measured {
    /// Sample times, s, strictly increasing.
    pub times: Vec<f64>,
    pub channels: Vec<Channel>,
}

/// A measured file that cannot be used: where and why (the crate's one
/// file error, [`crate::files::FileError`]).
pub type MeasuredError = crate::files::FileError;

/// Largest magnitude of a measured value, in its unit (m, rad, N): anything
/// larger is a unit or parsing mistake, and would overflow the squares of
/// the residuals.
pub const MAX_MAGNITUDE: f64 = 1e4;

/// Largest measured file read, bytes (512 MiB).
pub const MAX_FILE_BYTES: u64 = 512 << 20;

/// Reads a column name ([`crate::csvio::Column`]): `Ok(Some((guider,
/// quantity)))` for a measured coordinate, `Ok(None)` for a known column
/// that is ignored, `Err` otherwise (a cable above the robot files' most).
fn parse_column(name: &str) -> Result<Option<(usize, Quantity)>, ()> {
    use crate::csvio::{CableField, Column, GuiderField};
    Ok(match Column::parse(name).map_err(|_| ())? {
        Column::Time | Column::Energy => None,
        Column::Cable(k, _) if k > crate::sim::params::MAX_CABLES => return Err(()),
        Column::Cable(k, CableField::Len) => Some((k, Quantity::CableLen)),
        Column::Cable(k, CableField::Tension) => Some((k, Quantity::CableTension)),
        Column::Guider(i, GuiderField::X) => Some((i, Quantity::X)),
        Column::Guider(i, GuiderField::Y) => Some((i, Quantity::Y)),
        Column::Guider(i, GuiderField::Z) => Some((i, Quantity::Z)),
        Column::Guider(i, GuiderField::Theta) => Some((i, Quantity::Theta)),
        Column::Guider(_, GuiderField::Phi | GuiderField::Psi | GuiderField::Len) => None,
    })
}

impl Measured {
    /// Parse CSV text; `file` names it in errors.
    pub fn from_csv(src: &str, file: &str) -> Result<Self, MeasuredError> {
        // A leading byte-order mark and bare-CR line ends are accepted.
        let src = crate::text::source_text(src);
        let src: &str = &src;
        let err = |line: usize, column: Option<usize>, message: String| MeasuredError {
            file: file.into(),
            line: Some(line),
            column,
            message,
        };
        let mut rows = crate::csvio::rows(src);
        let row_err = |e: crate::csvio::RowError| err(e.line, None, e.message);
        let header = match rows.next() {
            None => {
                return Err(MeasuredError {
                    file: file.into(),
                    line: None,
                    column: None,
                    message: "empty file: expected a header line such as `t,g5_x,g5_y,g5_z`".into(),
                });
            }
            Some(r) => r.map_err(row_err)?,
        };
        let hline = header.line;
        let mut t_col = None;
        let mut cols: Vec<Option<usize>> = Vec::new(); // cell -> channel index
        let mut channels: Vec<Channel> = Vec::new();
        for (k, cell) in header.cells.iter().enumerate() {
            let name = cell.text.as_str();
            let col = cell.column;
            if name == "t" {
                if t_col.is_some() {
                    return Err(err(hline, Some(col), "column `t` appears twice".into()));
                }
                t_col = Some(k);
                cols.push(None);
                continue;
            }
            match parse_column(name) {
                Ok(Some((g, q))) => {
                    if channels.iter().any(|c| c.guider == g && c.quantity == q) {
                        return Err(err(
                            hline,
                            Some(col),
                            format!("column `{name}` appears twice"),
                        ));
                    }
                    cols.push(Some(channels.len()));
                    channels.push(Channel {
                        guider: g,
                        quantity: q,
                        values: Vec::new(),
                        resolution: None,
                    });
                }
                Ok(None) => cols.push(None),
                Err(()) => {
                    return Err(err(
                        hline,
                        Some(col),
                        format!(
                            "unknown column `{name}`: expected `t`, `g<i>_x`, `g<i>_y`, `g<i>_z` or `g<i>_theta` (i ≥ 1), `cable<k>_len` or `cable<k>_tension` (k = 1..12), or another column `srcbot simulate` writes"
                        ),
                    ));
                }
            }
        }
        let Some(t_col) = t_col else {
            return Err(err(
                hline,
                None,
                "no `t` column: expected a time column `t` in s".into(),
            ));
        };
        if channels.is_empty() {
            return Err(err(
                hline,
                None,
                "no measured column: expected at least one of `g<i>_x`, `g<i>_y`, `g<i>_z`, `g<i>_theta`, `cable<k>_len`, `cable<k>_tension`".into(),
            ));
        }
        // Declared sensor resolutions: `# resolution: NAME=STEP NAME=STEP`.
        for (no, line) in src.lines().enumerate() {
            let no = no + 1;
            let Some(rest) = line.trim_start().strip_prefix('#') else {
                continue;
            };
            // The keyword in any case (`# Resolution:` too).
            let rest = rest.trim_start();
            let keyword = "resolution:";
            let Some(list) = rest
                .get(..keyword.len())
                .filter(|k| k.eq_ignore_ascii_case(keyword))
                .map(|_| &rest[keyword.len()..])
            else {
                continue;
            };
            for item in list.split_whitespace() {
                let expected = "expected `NAME=STEP` pairs separated by spaces, NAME a measured column of this file and STEP its sensor's resolution in the column's unit (a finite number > 0)";
                let Some((name, value)) = item.split_once('=') else {
                    return Err(err(no, None, format!("resolution `{item}`: {expected}")));
                };
                let Some(ch) = channels.iter_mut().find(|c| c.name() == name) else {
                    return Err(err(
                        no,
                        None,
                        format!(
                            "resolution of `{name}`: the header has no such measured column; {expected}"
                        ),
                    ));
                };
                let step = value
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite() && *v > 0.0 && *v <= MAX_MAGNITUDE)
                    .ok_or_else(|| {
                        err(
                            no,
                            None,
                            format!("resolution of `{name}` = `{value}`: {expected}"),
                        )
                    })?;
                if ch.resolution.replace(step).is_some() {
                    return Err(err(no, None, format!("resolution of `{name}` given twice")));
                }
            }
        }
        let mut times = Vec::new();
        for row in rows {
            let row = row.map_err(row_err)?;
            let no = row.line;
            if row.cells.len() != cols.len() {
                return Err(err(
                    no,
                    None,
                    format!(
                        "{} cells: expected {} (one per header column)",
                        row.cells.len(),
                        cols.len()
                    ),
                ));
            }
            for (k, cell) in row.cells.iter().enumerate() {
                let c = cell.column;
                let text = cell.text.as_str();
                if k == t_col {
                    let t: f64 = text
                        .parse()
                        .ok()
                        .filter(|t: &f64| t.is_finite() && t.abs() <= 1e9)
                        .ok_or_else(|| {
                            err(
                                no,
                                Some(c),
                                format!("t = `{text}`: expected a time in s (a finite number within ±1e9)"),
                            )
                        })?;
                    if let Some(&prev) = times.last()
                        && t <= prev
                    {
                        return Err(err(
                            no,
                            Some(c),
                            format!(
                                "t = {t} is not after the previous sample's {prev}: expected strictly increasing times"
                            ),
                        ));
                    }
                    times.push(t);
                    continue;
                }
                let Some(ch) = cols[k] else { continue };
                let v = if text.is_empty() {
                    None
                } else {
                    match text.parse::<f64>() {
                        Ok(v) if v.is_finite() && v.abs() <= MAX_MAGNITUDE => Some(v),
                        Ok(v) if v.is_finite() => {
                            return Err(err(
                                no,
                                Some(c),
                                format!(
                                    "{} = {}: expected a magnitude of at most {} {} (a robot's positions, angles and cable forces are far smaller; is the unit right?)",
                                    channels[ch].name(),
                                    crate::text::num(v),
                                    crate::text::num(MAX_MAGNITUDE),
                                    channels[ch].quantity.unit()
                                ),
                            ));
                        }
                        _ => {
                            return Err(err(
                                no,
                                Some(c),
                                format!(
                                    "{} = `{text}`: expected a number ({}) or an empty cell for a missing sample",
                                    channels[ch].name(),
                                    channels[ch].quantity.unit()
                                ),
                            ));
                        }
                    }
                };
                channels[ch].values.push(v);
            }
        }
        if times.len() < 2 {
            return Err(MeasuredError {
                file: file.into(),
                line: None,
                column: None,
                message: format!("{} sample rows: expected at least 2", times.len()),
            });
        }
        channels.retain(|c| c.count() > 0);
        if channels.is_empty() {
            return Err(MeasuredError {
                file: file.into(),
                line: None,
                column: None,
                message: "every measured cell is empty: expected at least one sample".into(),
            });
        }
        channels.sort_by_key(|c| (c.quantity.is_cable(), c.guider, c.quantity));
        Ok(Self { times, channels })
    }

    /// Read a measured CSV file.
    pub fn load(path: &Path) -> Result<Self, MeasuredError> {
        use std::io::Read;
        let file = path.display().to_string();
        let fail = |message: String| MeasuredError {
            file: file.clone(),
            line: None,
            column: None,
            message,
        };
        let f =
            std::fs::File::open(path).map_err(|e| fail(format!("cannot read the file: {e}")))?;
        let mut bytes = Vec::new();
        f.take(MAX_FILE_BYTES + 1)
            .read_to_end(&mut bytes)
            .map_err(|e| fail(format!("cannot read the file: {e}")))?;
        if bytes.len() as u64 > MAX_FILE_BYTES {
            return Err(fail(format!(
                "larger than {} MiB: expected a measured run's CSV (hours at camera rates stay far below)",
                MAX_FILE_BYTES >> 20
            )));
        }
        let src = String::from_utf8(bytes).map_err(|e| {
            fail(format!(
                "not UTF-8 text (byte {}): expected a CSV file",
                e.utf8_error().valid_up_to()
            ))
        })?;
        Self::from_csv(&src, &file)
    }

    /// Check the cable channels against a robot of `cables` cables.
    pub fn check_cables(&self, cables: usize, file: &str) -> Result<(), MeasuredError> {
        if let Some(c) = self
            .channels
            .iter()
            .find(|c| c.quantity.is_cable() && c.guider > cables)
        {
            return Err(MeasuredError {
                file: file.into(),
                line: Some(1),
                column: None,
                message: format!(
                    "column `{}`: the robot has cables 1..{cables}: expected cable1..cable{cables}",
                    c.name()
                ),
            });
        }
        Ok(())
    }

    /// Check the guiders against a robot of `n` guiders.
    pub fn check_guiders(&self, n: usize, file: &str) -> Result<(), MeasuredError> {
        if let Some(c) = self
            .channels
            .iter()
            .find(|c| !c.quantity.is_cable() && c.guider > n)
        {
            return Err(MeasuredError {
                file: file.into(),
                line: Some(1),
                column: None,
                message: format!(
                    "column `{}`: the robot has guiders 1..{n}: expected g1..g{n}",
                    c.name()
                ),
            });
        }
        Ok(())
    }

    /// The observed guiders (positions or θ), sorted.
    pub fn guiders(&self) -> Vec<usize> {
        let mut g: Vec<usize> = self
            .channels
            .iter()
            .filter(|c| !c.quantity.is_cable())
            .map(|c| c.guider)
            .collect();
        g.sort_unstable();
        g.dedup();
        g
    }

    /// Whether any cable channel (length or tension) was measured.
    pub fn has_cables(&self) -> bool {
        self.channels.iter().any(|c| c.quantity.is_cable())
    }

    /// Whether any guider position was measured.
    pub fn has_positions(&self) -> bool {
        self.channels.iter().any(|c| c.quantity.is_position())
    }

    /// Write as CSV (shortest round-trip floats; empty cells for missing;
    /// declared resolutions on a `# resolution:` line first).
    pub fn to_csv(&self) -> String {
        // Writing into memory cannot fail, and names and numbers are ASCII.
        const IN_MEMORY: &str = "CSV written into memory";
        let mut w = crate::csvio::Writer::new(Vec::new());
        let declared: Vec<String> = self
            .channels
            .iter()
            .filter_map(|c| c.resolution.map(|q| format!("{}={q}", c.name())))
            .collect();
        let mut names = vec!["t".to_string()];
        names.extend(self.channels.iter().map(Channel::name));
        w.names(&names).expect(IN_MEMORY);
        for (k, t) in self.times.iter().enumerate() {
            let row = std::iter::once(Some(*t)).chain(self.channels.iter().map(|c| c.values[k]));
            w.values(row).expect(IN_MEMORY);
        }
        let body = String::from_utf8(w.into_inner().expect(IN_MEMORY)).expect(IN_MEMORY);
        if declared.is_empty() {
            body
        } else {
            format!("# resolution: {}\n{body}", declared.join(" "))
        }
    }
}
