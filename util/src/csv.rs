//! CSV tables with a header row, read with the `csv` crate into serde rows.
//!
//! The conventions of pinna's tables (correspondence, landmark and pixel files):
//! * a UTF-8 byte order mark at the start is accepted;
//! * blank lines and lines whose first non-blank character is `#` are skipped;
//! * fields are trimmed; quoted fields (`"a,b"`) are one field;
//! * the header names the columns, in any order, extra columns are ignored; with
//!   [`Header::CaseInsensitive`] names are compared in lower case;
//! * a row may have fewer fields than the header (the error names the missing column)
//!   or more (ignored).
//!
//! Every error names the file, and for a row its line (1-based, as an editor counts) and
//! column, with the offending text.

use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

/// How header names are matched against the columns a row type asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Header {
    /// Exactly (after trimming).
    Exact,
    /// In lower case (after trimming); the row type's field names are lower case.
    CaseInsensitive,
}

/// A table that cannot be used: the file, and where in it.
#[derive(Clone, Debug, PartialEq)]
pub struct CsvError {
    /// The table's file.
    pub path: PathBuf,
    /// The line (1-based) of the row, if the problem is in one.
    pub line: Option<u64>,
    /// The column's header name, if the problem is in one.
    pub column: Option<String>,
    /// What is wrong, with the offending text.
    pub problem: String,
}

impl std::fmt::Display for CsvError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: ", self.path.display())?;
        if let Some(l) = self.line {
            write!(f, "line {l}: ")?;
        }
        if let Some(c) = &self.column {
            write!(f, "column `{c}`: ")?;
        }
        f.write_str(&self.problem)
    }
}

impl std::error::Error for CsvError {}

/// One row of a table and the line it starts on.
#[derive(Clone, Debug, PartialEq)]
pub struct Row<T> {
    /// 1-based line number.
    pub line: u64,
    /// The row, deserialised by header name.
    pub value: T,
}

/// A parsed table: its header and its rows as text, ready to be deserialised.
#[derive(Clone, Debug)]
pub struct Table {
    path: PathBuf,
    header_line: String,
    header: ::csv::StringRecord,
    records: Vec<::csv::StringRecord>,
    /// The file's line (1-based) on which each record starts.
    lines: Vec<u64>,
}

/// The text without its blank and `#` lines (the csv reader's own comment handling
/// wants `#` in the first column, and its line count skips empty lines), and the file's
/// line number of each line kept.
fn drop_comments(text: &str) -> (String, Vec<u64>) {
    let mut out = String::with_capacity(text.len());
    let mut lines = Vec::new();
    for (i, piece) in text.split_inclusive('\n').enumerate() {
        let t = piece.trim();
        if !(t.is_empty() || t.starts_with('#')) {
            out.push_str(piece);
            if !piece.ends_with('\n') {
                out.push('\n');
            }
            lines.push(i as u64 + 1);
        }
    }
    (out, lines)
}

/// The records of `text` (no byte-order mark) with the file line each starts on; blank
/// and `#` lines skipped, fields trimmed, records of any length.
fn read_records(path: &Path, text: &str) -> Result<(Vec<::csv::StringRecord>, Vec<u64>), CsvError> {
    let (cleaned, lines) = drop_comments(text);
    // The csv reader's own line count is off after `\r\n`; its byte offsets are
    // exact (a record may start on the terminator of the line before).
    let starts: Vec<usize> = std::iter::once(0)
        .chain(cleaned.match_indices('\n').map(|(i, _)| i + 1))
        .collect();
    let file_line = |p: Option<&::csv::Position>| {
        p.map(|p| {
            let bytes = cleaned.as_bytes();
            let mut b = p.byte() as usize;
            while b < bytes.len() && matches!(bytes[b], b'\r' | b'\n') {
                b += 1;
            }
            let idx = starts.partition_point(|&s| s <= b).saturating_sub(1);
            lines.get(idx).copied().unwrap_or(0)
        })
    };
    let mut reader = ::csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(::csv::Trim::All)
        .from_reader(cleaned.as_bytes());
    let mut records = Vec::new();
    let mut at = Vec::new();
    for r in reader.records() {
        let r = r.map_err(|e| CsvError {
            path: path.to_path_buf(),
            line: file_line(e.position()),
            column: None,
            problem: e.to_string(),
        })?;
        at.push(file_line(r.position()).unwrap_or(0));
        records.push(r);
    }
    Ok((records, at))
}

/// The records of a CSV text whose layout is not one header row (DLTdv, DeepLabCut):
/// `(file line, fields)`, with the conventions of the module (byte-order mark, blank
/// and `#` lines, trimmed and quoted fields); records may differ in length.
pub fn records(path: &Path, text: &str) -> Result<Vec<(u64, Vec<String>)>, CsvError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let (records, lines) = read_records(path, text)?;
    Ok(lines
        .into_iter()
        .zip(records)
        .map(|(l, r)| (l, r.iter().map(str::to_string).collect()))
        .collect())
}

impl Table {
    /// Parses `text`; `path` names the source in errors. An empty table (no header) is
    /// an error saying `expected` (e.g. "ct_id,observed_id").
    pub fn parse(
        path: &Path,
        text: &str,
        header: Header,
        expected: &str,
    ) -> Result<Table, CsvError> {
        let err = |line: Option<u64>, problem: String| CsvError {
            path: path.to_path_buf(),
            line,
            column: None,
            problem,
        };
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let (mut records, mut lines) = read_records(path, text)?;
        if records.is_empty() {
            return Err(err(None, format!("empty file, expected {expected}")));
        }
        let mut head = records.remove(0);
        let head_line = lines.remove(0);
        let header_line = text
            .lines()
            .nth(head_line as usize - 1)
            .unwrap_or_default()
            .trim()
            .to_string();
        if header == Header::CaseInsensitive {
            head = head.iter().map(str::to_lowercase).collect();
        }
        Ok(Table {
            path: path.to_path_buf(),
            header_line,
            header: head,
            records,
            lines,
        })
    }

    /// The header's column names (lower case under [`Header::CaseInsensitive`]).
    pub fn columns(&self) -> impl Iterator<Item = &str> {
        self.header.iter()
    }

    /// Whether the header has column `name`.
    pub fn has_column(&self, name: &str) -> bool {
        self.header.iter().any(|c| c == name)
    }

    /// Checks that the header has every column of `names`; the error names the first
    /// missing one, the header as written, and `expected`.
    pub fn require(&self, names: &[&str], expected: &str) -> Result<(), CsvError> {
        match names.iter().find(|n| !self.has_column(n)) {
            None => Ok(()),
            Some(n) => Err(CsvError {
                path: self.path.clone(),
                line: None,
                column: Some(n.to_string()),
                problem: format!(
                    "missing in header `{}` (expected {expected})",
                    self.header_line
                ),
            }),
        }
    }

    /// Whether the table has no rows under its header.
    pub fn is_empty(&self) -> bool {
        self.records.is_empty()
    }

    /// Deserialises every row by header name (unsigned integer and float fields are
    /// parsed from the trimmed text). A row must reach every column of `needed` (the
    /// columns the row type reads; others may be cut short). The first row that does not
    /// fit is the error.
    pub fn rows<T: DeserializeOwned>(&self, needed: &[&str]) -> Result<Vec<Row<T>>, CsvError> {
        let needed: Vec<(usize, &str)> = needed
            .iter()
            .filter_map(|n| self.header.iter().position(|c| c == *n).map(|i| (i, *n)))
            .collect();
        self.records
            .iter()
            .zip(&self.lines)
            .map(|(r, &line)| {
                if let Some(&(i, name)) = needed.iter().filter(|(i, _)| *i >= r.len()).min() {
                    return Err(CsvError {
                        path: self.path.clone(),
                        line: Some(line),
                        column: Some(name.to_string()),
                        problem: format!(
                            "the row has {} fields, ending before this column (number {})",
                            r.len(),
                            i + 1
                        ),
                    });
                }
                // Columns past the row's end that the row type does not need: empty.
                let mut full;
                let record = if r.len() < self.header.len() {
                    full = r.clone();
                    while full.len() < self.header.len() {
                        full.push_field("");
                    }
                    &full
                } else {
                    r
                };
                record
                    .deserialize::<T>(Some(&self.header))
                    .map(|value| Row { line, value })
                    .map_err(|e| self.row_error(record, line, e))
            })
            .collect()
    }

    fn row_error(&self, r: &::csv::StringRecord, line: u64, e: ::csv::Error) -> CsvError {
        let mut out = CsvError {
            path: self.path.clone(),
            line: Some(line),
            column: None,
            problem: e.to_string(),
        };
        if let ::csv::ErrorKind::Deserialize { err, .. } = e.kind() {
            let field = err.field().map(|f| f as usize);
            out.column = field.and_then(|f| self.header.get(f)).map(str::to_string);
            let value = field.and_then(|f| r.get(f)).unwrap_or("");
            out.problem = match err.kind() {
                ::csv::DeserializeErrorKind::ParseInt(_) => {
                    format!("`{value}` is not a whole number (0, 1, 2, …)")
                }
                ::csv::DeserializeErrorKind::ParseFloat(_) => format!("`{value}` is not a number"),
                ::csv::DeserializeErrorKind::UnexpectedEndOfRow => {
                    // The row ends before the next column the row type asks for.
                    let at = field.unwrap_or(r.len());
                    out.column = self.header.get(at).map(str::to_string);
                    format!(
                        "the row has {} fields, ending before this column (number {})",
                        r.len(),
                        at + 1
                    )
                }
                ::csv::DeserializeErrorKind::Message(m) => match m.strip_prefix("missing field ") {
                    // A short row: the header has the column (checked by `require`),
                    // this row ends before it.
                    Some(name) => {
                        out.column = Some(name.trim_matches('`').to_string());
                        format!("the row has {} fields, ending before this column", r.len())
                    }
                    None => m.clone(),
                },
                other => format!("{other:?}"),
            };
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Deserialize, Debug, PartialEq)]
    struct R {
        id: String,
        n: usize,
        x: f64,
    }

    fn p() -> &'static Path {
        Path::new("t.csv")
    }

    #[test]
    fn bom_comments_blank_lines_any_order_extra_columns_and_quotes() {
        let text = "\u{feff}# a comment\n\n X , id ,N,extra\r\n  # indented comment\n1.5,\"a,b\" ,3,z\n\n2e-3,c,0\n";
        let t = Table::parse(p(), text, Header::CaseInsensitive, "id,n,x").unwrap();
        t.require(&["id", "n", "x"], "id,n,x").unwrap();
        let rows: Vec<Row<R>> = t.rows(&["id", "n", "x"]).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].line, 5);
        assert_eq!(
            rows[0].value,
            R {
                id: "a,b".into(),
                n: 3,
                x: 1.5
            }
        );
        assert_eq!(rows[1].line, 7);
        assert_eq!(
            rows[1].value,
            R {
                id: "c".into(),
                n: 0,
                x: 2e-3
            }
        );
    }

    #[test]
    fn errors_name_file_line_column_and_text() {
        let t = Table::parse(p(), "id,n,x\na,1,2\nb,-1,2\n", Header::Exact, "id,n,x").unwrap();
        let e = t.rows::<R>(&["id", "n", "x"]).unwrap_err();
        assert_eq!((e.line, e.column.as_deref()), (Some(3), Some("n")));
        assert_eq!(
            e.to_string(),
            "t.csv: line 3: column `n`: `-1` is not a whole number (0, 1, 2, …)"
        );
        let t = Table::parse(p(), "id,n,x\na,1,zz\n", Header::Exact, "").unwrap();
        assert_eq!(
            t.rows::<R>(&["id", "n", "x"]).unwrap_err().to_string(),
            "t.csv: line 2: column `x`: `zz` is not a number"
        );
        let t = Table::parse(p(), "id,n,x\na,1\n", Header::Exact, "").unwrap();
        let e = t.rows::<R>(&["id", "n", "x"]).unwrap_err();
        assert_eq!((e.line, e.column.as_deref()), (Some(2), Some("x")), "{e}");
        let t = Table::parse(p(), "ID,n\n", Header::Exact, "").unwrap();
        let e = t.require(&["id", "n"], "id,n,x").unwrap_err();
        assert_eq!(
            e.to_string(),
            "t.csv: column `id`: missing in header `ID,n` (expected id,n,x)"
        );
        let e = Table::parse(p(), "\u{feff}\n# only\n", Header::Exact, "id,n,x").unwrap_err();
        assert_eq!(e.to_string(), "t.csv: empty file, expected id,n,x");
    }
}
