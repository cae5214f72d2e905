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
