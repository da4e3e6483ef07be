//! Numeric CSV tables: a header row of names, then rows of numbers.
//!
//! Small on purpose: krigopt's files are plain numeric tables, and a parse error must name the
//! file, the 1-based line and column, and what was found, which a tiny parser does best.

use std::path::{Path, PathBuf};

/// A parsed numeric table.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    pub header: Vec<String>,
    /// Row-major values, `rows × header.len()`.
    pub values: Vec<f64>,
    pub rows: usize,
    /// The 1-based file line of each data row, for error messages about a row's content.
    pub lines: Vec<usize>,
}

/// A table that could not be read, with its location.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: the file is empty (a header row is expected)", path.display())]
    Empty { path: PathBuf },
    #[error("{}:{line}: {message}", path.display())]
    Line {
        path: PathBuf,
        line: usize,
        message: String,
    },
}

impl Table {
    pub fn cols(&self) -> usize {
        self.header.len()
    }

    pub fn row(&self, i: usize) -> &[f64] {
        &self.values[i * self.cols()..(i + 1) * self.cols()]
    }

    /// Column `j` as a vector.
    pub fn column(&self, j: usize) -> Vec<f64> {
        (0..self.rows)
            .map(|i| self.values[i * self.cols() + j])
            .collect()
    }

    /// Reads a table from a file. Blank lines and lines starting with `#` are skipped.
    /// Non-finite cells (`nan`, `inf`) are parse errors unless `allow_non_finite`.
    pub fn read(path: &Path, allow_non_finite: bool) -> Result<Table, TableError> {
        let bytes = std::fs::read(path).map_err(|source| TableError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let text = String::from_utf8(bytes).map_err(|e| {
            let valid = &e.as_bytes()[..e.utf8_error().valid_up_to()];
            TableError::Line {
                path: path.to_path_buf(),
                line: valid.iter().filter(|&&b| b == b'\n').count() + 1,
                message: "the text is not valid UTF-8 (save the file as UTF-8 or ASCII)".into(),
            }
        })?;
        Self::parse(&text, path, allow_non_finite)
    }

    /// Parses CSV text; `path` is used in error messages only.
    pub fn parse(text: &str, path: &Path, allow_non_finite: bool) -> Result<Table, TableError> {
        // A byte-order mark, as spreadsheet programs write, is not part of the first name.
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        if text.contains('\r') && !text.contains('\n') && text.trim_end().contains('\r') {
            return Err(TableError::Line {
                path: path.to_path_buf(),
                line: 1,
                message: "the lines end with a lone carriage return (old Mac style); save the \
                          file with LF or CRLF line endings"
                    .into(),
            });
        }
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim_end_matches('\r')))
            .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
        let (hline, header_text) = lines.next().ok_or_else(|| TableError::Empty {
            path: path.to_path_buf(),
        })?;
        let header: Vec<String> = header_text
            .split(',')
            .map(|h| h.trim().trim_matches('"').to_string())
            .collect();
        if let Some(j) = header.iter().position(|h| h.is_empty()) {
            return Err(TableError::Line {
                path: path.to_path_buf(),
                line: hline,
                message: format!("column {} of the header has no name", j + 1),
            });
        }
        if let Some((j, k)) = (0..header.len())
            .flat_map(|j| (j + 1..header.len()).map(move |k| (j, k)))
            .find(|&(j, k)| header[j] == header[k])
        {
            return Err(TableError::Line {
                path: path.to_path_buf(),
                line: hline,
                message: format!(
                    "columns {} and {} of the header are both named '{}'",
                    j + 1,
                    k + 1,
                    header[j]
                ),
            });
        }
        if header.iter().all(|h| h.parse::<f64>().is_ok()) {
            return Err(TableError::Line {
                path: path.to_path_buf(),
                line: hline,
                message: "the first row is numeric; a header row with column names is expected"
                    .into(),
            });
        }
        let cols = header.len();
        // No per-row allocation, one pass over each line: prediction files of thousands of
        // rows are read on the critical path of `krigopt fit`.
        let mut values = Vec::with_capacity(text.len() / 8);
        let mut rows = 0;
        let mut row_lines = Vec::new();
        for (line, l) in lines {
            let row_start = values.len();
            let mut j = 0;
            let mut failure = None;
            // The cells between commas (a byte scan: cells are short, and ',' is ASCII, so
            // every cut is at a character boundary).
            let bytes = l.as_bytes();
            let mut start = 0;
            loop {
                // A plain decimal that ends at a comma or at the end of the line is the whole
                // cell, with nothing to trim: its value is taken as it is read. Anything else
                // goes through the cell's text.
                let (value, end) = match crate::decimal::fast_prefix(&bytes[start..]) {
                    Some((v, len))
                        if bytes.get(start + len).is_none_or(|&b| b == b',')
                            && failure.is_none() =>
                    {
                        (Some(v), start + len)
                    }
                    _ => {
                        let end = bytes[start..]
                            .iter()
                            .position(|&b| b == b',')
                            .map_or(bytes.len(), |k| start + k);
                        (None, end)
                    }
                };
                if j < cols && failure.is_none() {
                    match value.map_or_else(|| parse_cell(&l[start..end], allow_non_finite), Ok) {
                        Ok(v) => values.push(v),
                        Err(kind) => failure = Some((j, kind)),
                    }
                }
                j += 1;
                if end == bytes.len() {
                    break;
                }
                start = end + 1;
            }
            // The number of cells is checked before their content, as the message says
            // which is wrong first.
            if j != cols {
                return Err(TableError::Line {
                    path: path.to_path_buf(),
                    line,
                    message: format!("{j} cells, but the header has {cols} columns"),
                });
            }
            if let Some((j, kind)) = failure {
                let cell = l.split(',').nth(j).unwrap_or_default().trim();
                let message = match kind {
                    CellError::NotANumber => format!(
                        "column {} ('{}'): '{cell}' is not a number",
                        j + 1,
                        header[j]
                    ),
                    CellError::NotFinite => format!(
                        "column {} ('{}'): {cell} is not a finite number",
                        j + 1,
                        header[j]
                    ),
                };
                return Err(TableError::Line {
                    path: path.to_path_buf(),
                    line,
                    message,
                });
            }
            debug_assert_eq!(values.len(), row_start + cols);
            rows += 1;
            row_lines.push(line);
        }
        Ok(Table {
            header,
            values,
            rows,
            lines: row_lines,
        })
    }
}

/// Why a cell is not a value of the table.
enum CellError {
    NotANumber,
    NotFinite,
}

/// A cell's number: surrounding whitespace trimmed as `str::trim` does (only non-ASCII cells or
/// cells with ASCII whitespace at an end need the trim), parsed as `str::parse` does
/// ([`crate::decimal::parse_f64`]).
#[inline]
fn parse_cell(cell: &str, allow_non_finite: bool) -> Result<f64, CellError> {
    let bytes = cell.as_bytes();
    let plain = match (bytes.first(), bytes.last()) {
        (Some(a), Some(z)) => a.is_ascii_graphic() && z.is_ascii_graphic(),
        _ => false,
    };
    let cell = if plain { cell } else { cell.trim() };
    let v = crate::decimal::parse_f64(cell).map_err(|_| CellError::NotANumber)?;
    if !allow_non_finite && !v.is_finite() {
        return Err(CellError::NotFinite);
    }
    Ok(v)
}

/// Writes a numeric table as CSV. Floats use the shortest representation that reads back
/// bit-identical (zmij's Schubfach/yy algorithm: `0.1`, `1e-7`, `NaN`, `inf`), several times
/// faster than `std::fmt`, which matters for `krigopt fit`'s thousands of predictions.
pub fn write_csv(header: &[&str], rows: usize, value: impl Fn(usize, usize) -> f64) -> String {
    let mut out = String::with_capacity(rows * header.len() * 20);
    out.push_str(&header.join(","));
    out.push('\n');
    write_csv_rows(&mut out, header.len(), 0..rows, value);
    out
}

/// Appends rows `rows` of a `cols`-column table to `out`, as [`write_csv`] writes them (so a
/// table can be formatted in parts, on several threads).
pub fn write_csv_rows(
    out: &mut String,
    cols: usize,
    rows: std::ops::Range<usize>,
    value: impl Fn(usize, usize) -> f64,
) {
    let mut buffer = zmij::Buffer::new();
    for i in rows {
        for j in 0..cols {
            if j > 0 {
                out.push(',');
            }
            out.push_str(buffer.format(value(i, j)));
        }
        out.push('\n');
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> &'static Path {
        Path::new("t.csv")
    }

    #[test]
    fn parses_header_and_rows() {
        let t = Table::parse("a, b,y\n1,2,3\n\n# note\n4,5e-1,6\n", p(), false).unwrap();
        assert_eq!(t.header, vec!["a", "b", "y"]);
        assert_eq!(t.rows, 2);
        assert_eq!(t.row(1), &[4.0, 0.5, 6.0]);
        assert_eq!(t.column(2), vec![3.0, 6.0]);
        assert_eq!(t.lines, vec![2, 5]);
    }

    #[test]
    fn errors_name_file_line_and_column() {
        let e = Table::parse("a,b\n1,2\n3\n", p(), false)
            .unwrap_err()
            .to_string();
        assert_eq!(e, "t.csv:3: 1 cells, but the header has 2 columns");
        let e = Table::parse("a,b\n1,x\n", p(), false)
            .unwrap_err()
            .to_string();
        assert_eq!(e, "t.csv:2: column 2 ('b'): 'x' is not a number");
        let e = Table::parse("a,b\n1,nan\n", p(), false)
            .unwrap_err()
            .to_string();
        assert_eq!(e, "t.csv:2: column 2 ('b'): nan is not a finite number");
        let e = Table::parse("1,2\n", p(), false).unwrap_err().to_string();
        assert!(e.contains("header row"), "{e}");
        assert!(Table::parse("", p(), false).is_err());
    }

    #[test]
    fn a_wrong_cell_count_is_reported_before_a_bad_cell_and_cells_are_trimmed() {
        let e = Table::parse("a,b\n1,x,3\n", p(), false)
            .unwrap_err()
            .to_string();
        assert_eq!(e, "t.csv:2: 3 cells, but the header has 2 columns");
        let e = Table::parse("a,b\n1, inf \n", p(), false)
            .unwrap_err()
            .to_string();
        assert_eq!(e, "t.csv:2: column 2 ('b'): inf is not a finite number");
        let e = Table::parse("a,b\n1,\n", p(), false)
            .unwrap_err()
            .to_string();
        assert_eq!(e, "t.csv:2: column 2 ('b'): '' is not a number");
        // ASCII and Unicode whitespace (a no-break space, U+00A0) around a number, as str::trim.
        let t = Table::parse("a,b\n 1.5\t,\u{a0}-2e-3\u{a0}\n", p(), false).unwrap();
        assert_eq!(t.values, vec![1.5, -2e-3]);
    }

    #[test]
    fn written_floats_round_trip_exactly() {
        let vals = [
            0.1,
            1.0 / 3.0,
            -2.5e-300,
            123_456_789.123_456_78,
            f64::MIN_POSITIVE,
            5e-324,
            -0.0,
            1e-7,
            1e21,
            f64::MAX,
        ];
        // Plus 20,000 finite values with pseudo-random bit patterns (every exponent range).
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut vals: Vec<f64> = vals.to_vec();
        while vals.len() < 20_000 {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1);
            let v = f64::from_bits(state);
            if v.is_finite() {
                vals.push(v);
            }
        }
        let text = write_csv(&["v"], vals.len(), |i, _| vals[i]);
        let t = Table::parse(&text, p(), false).unwrap();
        assert_eq!(t.rows, vals.len());
        for (a, b) in t.column(0).iter().zip(&vals) {
            assert_eq!(a.to_bits(), b.to_bits(), "{b:e}");
        }
        // Non-finite values are written the way the reader accepts them.
        let odd = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
        let text = write_csv(&["v"], 3, |i, _| odd[i]);
        let t = Table::parse(&text, p(), true).unwrap();
        assert!(t.values[0].is_nan());
        assert_eq!(&t.values[1..], &odd[1..]);
    }
}
