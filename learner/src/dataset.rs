//! The poke data set: an append-only CSV file, one poke per row.
//!
//! Format: UTF-8, `\n` line ends, a header row [`PokeDataset::HEADER`], then
//! one row per [`PokeRecord`] with the columns in header order. Floats are
//! written in Rust's shortest round-trip form (`NaN` for a missing response),
//! `flags` in decimal, `source` as `commanded` or `observed`. Rows are
//! written and split into fields by the `csv` crate (no field of a valid
//! record needs quotes, so a row is plain comma-separated text); each line is
//! one row, so errors name the line.
//!
//! Crash safety: [`PokeDataset::append`] writes one whole row with its `\n`
//! and fsyncs before returning. A row without its final `\n` can therefore only
//! be the remains of a write interrupted by a crash; [`PokeDataset::open_or_create`]
//! cuts it off (and reports it), [`PokeDataset::read`] ignores it (and reports it).

use crate::record::{PokeRecord, RecordError, Source};
use poke_numeric::SplitMix64;
use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// Column names, in file order.
pub const COLUMNS: [&str; 12] = [
    "object",
    "phi",
    "alpha",
    "speed",
    "push_length",
    "vx",
    "vy",
    "omega",
    "flags",
    "t_start_ns",
    "t_end_ns",
    "source",
];

/// An open data-set file, positioned for appending.
#[derive(Debug)]
pub struct PokeDataset {
    path: PathBuf,
    file: File,
    len: usize,
    size: u64,
    repair: Option<TruncationRepair>,
}

/// A truncated last row found in a file (the remains of a crash).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TruncationRepair {
    /// 1-based line number of the truncated row.
    pub line: usize,
    /// Its bytes, lossily decoded.
    pub fragment: String,
    /// Whether the file was cut back to its last complete row (`open_or_create`)
    /// or the row was only skipped (`read`).
    pub file_repaired: bool,
}

/// The rows of a data-set file.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedDataset {
    /// The complete rows, in file order.
    pub records: Vec<PokeRecord>,
    /// A truncated last row that was ignored, if any.
    pub truncated: Option<TruncationRepair>,
}

/// Why a data-set file could not be opened, read or appended to.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// An operating-system error.
    #[error("{}: {op} failed: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done (`open`, `read`, `write`, `fsync`, `truncate`).
        op: &'static str,
        /// The error.
        source: std::io::Error,
    },
    /// The first line is not the data-set header.
    #[error("{} line 1: header {found:?} is not the poke data-set header {:?}", path.display(), PokeDataset::HEADER)]
    Header {
        /// The file.
        path: PathBuf,
        /// The line found (lossily decoded, at most 200 characters).
        found: String,
    },
    /// A row has the wrong number of columns.
    #[error("{} line {line}: {found} columns, expected {} ({})", path.display(), COLUMNS.len(), PokeDataset::HEADER)]
    ColumnCount {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// Columns found.
        found: usize,
    },
    /// A cell could not be parsed or is out of range.
    #[error("{} line {line}, column {column} ({name}) = {value:?}: {reason}", path.display())]
    Field {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// 1-based column number.
        column: usize,
        /// The column's name.
        name: &'static str,
        /// The cell's text.
        value: String,
        /// What is allowed.
        reason: String,
    },
    /// A row is not valid UTF-8.
    #[error("{} line {line}: not valid UTF-8", path.display())]
    Utf8 {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
    },
    /// A record given to [`PokeDataset::append`] is invalid; nothing was written.
    #[error("record not appended: {0}")]
    Record(RecordError),
}

fn io_err<'a>(path: &'a Path, op: &'static str) -> impl FnOnce(std::io::Error) -> DatasetError + 'a {
    move |source| DatasetError::Io { path: path.to_path_buf(), op, source }
}

/// One CSV row of `fields` with its trailing `\n`, quoted where CSV needs it
/// (no field of a valid record or of the header needs quotes).
fn csv_row<const N: usize>(fields: [&str; N]) -> String {
    let mut writer = csv::WriterBuilder::new().terminator(csv::Terminator::Any(b'\n')).from_writer(Vec::new());
    // Into memory: no I/O error; N fields in every row: no record-length error.
    writer.write_record(fields).expect("a CSV row written into memory");
    let bytes = writer.into_inner().expect("a CSV row flushed into memory");
    String::from_utf8(bytes).expect("CSV of UTF-8 fields is UTF-8")
}

/// Formats one record as a CSV row with its trailing `\n`. Floats are
/// written in Rust's shortest round-trip form (`NaN` for a missing response).
pub fn format_row(r: &PokeRecord) -> String {
    csv_row([
        &r.object,
        &r.phi.to_string(),
        &r.alpha.to_string(),
        &r.speed.to_string(),
        &r.push_length.to_string(),
        &r.vx.to_string(),
        &r.vy.to_string(),
        &r.omega.to_string(),
        &r.flags.to_string(),
        &r.t_start_ns.to_string(),
        &r.t_end_ns.to_string(),
        r.source.as_str(),
    ])
}

/// The CSV fields of one line (without its `\n`). No field of the data set
/// holds a line break, so a line is one record; an empty line has no field.
fn line_fields(path: &Path, line: usize, text: &[u8]) -> Result<csv::StringRecord, DatasetError> {
    let mut reader = csv::ReaderBuilder::new().has_headers(false).flexible(true).from_reader(text);
    let mut fields = csv::StringRecord::new();
    // Reading from memory (with any number of fields allowed) fails only on
    // invalid UTF-8.
    reader.read_record(&mut fields).map_err(|_| DatasetError::Utf8 { path: path.into(), line })?;
    Ok(fields)
}

/// Parses one CSV row (without its `\n`); `line` is only used in errors.
pub fn parse_row(path: &Path, line: usize, text: &str) -> Result<PokeRecord, DatasetError> {
    record_from_fields(path, line, &line_fields(path, line, text.as_bytes())?)
}

/// The record of one row's fields; `line` is only used in errors.
fn record_from_fields(path: &Path, line: usize, cells: &csv::StringRecord) -> Result<PokeRecord, DatasetError> {
    if cells.len() != COLUMNS.len() {
        return Err(DatasetError::ColumnCount { path: path.into(), line, found: cells.len() });
    }
    let cell = |column: usize| cells.get(column).unwrap_or_default();
    let field_err = |column: usize, reason: String| DatasetError::Field {
        path: path.into(),
        line,
        column: column + 1,
        name: COLUMNS[column],
        value: cell(column).to_string(),
        reason,
    };
    let float = |column: usize| -> Result<f64, DatasetError> {
        cell(column).trim().parse::<f64>().map_err(|_| field_err(column, "not a number".into()))
    };
    let int = |column: usize| -> Result<u64, DatasetError> {
        cell(column).trim().parse::<u64>().map_err(|_| field_err(column, "not a non-negative integer".into()))
    };
    let flags = int(8)?;
    if flags > u32::MAX as u64 {
        return Err(field_err(8, "must fit in 32 bits".into()));
    }
    let source =
        Source::parse(cell(11).trim()).ok_or_else(|| field_err(11, "must be `commanded` or `observed`".into()))?;
    let record = PokeRecord {
        object: cell(0).to_string(),
        phi: float(1)?,
        alpha: float(2)?,
        speed: float(3)?,
        push_length: float(4)?,
        vx: float(5)?,
        vy: float(6)?,
        omega: float(7)?,
        flags: flags as u32,
        t_start_ns: int(9)?,
        t_end_ns: int(10)?,
        source,
    };
    record.validate().map_err(|e| {
        let column = COLUMNS.iter().position(|c| *c == e.field).unwrap_or(0);
        field_err(column, e.allowed.to_string())
    })?;
    Ok(record)
}

/// Splits file content into complete lines and a possibly truncated tail.
fn split_lines(content: &[u8]) -> (Vec<&[u8]>, Option<&[u8]>) {
    let mut lines: Vec<&[u8]> = content.split(|&b| b == b'\n').collect();
    // `split` yields a final empty piece when the content ends with '\n'.
    let tail = lines.pop().filter(|t| !t.is_empty());
    (lines, tail)
}

/// A line without its `\r` line end, if it has one.
fn trim_cr(line: &[u8]) -> &[u8] {
    line.strip_suffix(b"\r").unwrap_or(line)
}

/// Parsed file content: the records, a truncated tail `(line, text)`, and
/// whether a complete header line was present.
type Parsed = (Vec<PokeRecord>, Option<(usize, String)>, bool);

fn parse_content(
    path: &Path,
    content: &[u8],
) -> Result<Parsed, DatasetError> {
    let (lines, tail) = split_lines(content);
    if lines.is_empty() {
        // No complete line: the file is empty, or holds a header cut by a crash.
        return match tail {
            None => Ok((Vec::new(), None, false)),
            Some(t) if PokeDataset::HEADER.as_bytes().starts_with(t) => {
                Ok((Vec::new(), Some((1, String::from_utf8_lossy(t).into_owned())), false))
            }
            Some(t) => Err(DatasetError::Header {
                path: path.into(),
                found: String::from_utf8_lossy(t).chars().take(200).collect(),
            }),
        };
    }
    let header = line_fields(path, 1, trim_cr(lines[0]))?;
    if !header.iter().eq(COLUMNS) {
        return Err(DatasetError::Header {
            path: path.into(),
            found: String::from_utf8_lossy(trim_cr(lines[0])).chars().take(200).collect(),
        });
    }
    let mut records = Vec::with_capacity(lines.len().saturating_sub(1));
    for (i, raw) in lines.iter().enumerate().skip(1) {
        let line = i + 1;
        records.push(record_from_fields(path, line, &line_fields(path, line, trim_cr(raw))?)?);
    }
    let truncated = tail.map(|t| (lines.len() + 1, String::from_utf8_lossy(t).into_owned()));
    Ok((records, truncated, true))
}

impl PokeDataset {
    /// The header row (without its `\n`).
    pub const HEADER: &'static str =
        "object,phi,alpha,speed,push_length,vx,vy,omega,flags,t_start_ns,t_end_ns,source";

    /// Opens a data-set file for appending, creating it (with its header) if it
    /// does not exist or is empty. An existing file's header and every row are
    /// validated; a truncated last row (no final `\n`, the remains of a crash) is
    /// cut off the file and reported by [`PokeDataset::repair`].
    pub fn open_or_create(path: impl AsRef<Path>) -> Result<Self, DatasetError> {
        let path = path.as_ref();
        let mut file = OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(path)
            .map_err(io_err(path, "open"))?;
        let mut content = Vec::new();
        file.read_to_end(&mut content).map_err(io_err(path, "read"))?;
        let (records, truncated, has_header) = parse_content(path, &content)?;
        let mut repair = None;
        if let Some((line, fragment)) = truncated {
            let keep = content.iter().rposition(|&b| b == b'\n').map_or(0, |p| p + 1);
            file.set_len(keep as u64).map_err(io_err(path, "truncate"))?;
            file.sync_all().map_err(io_err(path, "fsync"))?;
            repair = Some(TruncationRepair { line, fragment, file_repaired: true });
        }
        if !has_header {
            file.write_all(csv_row(COLUMNS).as_bytes()).map_err(io_err(path, "write"))?;
            file.sync_all().map_err(io_err(path, "fsync"))?;
            sync_parent_dir(path);
        }
        let size = file.metadata().map_err(io_err(path, "stat"))?.len();
        Ok(PokeDataset { path: path.to_path_buf(), file, len: records.len(), size, repair })
    }

    /// Appends one record as one row; returns after the row is written and
    /// fsynced. An invalid record is refused and nothing is written. If the
    /// write fails (disk full), the file is cut back to its previous length
    /// (best effort) so a later append does not continue a partial row.
    pub fn append(&mut self, record: &PokeRecord) -> Result<(), DatasetError> {
        record.validate().map_err(DatasetError::Record)?;
        let row = format_row(record);
        let written = self
            .file
            .write_all(row.as_bytes())
            .and_then(|_| self.file.flush())
            .map_err(io_err(&self.path, "write"))
            .and_then(|_| self.file.sync_data().map_err(io_err(&self.path, "fsync")));
        if let Err(e) = written {
            let _ = self.file.set_len(self.size);
            return Err(e);
        }
        self.size += row.len() as u64;
        self.len += 1;
        Ok(())
    }

    /// Number of records in the file.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True if the file holds no record.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The truncated row cut off when the file was opened, if any.
    pub fn repair(&self) -> Option<&TruncationRepair> {
        self.repair.as_ref()
    }

    /// Reads every complete row of a data-set file without modifying it; a
    /// truncated last row is skipped and reported.
    pub fn read(path: impl AsRef<Path>) -> Result<LoadedDataset, DatasetError> {
        let path = path.as_ref();
        let mut content = Vec::new();
        File::open(path)
            .and_then(|mut f| f.read_to_end(&mut content))
            .map_err(io_err(path, "read"))?;
        let (records, truncated, _) = parse_content(path, &content)?;
        Ok(LoadedDataset {
            records,
            truncated: truncated.map(|(line, fragment)| TruncationRepair { line, fragment, file_repaired: false }),
        })
    }

    /// Reads every complete row of a data-set file (see [`PokeDataset::read`]).
    pub fn load(path: impl AsRef<Path>) -> Result<Vec<PokeRecord>, DatasetError> {
        Self::read(path).map(|d| d.records)
    }
}

fn sync_parent_dir(path: &Path) {
    // Best effort: makes the file's directory entry durable on Linux.
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        if let Ok(d) = File::open(dir) {
            let _ = d.sync_all();
        }
    }
}

/// A deterministic split of `0..n` into training and validation indices.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Split {
    /// Training indices, ascending.
    pub train: Vec<usize>,
    /// Validation indices, ascending.
    pub validation: Vec<usize>,
}

/// Splits `0..n` by a seeded shuffle: `round(n * validation_fraction)` indices
/// (clamped to `0..=n`; a non-finite fraction counts as 0) go to validation.
/// The same `(n, fraction, seed)` always gives the same split.
pub fn split_indices(n: usize, validation_fraction: f64, seed: u64) -> Split {
    let frac = if validation_fraction.is_finite() { validation_fraction.clamp(0.0, 1.0) } else { 0.0 };
    let n_val = ((n as f64) * frac).round() as usize;
    let mut idx: Vec<usize> = (0..n).collect();
    let mut rng = SplitMix64::derived(seed, &[0x0005_0117]);
    for i in (1..n).rev() {
        let j = rng.below(i + 1);
        idx.swap(i, j);
    }
    let mut validation = idx[..n_val].to_vec();
    let mut train = idx[n_val..].to_vec();
    validation.sort_unstable();
    train.sort_unstable();
    Split { train, validation }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::quality;

    fn tmp_path(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("poke_learner_test_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(name);
        let _ = std::fs::remove_file(&p);
        p
    }

    fn record(i: u64) -> PokeRecord {
        PokeRecord {
            object: "square".into(),
            phi: 0.1 * i as f64,
            alpha: -0.3 + 0.01 * i as f64,
            speed: 0.02,
            push_length: 0.03,
            vx: 0.5 + 1e-17 * i as f64,
            vy: -0.1234567890123,
            omega: 3.0,
            flags: quality::VALID,
            t_start_ns: 1_000 * i,
            t_end_ns: 1_000 * i + 500,
            source: Source::Observed,
        }
    }

    #[test]
    fn appended_rows_read_back_exactly() {
        let p = tmp_path("roundtrip.csv");
        let mut ds = PokeDataset::open_or_create(&p).unwrap();
        assert!(ds.is_empty());
        let mut r2 = record(2);
        r2.flags = quality::MARKER_LOST;
        r2.vx = f64::NAN;
        ds.append(&record(1)).unwrap();
        ds.append(&r2).unwrap();
        assert_eq!(ds.len(), 2);
        let back = PokeDataset::load(&p).unwrap();
        assert_eq!(back.len(), 2);
        assert_eq!(back[0], record(1));
        assert!(back[1].vx.is_nan() && !back[1].is_valid());
        assert_eq!(back[1].vy.to_bits(), r2.vy.to_bits());
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.starts_with(PokeDataset::HEADER));
    }

    #[test]
    fn a_recorded_data_set_rewritten_through_reader_and_writer_is_byte_identical() {
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data/pokes_square_pa10_random.csv");
        let original = std::fs::read(&src).unwrap();
        let records = PokeDataset::load(&src).unwrap();
        assert_eq!(records.len(), 202);
        let p = tmp_path("rewrite.csv");
        let mut ds = PokeDataset::open_or_create(&p).unwrap();
        for r in &records {
            ds.append(r).unwrap();
        }
        drop(ds);
        let rewritten = std::fs::read(&p).unwrap();
        assert!(rewritten == original, "{}", String::from_utf8_lossy(&rewritten));
        // A missing response and the extreme floats keep their spelling.
        let mut r = record(1);
        (r.flags, r.vx, r.vy, r.omega) = (0, f64::NAN, 1e-300, -5e-324);
        assert_eq!(
            format_row(&r),
            format!("square,0.1,-0.29,0.02,0.03,NaN,{},{},0,1000,1500,observed\n", 1e-300, -5e-324)
        );
        assert_eq!(csv_row(COLUMNS), format!("{}\n", PokeDataset::HEADER));
    }

    #[test]
    fn quoted_fields_and_crlf_line_ends_are_read() {
        let p = tmp_path("quoted.csv");
        let good = format_row(&record(2));
        let quoted = good.replacen("square", "\"square\"", 1).replace('\n', "\r\n");
        std::fs::write(&p, format!("{}\r\n{quoted}{good}", PokeDataset::HEADER)).unwrap();
        assert_eq!(PokeDataset::load(&p).unwrap(), vec![record(2), record(2)]);
        // An empty line is a row without columns.
        std::fs::write(&p, format!("{}\n{good}\n{good}", PokeDataset::HEADER)).unwrap();
        assert!(matches!(PokeDataset::load(&p), Err(DatasetError::ColumnCount { line: 3, found: 0, .. })));
    }

    #[test]
    fn crash_truncated_last_row_is_repaired_and_appending_continues() {
        let p = tmp_path("crash.csv");
        {
            let mut ds = PokeDataset::open_or_create(&p).unwrap();
            for i in 0..3 {
                ds.append(&record(i)).unwrap();
            }
        }
        // Simulate a crash in the middle of writing row 4 (file line 5).
        let full = format_row(&record(3));
        let mut f = OpenOptions::new().append(true).open(&p).unwrap();
        f.write_all(&full.as_bytes()[..full.len() / 2]).unwrap();
        drop(f);

        let loaded = PokeDataset::read(&p).unwrap();
        assert_eq!(loaded.records.len(), 3);
        let t = loaded.truncated.expect("truncation reported by read");
        assert_eq!(t.line, 5);
        assert!(!t.file_repaired);

        let mut ds = PokeDataset::open_or_create(&p).unwrap();
        assert_eq!(ds.len(), 3);
        let rep = ds.repair().expect("truncation reported by open").clone();
        assert_eq!(rep.line, 5);
        assert!(rep.file_repaired);
        assert_eq!(rep.fragment, &full[..full.len() / 2]);
        ds.append(&record(3)).unwrap();
        drop(ds);
        let back = PokeDataset::read(&p).unwrap();
        assert!(back.truncated.is_none());
        assert_eq!(back.records, (0..4).map(record).collect::<Vec<_>>());
    }

    #[test]
    fn crash_during_header_write_is_repaired() {
        let p = tmp_path("crash_header.csv");
        std::fs::write(&p, &PokeDataset::HEADER[..20]).unwrap();
        let mut ds = PokeDataset::open_or_create(&p).unwrap();
        assert_eq!(ds.repair().unwrap().line, 1);
        ds.append(&record(0)).unwrap();
        assert_eq!(PokeDataset::load(&p).unwrap(), vec![record(0)]);
    }

    #[test]
    fn bad_rows_name_line_column_and_value() {
        let p = tmp_path("bad.csv");
        let good = format_row(&record(0));
        let bad = good.replacen(",-0.3,", ",abc,", 1);
        std::fs::write(&p, format!("{}\n{good}{bad}", PokeDataset::HEADER)).unwrap();
        let e = PokeDataset::load(&p).unwrap_err();
        match &e {
            DatasetError::Field { line, column, name, value, .. } => {
                assert_eq!((*line, *column, *name, value.as_str()), (3, 3, "alpha", "abc"));
            }
            other => panic!("unexpected {other:?}"),
        }
        let msg = e.to_string();
        assert!(msg.contains("line 3") && msg.contains("alpha") && msg.contains("\"abc\""), "{msg}");
        // The same check runs on open: a corrupt file is not appended to.
        assert!(matches!(PokeDataset::open_or_create(&p), Err(DatasetError::Field { line: 3, .. })));

        // Out-of-range value.
        let bad = good.replacen(",0.02,", ",-0.02,", 1);
        std::fs::write(&p, format!("{}\n{bad}", PokeDataset::HEADER)).unwrap();
        let msg = PokeDataset::load(&p).unwrap_err().to_string();
        assert!(msg.contains("line 2, column 4 (speed) = \"-0.02\""), "{msg}");

        // Missing column.
        std::fs::write(&p, format!("{}\nsquare,1,2\n", PokeDataset::HEADER)).unwrap();
        assert!(matches!(
            PokeDataset::load(&p),
            Err(DatasetError::ColumnCount { line: 2, found: 3, .. })
        ));

        // Wrong header.
        std::fs::write(&p, "a,b,c\n").unwrap();
        assert!(matches!(PokeDataset::open_or_create(&p), Err(DatasetError::Header { .. })));
    }

    #[test]
    fn invalid_records_are_refused_without_writing() {
        let p = tmp_path("refuse.csv");
        let mut ds = PokeDataset::open_or_create(&p).unwrap();
        let mut r = record(0);
        r.alpha = 4.0;
        let e = ds.append(&r).unwrap_err();
        assert!(e.to_string().contains("alpha = 4 rad"), "{e}");
        r = record(0);
        r.object = "a,b".into();
        assert!(ds.append(&r).is_err());
        assert_eq!(PokeDataset::load(&p).unwrap().len(), 0);
    }

    #[test]
    fn split_is_deterministic_and_complete() {
        let a = split_indices(100, 0.3, 42);
        let b = split_indices(100, 0.3, 42);
        let c = split_indices(100, 0.3, 43);
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_eq!(a.validation.len(), 30);
        let mut all: Vec<usize> = a.train.iter().chain(&a.validation).copied().collect();
        all.sort_unstable();
        assert_eq!(all, (0..100).collect::<Vec<_>>());
    }
}
