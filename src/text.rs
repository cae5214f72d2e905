//! Text helpers shared by the file readers and error messages: the one
//! number formatter ([`fmt`] and its modes, [`Num`]) and input text with
//! its encoding quirks removed.

use std::borrow::Cow;

/// How [`fmt`] writes a number: the crate's one number formatter, in the
/// modes its outputs have always used (each output keeps its mode, so its
/// bytes stay the same).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Num {
    /// Rust's shortest round-trip form for magnitudes in [1e-4, 1e6) and
    /// for 0 and non-finite values, scientific notation outside (`1e-300`,
    /// not 300 digits): a value quoted back from a file in an error message
    /// ([`num`]).
    Exact,
    /// Four significant digits, fixed point for magnitudes in [1e-3, 1e5)
    /// (`0.1006`, `12.35`, `12345`), `{:.3e}` outside (`1.235e-5`), `0` for
    /// ±0, non-finite as Rust writes it: the discrepancy workflow's
    /// messages, `report.md`, the command line's summary and the
    /// hidden-effect matrix's text.
    Sig4,
    /// Four significant digits, fixed point for the decades 1e-4 to 1e5
    /// (up to below 1e6), `{:.3e}` outside, ±0 and non-finite as Rust
    /// writes them (`0`, `-0`): the app's report panel.
    Sig4Wide,
    /// Six decimals for magnitudes in [1e-3, 1e9) and for ±0 (`0.100600`),
    /// `{:.6e}` outside: the stiffness table's messages.
    Fixed6,
    /// Three decimals for magnitudes in [1e-3, 1e6) (`0.050`), [`Num::Exact`]
    /// outside: the hardware config's messages.
    Fixed3,
}

/// `v` written in the mode `mode` (see [`Num`]).
pub fn fmt(v: f64, mode: Num) -> String {
    let a = v.abs();
    match mode {
        Num::Exact => {
            if v == 0.0 || !v.is_finite() || (1e-4..1e6).contains(&a) {
                format!("{v}")
            } else {
                format!("{v:e}")
            }
        }
        Num::Sig4 => {
            if !v.is_finite() {
                format!("{v}")
            } else if v == 0.0 {
                "0".into()
            } else if (1e-3..1e5).contains(&a) {
                let d = (3 - a.log10().floor() as i32).max(0) as usize;
                format!("{v:.d$}")
            } else {
                format!("{v:.3e}")
            }
        }
        Num::Sig4Wide => {
            if v == 0.0 || !v.is_finite() {
                return format!("{v}");
            }
            let mag = a.log10().floor();
            if !(-4.0..6.0).contains(&mag) {
                return format!("{v:.3e}");
            }
            let decimals = (3.0 - mag).max(0.0) as usize;
            format!("{v:.decimals$}")
        }
        Num::Fixed6 => {
            if v == 0.0 || (1e-3..1e9).contains(&a) {
                format!("{v:.6}")
            } else {
                format!("{v:.6e}")
            }
        }
        Num::Fixed3 => {
            if v.is_finite() && (1e-3..1e6).contains(&a) {
                format!("{v:.3}")
            } else {
                fmt(v, Num::Exact)
            }
        }
    }
}

/// `v` for a message, [`Num::Exact`].
pub fn num(v: f64) -> String {
    fmt(v, Num::Exact)
}

/// [`Num::Exact`] for an `f32`, in the f32's own shortest form (`1e-30`,
/// not the digits of its f64 widening).
pub fn num32(v: f32) -> String {
    let a = v.abs();
    if v == 0.0 || !v.is_finite() || (1e-4..1e6).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// A parser's message in the words of a file's reader: the Rust type names
/// serde puts into its messages (`expected usize`, `as i128`) become what
/// the value should be.
pub fn plain_words(message: &str) -> String {
    const WORDS: [(&str, &str); 14] = [
        ("expected usize", "expected a whole number ≥ 0"),
        ("expected u64", "expected a whole number ≥ 0"),
        ("expected u32", "expected a whole number ≥ 0"),
        ("expected u16", "expected a whole number ≥ 0"),
        ("expected u8", "expected a whole number from 0 to 255"),
        ("expected i64", "expected a whole number"),
        ("expected i32", "expected a whole number"),
        ("expected f64", "expected a number"),
        ("expected f32", "expected a number"),
        ("expected a boolean", "expected true or false"),
        (" as i128", ""),
        (" as u128", ""),
        ("expected struct ", "expected a table "),
        ("expected a sequence", "expected an array"),
    ];
    let mut out = message.to_owned();
    for (from, to) in WORDS {
        out = out.replace(from, to);
    }
    out
}

/// A line that could not be written to stdout: its reader has gone (a
/// `head` that has read enough closes the pipe) or the device failed.
#[derive(Debug, thiserror::Error)]
#[error("cannot write <stdout>: {0}")]
pub struct StdoutError(pub std::io::Error);

// By hand rather than `#[from]`, which would also make the io error the
// source and print its text twice in an error chain.
impl From<std::io::Error> for StdoutError {
    fn from(e: std::io::Error) -> Self {
        StdoutError(e)
    }
}

/// Writes `args` and a newline to stdout and flushes it. A closed pipe is
/// an error returned to the caller, never a panic (as `println!` would).
pub fn print_line(args: std::fmt::Arguments<'_>) -> Result<(), StdoutError> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    out.write_fmt(args)?;
    out.write_all(b"\n")?;
    out.flush()?;
    Ok(())
}

/// Text of an input file as the parsers expect it: without a leading UTF-8
/// byte-order mark (which editors on Windows add and which is invisible in
/// messages), and with old Mac line ends (a bare CR) turned into LF, so line
/// numbers count and no raw CR reaches a message. CRLF is left as it is.
pub fn source_text(raw: &str) -> Cow<'_, str> {
    let s = raw.strip_prefix('\u{feff}').unwrap_or(raw);
    let bare_cr = s
        .as_bytes()
        .iter()
        .enumerate()
        .any(|(i, &b)| b == b'\r' && s.as_bytes().get(i + 1) != Some(&b'\n'));
    if !bare_cr {
        return Cow::Borrowed(s);
    }
    let mut out = String::with_capacity(s.len());
    let mut chars = s.chars().peekable();
    while let Some(c) = chars.next() {
        if c == '\r' {
            if chars.peek() == Some(&'\n') {
                out.push('\r');
            } else {
                out.push('\n');
            }
        } else {
            out.push(c);
        }
    }
    Cow::Owned(out)
}

/// Where a TOML file's text holds more than its typed value kept.
#[derive(Clone, Debug, PartialEq)]
pub struct ShapeError {
    /// Byte offset of the value at fault in the text.
    pub offset: usize,
    /// Dotted key path, e.g. `actuation.2.forces` or `robot.gravity`.
    pub path: String,
    /// What is wrong and what was expected.
    pub message: String,
}

/// Compares the parsed text of a TOML file with `typed`, the value serde
/// read from it, written back: an array in the text with another number of
/// elements than the typed value holds (`forces = [1, 2, 3, 4]` read into
/// three forces) is an error, and so is a key in the text that the typed
/// value does not write back inside a table whose path starts with one of
/// `unknown_under` (tables read through `#[serde(flatten)]`, where
/// `deny_unknown_fields` does not act). Keys and arrays the typed value
/// leaves out when writing (defaults skipped on output) are not compared.
pub fn check_shape<T: serde::Serialize>(
    src: &str,
    typed: &T,
    unknown_under: &[&str],
) -> Result<(), ShapeError> {
    let Ok(raw) = toml::de::DeTable::parse(src) else {
        // Not TOML at all: serde has reported that already.
        return Ok(());
    };
    let Ok(back) = toml::Table::try_from(typed) else {
        return Ok(());
    };
    walk_table(raw.get_ref(), &back, "", unknown_under)
}

fn join(path: &str, key: &str) -> String {
    if path.is_empty() {
        key.to_owned()
    } else {
        format!("{path}.{key}")
    }
}

fn walk_table(
    raw: &toml::de::DeTable<'_>,
    back: &toml::Table,
    path: &str,
    unknown_under: &[&str],
) -> Result<(), ShapeError> {
    for (k, v) in raw.iter() {
        let key: &str = k.get_ref();
        let here = join(path, key);
        match back.get(key) {
            Some(b) => walk_value(v, b, &here, unknown_under)?,
            None if unknown_under.iter().any(|u| {
                !path.is_empty() && (path == *u || path.starts_with(&format!("{u}.")))
            }) =>
            {
                return Err(ShapeError {
                    offset: k.span().start,
                    path: here,
                    message: format!("unknown key `{key}`"),
                });
            }
            None => {}
        }
    }
    Ok(())
}

fn walk_value(
    raw: &toml::Spanned<toml::de::DeValue<'_>>,
    back: &toml::Value,
    path: &str,
    unknown_under: &[&str],
) -> Result<(), ShapeError> {
    use toml::de::DeValue;
    match (raw.get_ref(), back) {
        (DeValue::Table(t), toml::Value::Table(b)) => walk_table(t, b, path, unknown_under),
        (DeValue::Array(a), toml::Value::Array(b)) => {
            if a.len() != b.len() {
                return Err(ShapeError {
                    offset: raw.span().start,
                    path: path.to_owned(),
                    message: format!(
                        "`{}` has {} elements: expected {}",
                        path.rsplit('.')
                            .find(|p| p.parse::<usize>().is_err())
                            .unwrap_or(path),
                        a.len(),
                        b.len()
                    ),
                });
            }
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                walk_value(x, y, &join(path, &i.to_string()), unknown_under)?;
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_stay_short() {
        assert_eq!(num(1e-300), "1e-300");
        assert_eq!(num(-2.5e200), "-2.5e200");
        assert_eq!(num(0.001), "0.001");
        assert_eq!(num(1.5), "1.5");
        assert_eq!(num(0.0), "0");
        assert_eq!(num(1e15), "1e15");
        assert_eq!(num(1e9), "1e9");
        assert_eq!(num(15.0), "15");
        assert_eq!(num(f64::NAN), "NaN");
        assert_eq!(num32(1e-30), "1e-30");
        assert_eq!(num32(0.6), "0.6");
        for v in [1e-300, 3.7e-5, 123.456, 999999.5, 9.99e14, 1e308, -1e-9] {
            assert!(num(v).len() <= 24, "{}", num(v));
            assert_eq!(num(v).parse::<f64>().unwrap(), v, "round trip");
        }
    }

    /// The modes print as the outputs that use them always have (the
    /// reference: the helpers each output had, kept byte for byte).
    #[test]
    fn each_mode_keeps_its_form() {
        assert_eq!(fmt(0.1006, Num::Sig4), "0.1006");
        assert_eq!(fmt(12345.0, Num::Sig4), "12345");
        assert_eq!(fmt(1.23456e-5, Num::Sig4), "1.235e-5");
        assert_eq!(fmt(2e-4, Num::Sig4), "2.000e-4");
        assert_eq!(fmt(-0.0, Num::Sig4), "0");
        assert_eq!(fmt(f64::NAN, Num::Sig4), "NaN");
        // The panel's mode is fixed one decade further each way.
        assert_eq!(fmt(2e-4, Num::Sig4Wide), "0.0002000");
        assert_eq!(fmt(123456.0, Num::Sig4Wide), "123456");
        assert_eq!(fmt(123456.0, Num::Sig4), "1.235e5");
        assert_eq!(fmt(-0.0, Num::Sig4Wide), "-0");
        assert_eq!(fmt(0.1006, Num::Fixed6), "0.100600");
        assert_eq!(fmt(0.0, Num::Fixed6), "0.000000");
        assert_eq!(fmt(2e-9, Num::Fixed6), "2.000000e-9");
        assert_eq!(fmt(0.05, Num::Fixed3), "0.050");
        assert_eq!(fmt(1e-9, Num::Fixed3), "1e-9");
        assert_eq!(fmt(1.5, Num::Exact), num(1.5));
    }

    #[derive(serde::Serialize, serde::Deserialize)]
    struct Doc {
        forces: [f64; 3],
        #[serde(default)]
        list: Vec<Item>,
    }
    #[derive(serde::Serialize, serde::Deserialize)]
    struct Item {
        x: [f64; 2],
        #[serde(flatten)]
        rest: std::collections::BTreeMap<String, f64>,
    }

    fn shape(src: &str) -> Result<(), ShapeError> {
        let d: Doc = toml::from_str(src).expect("serde reads it");
        check_shape(src, &d, &["list"])
    }

    #[test]
    fn extra_array_elements_are_found() {
        assert_eq!(shape("forces = [1, 2, 3]\n"), Ok(()));
        let e = shape("forces = [1, 2, 3, 4]\n").unwrap_err();
        assert_eq!((e.offset, e.path.as_str()), (9, "forces"));
        assert_eq!(e.message, "`forces` has 4 elements: expected 3");
        let src = "forces = [1, 2, 3]\n[[list]]\nx = [1, 2]\n[[list]]\nx = [1, 2, \"junk\"]\n";
        let e = shape(src).unwrap_err();
        assert_eq!(e.path, "list.1.x");
        assert_eq!(e.message, "`x` has 3 elements: expected 2");
    }

    #[test]
    fn bom_and_bare_cr_are_removed() {
        assert_eq!(source_text("\u{feff}a = 1\n"), "a = 1\n");
        assert_eq!(source_text("a = 1\rb = 2\r"), "a = 1\nb = 2\n");
        assert_eq!(source_text("a = 1\r\nb = 2\r\n"), "a = 1\r\nb = 2\r\n");
        assert!(matches!(source_text("plain\n"), Cow::Borrowed(_)));
    }

    #[test]
    fn parser_messages_name_no_rust_types() {
        assert_eq!(
            plain_words("invalid value: integer `-1`, expected usize"),
            "invalid value: integer `-1`, expected a whole number ≥ 0"
        );
        assert_eq!(
            plain_words("integer `99999999999999999999` as i128 is out of range"),
            "integer `99999999999999999999` is out of range"
        );
        assert_eq!(plain_words("expected f64"), "expected a number");
        // Text without type names is left as it is.
        assert_eq!(plain_words("unknown field `x`"), "unknown field `x`");
    }
}
