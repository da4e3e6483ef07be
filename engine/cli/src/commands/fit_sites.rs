//! The prediction side of `krigopt fit`: the predict file read and checked against the
//! training file, its cells formatted for the output before the model exists, and the rows of
//! the output CSV completed with the predictions.
//!
//! Formatting the output is a sizeable part of a small job (2000 rows of 6 to 14 numbers), and
//! the input and true-value cells do not depend on the model: [`Sites::read`] formats them
//! while the theta search runs on the other thread, so that after the fit only `y`, `mse` and
//! `std` are left to format ([`Sites::write_rows`]).

use super::Failure;
use krigopt::settings::fit::check_predict_columns;
use krigopt::table::Table;
use std::ops::Range;
use std::path::Path;

/// The prediction sites and their pre-formatted cells.
pub struct Sites {
    /// The predict file's header (its input names are the training file's).
    pub header: Vec<String>,
    pub rows: usize,
    /// The inputs, row-major, `dim` per row.
    pub x: Vec<f64>,
    /// The true values (the predict file's extra last column), with the column's name.
    pub truth: Option<(String, Vec<f64>)>,
    /// Row i's cells: `text[row_end[i−1]..inputs_end[i]]` the inputs, each followed by a
    /// comma; `text[inputs_end[i]..row_end[i]]` a comma and the true value, or nothing.
    text: String,
    inputs_end: Vec<usize>,
    row_end: Vec<usize>,
}

impl Sites {
    /// Reads the predict file, checks its columns against the training table (`dim` inputs,
    /// then y) and formats its cells.
    pub fn read(path: &Path, train: &Table, dim: usize) -> Result<Sites, Failure> {
        let table = Table::read(path, false).map_err(|e| Failure::Usage(e.to_string()))?;
        Sites::from_table(table, path, train, dim)
    }

    /// [`Sites::read`] of a table already read from `path`.
    pub fn from_table(
        table: Table,
        path: &Path,
        train: &Table,
        dim: usize,
    ) -> Result<Sites, Failure> {
        let truth_column = check_predict_columns(train, &table, path)?;
        let cols = table.cols();
        let Table {
            header,
            values,
            rows,
            ..
        } = table;
        let truth = truth_column.map(|j| {
            let t: Vec<f64> = (0..rows).map(|i| values[i * cols + j]).collect();
            (header[j].clone(), t)
        });
        let x = if cols == dim {
            values
        } else {
            let mut x = Vec::with_capacity(rows * dim);
            for row in values.chunks_exact(cols) {
                x.extend_from_slice(&row[..dim]);
            }
            x
        };
        let mut text = String::with_capacity(rows * (dim + 1) * 20);
        let (mut inputs_end, mut row_end) = (Vec::with_capacity(rows), Vec::with_capacity(rows));
        let mut buffer = zmij::Buffer::new();
        for i in 0..rows {
            for &v in &x[i * dim..(i + 1) * dim] {
                text.push_str(buffer.format(v));
                text.push(',');
            }
            inputs_end.push(text.len());
            if let Some((_, t)) = &truth {
                text.push(',');
                text.push_str(buffer.format(t[i]));
            }
            row_end.push(text.len());
        }
        Ok(Sites {
            header,
            rows,
            x,
            truth,
            text,
            inputs_end,
            row_end,
        })
    }

    /// The output's header line: the input names, `y`, `mse`, `std`, and `y_true` when the
    /// predict file has true values.
    pub fn header_line(&self, dim: usize) -> String {
        let mut names: Vec<&str> = self.header[..dim].iter().map(String::as_str).collect();
        names.extend(["y", "mse", "std"]);
        if self.truth.is_some() {
            names.push("y_true");
        }
        let mut line = names.join(",");
        line.push('\n');
        line
    }

    /// Appends the output rows `rows` to `out`, with their predictions `y` and `mse` (one per
    /// row of the range): the inputs, y, mse, std = √max(mse, 0), and the true value, each in
    /// the shortest form that reads back bit-identical ([`krigopt::table::write_csv`]'s).
    pub fn write_rows(&self, out: &mut String, rows: Range<usize>, y: &[f64], mse: &[f64]) {
        let mut buffer = zmij::Buffer::new();
        out.reserve(rows.len() * 64);
        for (k, i) in rows.enumerate() {
            let start = if i == 0 { 0 } else { self.row_end[i - 1] };
            out.push_str(&self.text[start..self.inputs_end[i]]);
            out.push_str(buffer.format(y[k]));
            out.push(',');
            out.push_str(buffer.format(mse[k]));
            out.push(',');
            out.push_str(buffer.format(mse[k].max(0.0).sqrt()));
            out.push_str(&self.text[self.inputs_end[i]..self.row_end[i]]);
            out.push('\n');
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use krigopt::table::write_csv;

    fn table(text: &str) -> Table {
        Table::parse(text, Path::new("t.csv"), false).unwrap()
    }

    /// The rows as `write_csv` writes the same table (the previous way, and the reference).
    fn reference(sites: &Sites, dim: usize, y: &[f64], mse: &[f64]) -> String {
        let header = sites.header_line(dim);
        let names: Vec<&str> = header.trim_end().split(',').collect();
        write_csv(&names, sites.rows, |i, j| match j {
            j if j < dim => sites.x[i * dim + j],
            j if j == dim => y[i],
            j if j == dim + 1 => mse[i],
            j if j == dim + 2 => mse[i].max(0.0).sqrt(),
            _ => sites.truth.as_ref().map_or(f64::NAN, |t| t.1[i]),
        })
    }

    fn written(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        path
    }

    #[test]
    fn rows_written_in_parts_equal_the_whole_table_written_at_once() {
        let dir = std::env::temp_dir().join(format!("krigopt-fit-sites-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let train = table("a,b,y\n0,0,1\n1,0,2\n");
        let y = [0.1, -2.5e-300, 1.0 / 3.0, f64::NAN];
        let mse = [1e-17, -3.0, 7.0, 0.0];
        for (name, text, truth) in [
            ("plain.csv", "a,b\n0.5,1\n2,-0\n1e300,3.25\n-7,0.1\n", false),
            (
                "truth.csv",
                "a,b,y\n0.5,1,9\n2,-0,8.5\n1e300,3.25,-1\n-7,0.1,0\n",
                true,
            ),
        ] {
            let sites = Sites::read(&written(&dir, name, text), &train, 2).unwrap();
            assert_eq!(sites.truth.is_some(), truth);
            let expected = reference(&sites, 2, &y, &mse);
            for split in 0..=4 {
                let mut out = sites.header_line(2);
                sites.write_rows(&mut out, 0..split, &y[..split], &mse[..split]);
                sites.write_rows(&mut out, split..4, &y[split..], &mse[split..]);
                assert_eq!(out, expected, "{name}, split at {split}");
            }
        }
        let e = Sites::read(&written(&dir, "bad.csv", "a,c\n1,2\n"), &train, 2)
            .err()
            .unwrap();
        assert!(e.message().contains("column 2 is 'c'"), "{}", e.message());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
