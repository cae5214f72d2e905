//! CSV through the `csv` crate, shaped for srcbot's files: rows with their
//! 1-based line and each cell's 1-based column (for `file:line:column`
//! errors), comment lines (`#`) and blank lines skipped, cells trimmed; and
//! a writer of float rows in Rust's shortest round-trip form, so that a file
//! read back gives the same `f64` values bit for bit.

use std::io::Write;

/// One cell of a row: its text, trimmed, and the 1-based column (in
/// characters) where that text starts.
#[derive(Clone, Debug, PartialEq)]
pub struct Cell {
    pub column: usize,
    pub text: String,
}

/// One non-blank, non-comment row.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// 1-based line of the row's start.
    pub line: usize,
    pub cells: Vec<Cell>,
}

/// A row the `csv` reader could not split (an unterminated quote, say).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("line {line}: {message}")]
pub struct RowError {
    pub line: usize,
    pub message: String,
}

/// The rows of `src`: every record with at least one non-blank cell and not
/// starting with `#` (after leading blanks). Any number of cells per row:
/// the caller checks the count against its header.
pub fn rows(src: &str) -> impl Iterator<Item = Result<Row, RowError>> {
    // The reader ends a record at a CR and counts lines at LF, so after a
    // CRLF it would place the next row on the previous line: line ends
    // become LF first.
    let text = if src.contains('\r') {
        src.replace("\r\n", "\n").replace('\r', "\n")
    } else {
        src.to_string()
    };
    // The reader's own line count is off after a skipped empty line, so a
    // row's line comes from its byte offset: past any empty lines there,
    // one more than the line ends before it.
    let bytes = text.into_bytes();
    let line_of = {
        let ends: Vec<usize> = (0..bytes.len()).filter(|&i| bytes[i] == b'\n').collect();
        let empty_from: Vec<bool> = (0..bytes.len()).map(|i| bytes[i] == b'\n').collect();
        move |offset: u64| {
            let mut b = offset as usize;
            while empty_from.get(b).copied().unwrap_or(false) {
                b += 1;
            }
            ends.partition_point(|&e| e < b) + 1
        }
    };
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::None)
        .terminator(csv::Terminator::Any(b'\n'))
        .from_reader(std::io::Cursor::new(bytes));
    let mut record = csv::StringRecord::new();
    let mut last_line = 0usize;
    std::iter::from_fn(move || {
        loop {
            match reader.read_record(&mut record) {
                Ok(false) => return None,
                Ok(true) => {}
                Err(e) => {
                    let line = e.position().map_or(last_line + 1, |p| line_of(p.byte()));
                    return Some(Err(RowError {
                        line,
                        message: format!("not a CSV row: {e}"),
                    }));
                }
            }
            let line = record
                .position()
                .map_or(last_line + 1, |p| line_of(p.byte()));
            last_line = line;
            let first = record.get(0).unwrap_or("");
            if first.trim_start().starts_with('#') || record.iter().all(|c| c.trim().is_empty()) {
                continue;
            }
            let mut column = 1usize;
            let cells = record
                .iter()
                .map(|raw| {
                    let lead = raw.chars().count() - raw.trim_start().chars().count();
                    let cell = Cell {
                        column: column + lead,
                        text: raw.trim().to_string(),
                    };
                    column += raw.chars().count() + 1;
                    cell
                })
                .collect();
            return Some(Ok(Row { line, cells }));
        }
    })
}

/// Writes CSV rows: a header of names, then rows of numbers (shortest
/// round-trip form; `None` as an empty cell).
pub struct Writer<W: Write> {
    inner: csv::Writer<W>,
    cell: String,
}

impl<W: Write> Writer<W> {
    pub fn new(w: W) -> Self {
        Self {
            inner: csv::WriterBuilder::new()
                .terminator(csv::Terminator::Any(b'\n'))
                // Rows of any length: the caller keeps them to its header.
                .flexible(true)
                .from_writer(w),
            cell: String::new(),
        }
    }

    /// One row of names (the header).
    pub fn names<S: AsRef<str>>(&mut self, names: &[S]) -> std::io::Result<()> {
        self.inner
            .write_record(names.iter().map(|s| s.as_ref()))
            .map_err(into_io)
    }

    /// One row of values; `None` is an empty cell.
    pub fn values(&mut self, values: impl IntoIterator<Item = Option<f64>>) -> std::io::Result<()> {
        use std::fmt::Write as _;
        for v in values {
            self.cell.clear();
            if let Some(v) = v {
                let _ = write!(self.cell, "{v}");
            }
            self.inner.write_field(&self.cell).map_err(into_io)?;
        }
        self.inner.write_record(None::<&[u8]>).map_err(into_io)
    }

    /// One row of mixed cells, already formatted.
    pub fn cells<S: AsRef<str>>(&mut self, cells: &[S]) -> std::io::Result<()> {
        self.names(cells)
    }

    /// Flush and give back the underlying writer.
    pub fn into_inner(self) -> std::io::Result<W> {
        self.inner
            .into_inner()
            .map_err(|e| std::io::Error::other(e.error().to_string()))
    }

    /// Flush what is buffered.
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

fn into_io(e: csv::Error) -> std::io::Error {
    match e.into_kind() {
        csv::ErrorKind::Io(e) => e,
        other => std::io::Error::other(format!("{other:?}")),
    }
}

/// What a guider column (`g<i>_<field>`) holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum GuiderField {
    /// Position along world x, m.
    X,
    /// Position along world y, m.
    Y,
    /// Position along world z, m.
    Z,
    /// Bending angle θ of the guider's segment, rad.
    Theta,
    /// Bending direction φ of the segment, rad.
    Phi,
    /// Twist ψ of the segment, rad.
    Psi,
    /// Arc length of the segment, m.
    Len,
}

impl GuiderField {
    /// Every field, in the order `srcbot simulate` writes them.
    pub const ALL: [GuiderField; 7] = [
        GuiderField::X,
        GuiderField::Y,
        GuiderField::Z,
        GuiderField::Theta,
        GuiderField::Phi,
        GuiderField::Psi,
        GuiderField::Len,
    ];

    /// The column's suffix after `g<i>_`.
    pub fn suffix(self) -> &'static str {
        match self {
            GuiderField::X => "x",
            GuiderField::Y => "y",
            GuiderField::Z => "z",
            GuiderField::Theta => "theta",
            GuiderField::Phi => "phi",
            GuiderField::Psi => "psi",
            GuiderField::Len => "len",
        }
    }
}

/// What a cable column (`cable<k>_<field>`) holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum CableField {
    /// Length from the base plate to the cable's end, m.
    Len,
    /// Tension, N.
    Tension,
}

impl CableField {
    /// The column's suffix after `cable<k>_`.
    pub fn suffix(self) -> &'static str {
        match self {
            CableField::Len => "len",
            CableField::Tension => "tension",
        }
    }
}

/// A column of a trajectory, measured-run or tracker CSV. The one grammar
/// of these names: [`Column::parse`] reads them, `Display` writes them, for
/// `srcbot simulate`, the measured runs, the tracker stream and the
/// hardware session's export alike.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Column {
    /// `t`, s.
    Time,
    /// `g<i>_<field>`, guider i (1 = bottom).
    Guider(usize, GuiderField),
    /// `cable<k>_<field>`, cable k (1-based, the robot's cable order).
    Cable(usize, CableField),
    /// `energy`, J.
    Energy,
}

/// A column name outside the grammar, and why.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("column `{name}`: {why}")]
pub struct ColumnError {
    /// The name as written.
    pub name: String,
    /// What is wrong and what was expected.
    pub why: String,
}

/// The words for the names [`Column::parse`] reads.
pub const COLUMN_GRAMMAR: &str = "expected `t`, `energy`, `g<i>_x`, `_y`, `_z`, `_theta`, `_phi`, `_psi` or `_len`, `cable<k>_len` or `cable<k>_tension`, with i and k whole numbers ≥ 1 written in digits";

impl Column {
    /// Reads a column name. The number of a guider or cable is decimal
    /// digits only and at least 1: `g+5_x` and `g 5_x` are no column.
    pub fn parse(name: &str) -> Result<Column, ColumnError> {
        let bad = |why: String| ColumnError {
            name: name.to_owned(),
            why,
        };
        match name {
            "t" => return Ok(Column::Time),
            "energy" => return Ok(Column::Energy),
            _ => {}
        }
        let (what, rest) = if let Some(r) = name.strip_prefix("cable") {
            ("cable", r)
        } else if let Some(r) = name.strip_prefix('g') {
            ("guider", r)
        } else {
            return Err(bad(COLUMN_GRAMMAR.to_owned()));
        };
        let Some((num, field)) = rest.split_once('_') else {
            return Err(bad(COLUMN_GRAMMAR.to_owned()));
        };
        if num.is_empty() || !num.bytes().all(|b| b.is_ascii_digit()) {
            return Err(bad(format!(
                "the {what} number `{num}` is not decimal digits; {COLUMN_GRAMMAR}"
            )));
        }
        let index = num
            .parse::<usize>()
            .ok()
            .filter(|i| *i >= 1)
            .ok_or_else(|| bad(format!("{what} {num}: {COLUMN_GRAMMAR}")))?;
        if what == "cable" {
            let f = match field {
                "len" => CableField::Len,
                "tension" => CableField::Tension,
                _ => return Err(bad(COLUMN_GRAMMAR.to_owned())),
            };
            return Ok(Column::Cable(index, f));
        }
        GuiderField::ALL
            .into_iter()
            .find(|f| f.suffix() == field)
            .map(|f| Column::Guider(index, f))
            .ok_or_else(|| bad(COLUMN_GRAMMAR.to_owned()))
    }
}

impl std::fmt::Display for Column {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Column::Time => f.write_str("t"),
            Column::Energy => f.write_str("energy"),
            Column::Guider(i, q) => write!(f, "g{i}_{}", q.suffix()),
            Column::Cable(k, q) => write!(f, "cable{k}_{}", q.suffix()),
        }
    }
}

/// The position columns of `guiders` after `t`: `t,g<i>_x,g<i>_y,g<i>_z,...`
/// (a tracker stream's header).
pub fn position_header(guiders: &[usize]) -> Vec<String> {
    let mut h = vec![Column::Time.to_string()];
    for &g in guiders {
        for f in [GuiderField::X, GuiderField::Y, GuiderField::Z] {
            h.push(Column::Guider(g, f).to_string());
        }
    }
    h
}

/// CSV text built in memory through [`Writer`] (a file's whole content, or
/// one line of a stream). Writing into memory cannot fail and the writer
/// takes rows of any length, so its methods return nothing.
pub struct Text {
    w: Writer<Vec<u8>>,
}

impl Text {
    /// Text that starts with `head`, raw lines written as they are (the
    /// comment lines of a file, each with its line end).
    pub fn new(head: &str) -> Text {
        Text {
            w: Writer::new(head.as_bytes().to_vec()),
        }
    }

    /// One row of names, as [`Writer::names`].
    pub fn names<S: AsRef<str>>(&mut self, names: &[S]) {
        let _ = self.w.names(names);
    }

    /// One row of values, as [`Writer::values`].
    pub fn values(&mut self, values: impl IntoIterator<Item = Option<f64>>) {
        let _ = self.w.values(values);
    }

    /// The text.
    pub fn finish(self) -> String {
        let bytes = self.w.into_inner().unwrap_or_default();
        String::from_utf8(bytes)
            .unwrap_or_else(|e| String::from_utf8_lossy(e.as_bytes()).into_owned())
    }

    /// The text of the only row written, without its line end.
    pub fn line(self) -> String {
        let mut s = self.finish();
        if s.ends_with('\n') {
            s.pop();
        }
        s
    }
}

/// One CSV line of names (no line end), as [`Writer::names`] writes it.
pub fn names_line<S: AsRef<str>>(names: &[S]) -> String {
    let mut t = Text::new("");
    t.names(names);
    t.line()
}

/// One CSV line of values (no line end), as [`Writer::values`] writes it:
/// for streams written a line at a time.
pub fn values_line(values: impl IntoIterator<Item = Option<f64>>) -> String {
    let mut t = Text::new("");
    t.values(values);
    t.line()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn texts(r: &Row) -> Vec<(usize, &str)> {
        r.cells
            .iter()
            .map(|c| (c.column, c.text.as_str()))
            .collect()
    }

    #[test]
    fn rows_keep_lines_and_columns() {
        let src =
            "# a comment\nt, g5_x\n\n   \n  # indented comment\n0.0,  1.5\r\n1,\"2\"\r\n\r\n3,4\n";
        let rows: Vec<Row> = rows(src).map(|r| r.unwrap()).collect();
        assert_eq!(rows.len(), 4);
        assert_eq!(rows[0].line, 2);
        assert_eq!(texts(&rows[0]), vec![(1, "t"), (4, "g5_x")]);
        assert_eq!(rows[1].line, 6);
        assert_eq!(texts(&rows[1]), vec![(1, "0.0"), (7, "1.5")]);
        assert_eq!(rows[2].line, 7);
        assert_eq!(texts(&rows[2])[1].1, "2");
        // CRLF line ends count one line each.
        assert_eq!(rows[3].line, 9);
    }

    #[test]
    fn column_names_read_back_as_written() {
        for c in [
            Column::Time,
            Column::Energy,
            Column::Guider(12, GuiderField::Theta),
            Column::Guider(1, GuiderField::Len),
            Column::Cable(3, CableField::Tension),
            Column::Cable(10, CableField::Len),
        ] {
            assert_eq!(Column::parse(&c.to_string()), Ok(c), "{c}");
        }
        assert_eq!(Column::Guider(5, GuiderField::X).to_string(), "g5_x");
        assert_eq!(Column::Cable(2, CableField::Len).to_string(), "cable2_len");
        assert_eq!(
            position_header(&[2, 5]).join(","),
            "t,g2_x,g2_y,g2_z,g5_x,g5_y,g5_z"
        );
    }

    #[test]
    fn column_numbers_are_digits_at_least_one() {
        // `+5` and ` 5` parse as integers, but a column's number is digits.
        for name in ["g+5_x", "g 5_x", "cable+1_len", "g-1_x"] {
            let e = Column::parse(name).unwrap_err();
            assert!(e.to_string().contains("is not decimal digits"), "{e}");
            assert!(
                e.to_string().starts_with(&format!("column `{name}`")),
                "{e}"
            );
        }
        for name in ["g0_x", "cable0_len", "g99999999999999999999999_x"] {
            assert!(Column::parse(name).is_err(), "{name}");
        }
        for name in ["g5_q", "cable1_theta", "tt", "", "g5", "x"] {
            let e = Column::parse(name).unwrap_err();
            assert!(e.why.contains(COLUMN_GRAMMAR), "{e}");
        }
    }

    #[test]
    fn text_lines_match_the_file_writer() {
        let mut t = Text::new("# a comment\n");
        t.names(&["t", "a"]);
        t.values([Some(0.1 + 0.2), None]);
        t.values([Some(1.0), Some(-2.5), Some(f64::NAN)]);
        assert_eq!(
            t.finish(),
            "# a comment\nt,a\n0.30000000000000004,\n1,-2.5,NaN\n"
        );
        assert_eq!(values_line([Some(1.0), Some(2e-7)]), "1,0.0000002");
        assert_eq!(names_line(&["t", "g5_x"]), "t,g5_x");
    }

    #[test]
    fn ragged_rows_are_returned_for_the_caller_to_check() {
        let rows: Vec<Row> = rows("a,b,c\n1,2\n1,2,3,4\n").map(|r| r.unwrap()).collect();
        let counts: Vec<usize> = rows.iter().map(|r| r.cells.len()).collect();
        assert_eq!(counts, vec![3, 2, 4]);
    }

    #[test]
    fn values_round_trip_bit_for_bit() {
        let vals = [
            0.1 + 0.2,
            -1e-300,
            6.02214076e23,
            f64::MIN_POSITIVE,
            1.0 / 3.0,
        ];
        let mut w = Writer::new(Vec::new());
        w.names(&["a", "b", "c", "d", "e", "f"]).unwrap();
        w.values(vals.iter().map(|&v| Some(v)).chain([None]))
            .unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        assert!(text.ends_with(",\n"), "{text}");
        let rows: Vec<Row> = rows(&text).map(|r| r.unwrap()).collect();
        for (k, v) in vals.iter().enumerate() {
            let back: f64 = rows[1].cells[k].text.parse().unwrap();
            assert_eq!(back.to_bits(), v.to_bits());
        }
        assert_eq!(rows[1].cells[5].text, "");
    }
}
