//! Output files: never written over one of the run's inputs, and written
//! through a temporary file in the same folder that is renamed into place
//! only when everything was written, so a failed run leaves neither a
//! half-written nor an empty file (and an older file of that name stays as
//! it was).

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Why an output file was not written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The output names one of the inputs (the same file, by any path).
    #[error(
        "{}: this is the input {}; refusing to write over it (choose another output file)",
        out.display(),
        input.display()
    )]
    OverwritesInput {
        /// The output path as given.
        out: PathBuf,
        /// The input it would replace, as given.
        input: PathBuf,
    },
    /// Creating, writing or renaming failed.
    #[error("cannot write {}: {err}", path.display())]
    Io {
        /// The output path as given.
        path: PathBuf,
        /// The operating system's error.
        err: std::io::Error,
    },
}

/// True when `a` and `b` name the same existing file (by device and inode on
/// Unix, so hard links and symlinks count; by canonical path elsewhere).
pub fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if let (Ok(x), Ok(y)) = (std::fs::metadata(a), std::fs::metadata(b)) {
            return x.dev() == y.dev() && x.ino() == y.ino();
        }
        false
    }
    #[cfg(not(unix))]
    {
        match (a.canonicalize(), b.canonicalize()) {
            (Ok(x), Ok(y)) => x == y,
            _ => false,
        }
    }
}

/// Refuses an output that is one of `inputs`.
pub fn check_not_input(out: &Path, inputs: &[&Path]) -> Result<(), OutputError> {
    match inputs.iter().find(|i| same_file(out, i)) {
        Some(i) => Err(OutputError::OverwritesInput {
            out: out.to_path_buf(),
            input: i.to_path_buf(),
        }),
        None => Ok(()),
    }
}

/// `p` as an absolute path that names the same place by any spelling: the
/// canonical path of an existing file, else its existing folder's
/// canonical path and its name, else `p` made absolute with `.` and `..`
/// resolved by hand.
pub fn identity(p: &Path) -> PathBuf {
    if let Ok(c) = p.canonicalize() {
        return c;
    }
    let abs = if p.is_absolute() {
        p.to_path_buf()
    } else {
        std::env::current_dir().unwrap_or_default().join(p)
    };
    if let (Some(dir), Some(name)) = (abs.parent(), abs.file_name())
        && let Ok(d) = dir.canonicalize()
    {
        return d.join(name);
    }
    let mut out = PathBuf::new();
    for c in abs.components() {
        match c {
            std::path::Component::CurDir => {}
            std::path::Component::ParentDir => {
                out.pop();
            }
            other => out.push(other),
        }
    }
    out
}

/// Why a command's outputs were refused before anything was written.
#[derive(Debug, thiserror::Error)]
pub enum OutputClash {
    /// An output names one of the command's inputs.
    #[error("{out_flag} {}: this is the input of {in_flag}; refusing to write over it (choose another path)", out.display())]
    Input {
        /// The output's flag, e.g. `--session-out`.
        out_flag: String,
        /// The output path as given.
        out: PathBuf,
        /// The input's flag, e.g. `--replay`.
        in_flag: String,
    },
    /// Two outputs name the same path.
    #[error("{a_flag} and {b_flag} both write {}: give each its own path", path.display())]
    Twice {
        /// The first output's flag.
        a_flag: String,
        /// The second output's flag.
        b_flag: String,
        /// The path as given to the first.
        path: PathBuf,
    },
    /// An output folder holds one of the inputs.
    #[error("{out_flag} {}: the folder holds the input {} ({in_flag}); refusing to write into it (choose another folder)", dir.display(), input.display())]
    FolderHoldsInput {
        /// The folder's flag.
        out_flag: String,
        /// The folder as given.
        dir: PathBuf,
        /// The input's flag.
        in_flag: String,
        /// The input as given.
        input: PathBuf,
    },
}

/// Checks a command's outputs before anything runs: no output file is one
/// of the inputs (by any spelling or link), no two outputs share a path,
/// and no output folder holds an input. Each entry is `(flag, path)`; the
/// files a folder output writes are listed among `files` too, so that
/// another output of one of those names clashes.
pub fn check_outputs(
    files: &[(&str, &Path)],
    folders: &[(&str, &Path)],
    inputs: &[(&str, &Path)],
) -> Result<(), OutputClash> {
    let same = |a: &Path, b: &Path| same_file(a, b) || identity(a) == identity(b);
    for (i, (fa, a)) in files.iter().enumerate() {
        if let Some((fi, _)) = inputs.iter().find(|(_, p)| same(a, p)) {
            return Err(OutputClash::Input {
                out_flag: fa.to_string(),
                out: a.to_path_buf(),
                in_flag: fi.to_string(),
            });
        }
        for (fb, b) in files.iter().skip(i + 1).chain(folders.iter()) {
            if same(a, b) {
                return Err(OutputClash::Twice {
                    a_flag: fa.to_string(),
                    b_flag: fb.to_string(),
                    path: a.to_path_buf(),
                });
            }
        }
    }
    for (fd, d) in folders {
        let dir = identity(d);
        if let Some((fi, p)) = inputs.iter().find(|(_, p)| identity(p).starts_with(&dir)) {
            return Err(OutputClash::FolderHoldsInput {
                out_flag: fd.to_string(),
                dir: d.to_path_buf(),
                in_flag: fi.to_string(),
                input: p.to_path_buf(),
            });
        }
    }
    Ok(())
}

/// An output file being written: bytes go to a temporary file beside
/// `path`; [`AtomicFile::commit`] renames it to `path`. Dropped without a
/// commit (an error, a panic), the temporary file is removed. An existing
/// `path` that is not a regular file (a terminal, `/dev/stdout`, a FIFO) is
/// written directly.
pub struct AtomicFile {
    path: PathBuf,
    tmp: Option<PathBuf>,
    w: Option<BufWriter<std::fs::File>>,
}

impl AtomicFile {
    /// Starts writing `path`, after checking that it is none of `inputs`.
    pub fn create(path: &Path, inputs: &[&Path]) -> Result<AtomicFile, OutputError> {
        check_not_input(path, inputs)?;
        let io = |err| OutputError::Io {
            path: path.to_path_buf(),
            err,
        };
        let special = std::fs::metadata(path).is_ok_and(|m| !m.is_file() && !m.is_dir());
        if special {
            let f = std::fs::OpenOptions::new()
                .write(true)
                .open(path)
                .map_err(io)?;
            return Ok(AtomicFile {
                path: path.to_path_buf(),
                tmp: None,
                w: Some(BufWriter::new(f)),
            });
        }
        if path.is_dir() {
            return Err(io(std::io::Error::new(
                std::io::ErrorKind::IsADirectory,
                "is a folder, expected a file name",
            )));
        }
        let name = path
            .file_name()
            .ok_or_else(|| {
                io(std::io::Error::new(
                    std::io::ErrorKind::InvalidInput,
                    "expected a file name",
                ))
            })?
            .to_string_lossy()
            .into_owned();
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty());
        let tmp_name = format!(".{name}.{}.partial", std::process::id());
        let tmp = dir.map_or_else(|| PathBuf::from(&tmp_name), |d| d.join(&tmp_name));
        let f = std::fs::File::create(&tmp).map_err(io)?;
        Ok(AtomicFile {
            path: path.to_path_buf(),
            tmp: Some(tmp),
            w: Some(BufWriter::new(f)),
        })
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Flushes and moves the file into place.
    pub fn commit(mut self) -> Result<(), OutputError> {
        let io = |err| OutputError::Io {
            path: self.path.clone(),
            err,
        };
        if let Some(w) = self.w.take() {
            let f = w.into_inner().map_err(|e| io(e.into_error()))?;
            f.sync_all()
                .or_else(|e| {
                    // Devices and pipes cannot sync; that is not a failure.
                    if self.tmp.is_none() { Ok(()) } else { Err(e) }
                })
                .map_err(io)?;
        }
        if let Some(tmp) = self.tmp.take()
            && let Err(e) = std::fs::rename(&tmp, &self.path)
        {
            let _ = std::fs::remove_file(&tmp);
            return Err(io(e));
        }
        Ok(())
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match &mut self.w {
            Some(w) => w.write(buf),
            None => Err(std::io::Error::other("file already committed")),
        }
    }
    fn flush(&mut self) -> std::io::Result<()> {
        match &mut self.w {
            Some(w) => w.flush(),
            None => Ok(()),
        }
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        self.w = None;
        if let Some(tmp) = self.tmp.take() {
            let _ = std::fs::remove_file(tmp);
        }
    }
}

/// Writes `path` in one go through [`AtomicFile`]: `write` produces the
/// content; on any error nothing is left at `path` (an existing file there
/// is kept as it was) and no temporary file remains.
pub fn write_atomic(
    path: &Path,
    inputs: &[&Path],
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), OutputError> {
    let mut f = AtomicFile::create(path, inputs)?;
    write(&mut f).map_err(|err| OutputError::Io {
        path: path.to_path_buf(),
        err,
    })?;
    f.commit()
}

/// An input file that cannot be used: where and why. Every reader of a
/// user's file (scenario, robot, session, measured run, stiffness table)
/// reports through it, so each message reads `file:line:column: what was
/// wrong and what was expected` (the line and column where known).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}{}: {message}", location(*line, *column))]
pub struct FileError {
    /// The file as given (or `builtin:<name>`).
    pub file: String,
    /// 1-based line, when known.
    pub line: Option<usize>,
    /// 1-based column, when known.
    pub column: Option<usize>,
    /// What is wrong and what was expected.
    pub message: String,
}

impl FileError {
    /// An error with no place in the file (it cannot be read, or the
    /// fault is in the whole).
    pub fn whole(file: &str, message: String) -> FileError {
        FileError {
            file: file.into(),
            line: None,
            column: None,
            message,
        }
    }

    /// An error at the line and column of byte `offset` of `src` (the
    /// start of a parser's span); without an offset, [`FileError::whole`].
    pub fn at(file: &str, src: &str, offset: Option<usize>, message: String) -> FileError {
        match offset {
            Some(o) => {
                let (l, c) = line_col(src, o);
                FileError {
                    file: file.into(),
                    line: Some(l),
                    column: Some(c),
                    message,
                }
            }
            None => FileError::whole(file, message),
        }
    }
}

/// `:line:col`, `:line` or nothing, for error messages of the form `file:line:col: …`.
pub fn location(line: Option<usize>, col: Option<usize>) -> String {
    match (line, col) {
        (Some(l), Some(c)) => format!(":{l}:{c}"),
        (Some(l), None) => format!(":{l}"),
        _ => String::new(),
    }
}

/// 1-based (line, column) of a byte offset; the column counts bytes.
pub fn line_col(src: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(src.len());
    let before = &src.as_bytes()[..offset];
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let col = before
        .iter()
        .rposition(|&b| b == b'\n')
        .map_or(offset, |p| offset - p - 1)
        + 1;
    (line, col)
}

/// Byte spans, in a TOML text, of one key and of its value.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct KeySpan {
    /// The key as written (a quoted key with its quotes).
    pub key: std::ops::Range<usize>,
    /// Its value (an array from its `[`, an inline table from its `{`).
    pub value: std::ops::Range<usize>,
}

/// A TOML text parsed once for the places of its keys ([`TomlSpans::key`]).
pub struct TomlSpans<'a> {
    src: &'a str,
    root: toml::Spanned<toml::de::DeTable<'a>>,
}

impl<'a> TomlSpans<'a> {
    /// Parses `src`; None when it is not TOML.
    pub fn parse(src: &'a str) -> Option<TomlSpans<'a>> {
        let root = toml::de::DeTable::parse(src).ok()?;
        Some(TomlSpans { src, root })
    }

    /// Where `key` is written in the table `table`, from the parser's
    /// spans: `table` is a dotted path (`""` for the top level,
    /// `actuation`, `robot.cable`, `scenario.robot`), `index` the entry of
    /// an array of tables (`[[actuation]]`; 0 for a plain table). A key that
    /// is not written gives its table's own span when the table is written
    /// as a header (`[table]`, `[[table]]`) or an inline table, for both
    /// spans; None when neither is written. The one source of the line and
    /// column of a key in the crate's messages.
    pub fn key(&self, table: &str, index: usize, key: &str) -> Option<KeySpan> {
        use toml::de::{DeTable, DeValue};
        fn get<'t, 'i>(t: &'t DeTable<'i>, name: &str) -> Option<&'t toml::Spanned<DeValue<'i>>> {
            t.iter()
                .find(|(k, _)| {
                    let k: &str = k.get_ref();
                    k == name
                })
                .map(|(_, v)| v)
        }
        let mut t: &DeTable<'_> = self.root.get_ref();
        let mut span = None;
        let parts: Vec<&str> = table.split('.').filter(|p| !p.is_empty()).collect();
        for (n, part) in parts.iter().enumerate() {
            let mut v = get(t, part)?;
            if n + 1 == parts.len() {
                match v.get_ref() {
                    DeValue::Array(a) => v = a.get(index)?,
                    _ if index > 0 => return None,
                    _ => {}
                }
            }
            t = v.get_ref().as_table()?;
            span = Some(v.span());
        }
        if let Some((k, v)) = t.iter().find(|(k, _)| {
            let k: &str = k.get_ref();
            k == key
        }) {
            return Some(KeySpan {
                key: k.span(),
                value: v.span(),
            });
        }
        // A table written as a header or inline; an implicit one (`robot` of
        // `[[robot.cable]]`, a dotted key's) spans only its name.
        let span =
            span.filter(|s| matches!(self.src.as_bytes().get(s.start), Some(b'[' | b'{')))?;
        Some(KeySpan {
            key: span.clone(),
            value: span,
        })
    }

    /// The 1-based line of [`TomlSpans::key`].
    pub fn key_line(&self, table: &str, index: usize, key: &str) -> Option<usize> {
        self.key(table, index, key)
            .map(|s| line_col(self.src, s.key.start).0)
    }
}

/// [`TomlSpans::key`] of a text parsed for this one key.
pub fn key_span(src: &str, table: &str, index: usize, key: &str) -> Option<KeySpan> {
    TomlSpans::parse(src)?.key(table, index, key)
}

/// [`TomlSpans::key_line`] of a text parsed for this one key.
pub fn key_line(src: &str, table: &str, index: usize, key: &str) -> Option<usize> {
    TomlSpans::parse(src)?.key_line(table, index, key)
}

/// Largest input text file read (scenario, session, script, config), bytes.
/// Real ones are a few kB; a larger file is a mistake (or a device such as
/// `/dev/zero`) and would otherwise be read without bound.
pub const MAX_INPUT_BYTES: u64 = 16 << 20;

/// Why an input text file was not read ([`read_input`],
/// [`read_regular_input`]). The message says what is wrong and what was
/// expected; the caller puts the file's name before it.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// Opening, reading or asking for the metadata failed.
    #[error("cannot read the file: {0}")]
    Io(std::io::Error),
    /// The file holds more than [`MAX_INPUT_BYTES`].
    #[error("larger than {} MiB: expected a text file of a few kB", MAX_INPUT_BYTES >> 20)]
    TooLarge,
    /// The bytes are not UTF-8.
    #[error("not UTF-8 text (invalid byte at offset {offset}): expected a TOML text file")]
    NotUtf8 {
        /// Byte offset of the first byte that is not valid UTF-8.
        offset: usize,
    },
    /// The path names a folder ([`read_regular_input`]).
    #[error("a folder: expected a text file")]
    Folder,
    /// The path names a FIFO, a device or a socket ([`read_regular_input`]).
    #[error("not a regular file (a FIFO, device or socket): expected a text file")]
    NotRegular,
}

// By hand rather than `#[from]`, which would also make the io error the
// source and print its text twice in an error chain.
impl From<std::io::Error> for InputError {
    fn from(e: std::io::Error) -> Self {
        InputError::Io(e)
    }
}

/// Reads a text input file of at most [`MAX_INPUT_BYTES`].
pub fn read_input(path: &Path) -> Result<String, InputError> {
    use std::io::Read;
    let f = std::fs::File::open(path)?;
    let mut bytes = Vec::new();
    f.take(MAX_INPUT_BYTES + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > MAX_INPUT_BYTES {
        return Err(InputError::TooLarge);
    }
    String::from_utf8(bytes).map_err(|e| InputError::NotUtf8 {
        offset: e.utf8_error().valid_up_to(),
    })
}

/// [`read_input`] for a file that must be a regular file: a FIFO, a device
/// (`/dev/zero`) or a socket is refused from its metadata, before it is
/// opened, so the read never waits for a writer and never runs without end.
/// For readers that must not wait (the emergency stop's config).
pub fn read_regular_input(path: &Path) -> Result<String, InputError> {
    let meta = std::fs::metadata(path)?;
    if meta.is_dir() {
        return Err(InputError::Folder);
    }
    if !meta.is_file() {
        return Err(InputError::NotRegular);
    }
    read_input(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("srcbot_files_{}_{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn key_locations_come_from_the_spans() {
        let src = "name = \"x\"\n[robot]\nguiders = 5\n\"quoted\" = 1\n\
                   [[actuation]]\nt = 0\n[[actuation]]\nt = 1\nforces = [1, 2]\n\
                   [[robot.cable]]\nend = 3\n";
        let line = |t: &str, i: usize, k: &str| key_line(src, t, i, k);
        assert_eq!(line("", 0, "name"), Some(1));
        assert_eq!(line("robot", 0, "guiders"), Some(3));
        // A quoted key is the key it names.
        assert_eq!(line("robot", 0, "quoted"), Some(4));
        assert_eq!(line("actuation", 1, "forces"), Some(9));
        assert_eq!(line("actuation", 1, "t"), Some(8));
        // A key not written: its table's header; no entry, no table: none.
        assert_eq!(line("actuation", 0, "forces"), Some(5));
        assert_eq!(line("actuation", 2, "t"), None);
        assert_eq!(line("sim", 0, "dt"), None);
        assert_eq!(line("", 0, "absent"), None);
        assert_eq!(line("robot.cable", 0, "end"), Some(11));
        // The value's span starts at the array's `[` (line 9, column 10).
        let at = key_span(src, "actuation", 1, "forces").unwrap();
        assert_eq!(line_col(src, at.value.start), (9, 10));
        // Inline tables and dotted keys, which no line scan sees.
        let inline = "robot = { guiders = 0,\n  segment_length = 1 }\nsim.dt = 2\n";
        assert_eq!(key_line(inline, "robot", 0, "segment_length"), Some(2));
        assert_eq!(key_line(inline, "robot", 0, "absent"), Some(1));
        assert_eq!(key_line(inline, "sim", 0, "dt"), Some(3));
        // The implicit `sim` of a dotted key is no place for another key.
        assert_eq!(key_line(inline, "sim", 0, "absent"), None);
        assert_eq!(key_line("not = = toml", "", 0, "not"), None);
    }

    #[test]
    fn file_errors_say_where() {
        let src = "a = 1\nbb = [1, 2]\n";
        let e = FileError::at("f.toml", src, Some(src.find('[').unwrap()), "bad".into());
        assert_eq!(e.to_string(), "f.toml:2:6: bad");
        assert_eq!(
            FileError::whole("f.toml", "bad".into()).to_string(),
            "f.toml: bad"
        );
        let line_only = FileError {
            line: Some(3),
            ..FileError::whole("f.csv", "bad".into())
        };
        assert_eq!(line_only.to_string(), "f.csv:3: bad");
        // Offsets past the end or inside a character stay in the text.
        assert_eq!(line_col("é\nx", 1), (1, 2));
        assert_eq!(line_col("a\nb", 99), (2, 2));
    }

    #[test]
    fn a_failed_write_leaves_nothing() {
        let d = dir("fail");
        let out = d.join("out.csv");
        let e = write_atomic(&out, &[], |w| {
            w.write_all(b"half")?;
            Err(std::io::Error::other("disk on fire"))
        })
        .unwrap_err();
        assert!(e.to_string().contains("disk on fire"), "{e}");
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 0, "no file left");
        // An older file of that name is kept as it was.
        std::fs::write(&out, "old").unwrap();
        let _ = write_atomic(&out, &[], |_| Err(std::io::Error::other("x")));
        assert_eq!(std::fs::read_to_string(&out).unwrap(), "old");
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1);
        write_atomic(&out, &[], |w| w.write_all(b"new")).unwrap();
        assert_eq!(std::fs::read_to_string(&out).unwrap(), "new");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn the_input_is_never_overwritten() {
        let d = dir("input");
        let input = d.join("X.toml");
        std::fs::write(&input, "keep").unwrap();
        let other_name = d.join(".").join("X.toml");
        let e = write_atomic(&other_name, &[&input], |w| w.write_all(b"new")).unwrap_err();
        assert!(matches!(e, OutputError::OverwritesInput { .. }), "{e}");
        assert!(e.to_string().contains("refusing to write over"), "{e}");
        assert_eq!(std::fs::read_to_string(&input).unwrap(), "keep");
        let _ = std::fs::remove_dir_all(&d);
    }
    #[test]
    fn a_fifo_or_device_is_refused_without_waiting() {
        let d = dir("fifo");
        let fifo = d.join("cfg.fifo");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        assert!(made.is_ok_and(|s| s.success()), "mkfifo works here");
        let start = std::time::Instant::now();
        let e = read_regular_input(&fifo).unwrap_err();
        assert!(matches!(e, InputError::NotRegular), "{e}");
        assert_eq!(
            e.to_string(),
            "not a regular file (a FIFO, device or socket): expected a text file"
        );
        let e = read_regular_input(Path::new("/dev/zero")).unwrap_err();
        assert!(matches!(e, InputError::NotRegular), "{e}");
        let e = read_regular_input(&d).unwrap_err();
        assert!(matches!(e, InputError::Folder), "{e}");
        assert_eq!(e.to_string(), "a folder: expected a text file");
        // Both answers come from metadata alone: far below a second.
        assert!(start.elapsed().as_secs_f64() < 1.0, "{:?}", start.elapsed());
        std::fs::write(d.join("ok.toml"), "a = 1").unwrap();
        assert_eq!(read_regular_input(&d.join("ok.toml")).unwrap(), "a = 1");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn outputs_are_checked_against_inputs_and_each_other() {
        let d = dir("outputs");
        let input = d.join("run.toml");
        std::fs::write(&input, "keep").unwrap();
        let other = d.join("sub");
        std::fs::create_dir_all(&other).unwrap();
        // The input by another spelling.
        let again = other.join("..").join("run.toml");
        let e = check_outputs(&[("--out", &again)], &[], &[("--script", &input)]).unwrap_err();
        assert!(matches!(e, OutputClash::Input { .. }), "{e}");
        assert!(
            e.to_string().contains("this is the input of --script"),
            "{e}"
        );
        // Two outputs that do not exist yet, one path by two spellings.
        let a = d.join("a.csv");
        let b = d.join(".").join("a.csv");
        let e = check_outputs(&[("--one", &a), ("--two", &b)], &[], &[]).unwrap_err();
        assert!(e.to_string().contains("--one and --two both write"), "{e}");
        // A folder output that holds an input.
        let e = check_outputs(&[], &[("--export", &d)], &[("--plant", &input)]).unwrap_err();
        assert!(matches!(e, OutputClash::FolderHoldsInput { .. }), "{e}");
        // Distinct outputs beside the input are fine.
        let c = d.join("c.csv");
        assert!(
            check_outputs(
                &[("--one", &a), ("--two", &c)],
                &[("--export", &other)],
                &[("--in", &input)]
            )
            .is_ok()
        );
        assert_eq!(std::fs::read_to_string(&input).unwrap(), "keep");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn input_errors_name_what_is_wrong() {
        let d = dir("input");
        let e = read_input(&d.join("absent.toml")).unwrap_err();
        assert!(matches!(&e, InputError::Io(io) if io.kind() == std::io::ErrorKind::NotFound));
        assert!(e.to_string().starts_with("cannot read the file: "), "{e}");
        std::fs::write(d.join("latin1.toml"), b"a = \"caf\xe9\"").unwrap();
        let e = read_input(&d.join("latin1.toml")).unwrap_err();
        assert!(matches!(e, InputError::NotUtf8 { offset: 8 }), "{e:?}");
        assert_eq!(
            e.to_string(),
            "not UTF-8 text (invalid byte at offset 8): expected a TOML text file"
        );
        let e = read_input(Path::new("/dev/zero")).unwrap_err();
        assert!(matches!(e, InputError::TooLarge), "{e:?}");
        assert_eq!(
            e.to_string(),
            "larger than 16 MiB: expected a text file of a few kB"
        );
        let _ = std::fs::remove_dir_all(&d);
    }
}
