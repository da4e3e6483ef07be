//! `--warm-start FILE.csv|DIR`: points evaluated beforehand, told as trials that were never
//! asked.
//!
//! The source is a CSV with a header, or a run folder (its `trials.csv`, which every run writes:
//! so the trials of an earlier study seed a new one). Columns are matched by name, in any
//! order, extra columns ignored: one per searched input (a fixed input's column may be left
//! out: its value is known), and the objective `y`, or, in a file without a `y` column, the
//! one column that is not an input. An optional `status` column (as `trials.csv` has) tells
//! failed trials (`failed`, with `message` when there is one) and skips pending ones.

use super::trials_csv::TRIALS_FILE;
use crate::optimizer::{Optimizer, Outcome};
use crate::settings::SettingsError;
use std::path::{Path, PathBuf};

/// The rows of a CSV text as cells, with their 1-based line numbers; quoted fields (RFC 4180:
/// `"a, b"`, `""` for a quote, line breaks inside quotes) are read as `trials.csv` writes them.
fn parse_csv(text: &str) -> Result<Vec<(usize, Vec<String>)>, String> {
    let mut rows = Vec::new();
    let mut row: Vec<String> = Vec::new();
    let mut cell = String::new();
    let (mut line, mut row_line) = (1usize, 1usize);
    let mut quoted = false;
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        if quoted {
            match c {
                '"' if chars.peek() == Some(&'"') => {
                    chars.next();
                    cell.push('"');
                }
                '"' => quoted = false,
                '\n' => {
                    line += 1;
                    cell.push('\n');
                }
                _ => cell.push(c),
            }
            continue;
        }
        match c {
            '"' if cell.is_empty() => quoted = true,
            ',' => row.push(std::mem::take(&mut cell)),
            '\r' => {}
            '\n' => {
                row.push(std::mem::take(&mut cell));
                if !(row.len() == 1 && row[0].trim().is_empty()) {
                    rows.push((row_line, std::mem::take(&mut row)));
                } else {
                    row.clear();
                }
                line += 1;
                row_line = line;
            }
            _ => cell.push(c),
        }
    }
    if quoted {
        return Err(format!("line {row_line}: a quoted field is not closed"));
    }
    if !cell.is_empty() || !row.is_empty() {
        row.push(cell);
        rows.push((row_line, row));
    }
    Ok(rows)
}

/// Where the rows come from: the file, or a run folder's `trials.csv`.
fn source(path: &Path) -> PathBuf {
    match path.is_dir() {
        true => path.join(TRIALS_FILE),
        false => path.to_path_buf(),
    }
}

/// Tells the rows of the CSV (or run folder) at `path` as trials that were not asked. A
/// non-finite or empty objective, or `status = failed`, is told as a failed trial (a point
/// known to break the simulator); the returned notes say so, one per row.
pub fn warm_start(opt: &mut Optimizer, path: &Path) -> Result<Vec<String>, SettingsError> {
    let file = source(path);
    let shown = file.display().to_string();
    let usage = |m: String| SettingsError(format!("--warm-start {shown}: {m}"));
    let text = std::fs::read_to_string(&file).map_err(|e| usage(e.to_string()))?;
    let rows = parse_csv(&text).map_err(usage)?;
    let Some(((_, header), body)) = rows.split_first() else {
        return Err(usage(
            "empty file: expected a header row and data rows".into(),
        ));
    };
    let header: Vec<&str> = header.iter().map(|h| h.trim()).collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let dims = opt.space().dims().to_vec();
    let names: Vec<&str> = dims.iter().map(|d| d.name.as_str()).collect();

    // Each input's column, or its fixed value.
    let mut input_cols = Vec::with_capacity(dims.len());
    let mut missing = Vec::new();
    for d in &dims {
        match (col(&d.name), d.fixed) {
            (Some(j), _) => input_cols.push(Some(j)),
            (None, Some(_)) => input_cols.push(None),
            (None, None) => missing.push(d.name.as_str()),
        }
    }
    if !missing.is_empty() {
        return Err(usage(format!(
            "no column for input {} (the header is {}; expected a column named after each \
             input: {})",
            missing.join(", "),
            header.join(","),
            names.join(", ")
        )));
    }
    let y_col = match col("y") {
        Some(j) => j,
        None => {
            let rest: Vec<usize> = (0..header.len())
                .filter(|j| !names.contains(&header[*j]))
                .collect();
            match rest.as_slice() {
                [j] => *j,
                _ => {
                    return Err(usage(format!(
                        "no objective column: expected one named 'y', or exactly one column \
                         besides the inputs (the header is {})",
                        header.join(",")
                    )))
                }
            }
        }
    };
    let status_col = col("status");
    let message_col = col("message");
    // The other outputs' columns (trials.csv names them, with `output.` before a name that
    // clashes with a fixed column): a constraint's column is required.
    let roles = opt.config().roles.clone();
    let objective = roles.objective();
    let mut output_cols = Vec::with_capacity(roles.outputs.len());
    for (k, name) in roles.outputs.iter().enumerate() {
        let j = col(name).or_else(|| col(&format!("output.{name}")));
        let constrained = roles.constraints.iter().any(|c| c.index == k);
        if k != objective && constrained && j.is_none() {
            return Err(usage(format!(
                "no column for the constraint output '{name}' (the header is {}): a \
                 constrained problem needs every constraint's value",
                header.join(",")
            )));
        }
        output_cols.push(j);
    }

    let told: Vec<usize> = body
        .iter()
        .filter(|(_, r)| status_col.is_none_or(|j| r.get(j).map(|s| s.trim()) != Some("pending")))
        .map(|(l, _)| *l)
        .collect();
    if let Some(budget) = opt.config().budget {
        if told.len() >= budget {
            return Err(usage(format!(
                "{} rows, but the budget is {budget} evaluations: the warm start would spend \
                 all of it (raise --budget above the number of rows)",
                told.len()
            )));
        }
    }

    let mut notes = Vec::new();
    for (line, r) in body {
        let at = format!("{shown}:{line}");
        let cell = |j: usize| r.get(j).map_or("", |s| s.trim());
        let status = status_col.map(cell);
        if status == Some("pending") {
            notes.push(format!("{at}: a pending trial (never evaluated); skipped"));
            continue;
        }
        let mut x = Vec::with_capacity(dims.len());
        for (d, c) in dims.iter().zip(&input_cols) {
            let v = match c {
                Some(j) => cell(*j).parse::<f64>().map_err(|_| {
                    SettingsError(format!(
                        "--warm-start {at}: column '{}' is '{}', expected a number",
                        d.name,
                        cell(*j)
                    ))
                })?,
                None => d.fixed.unwrap_or(d.lower),
            };
            x.push(v);
        }
        let y_text = cell(y_col);
        let y = match y_text {
            "" => f64::NAN,
            t => t.parse::<f64>().map_err(|_| {
                SettingsError(format!(
                    "--warm-start {at}: column '{}' is '{t}', expected a number (or empty / nan \
                     for a failed evaluation)",
                    header[y_col]
                ))
            })?,
        };
        let outcome = match status {
            Some("failed") => {
                let m = message_col.map(cell).filter(|m| !m.is_empty());
                notes.push(format!("{at}: a failed trial; told as failed"));
                Outcome::Failed(m.unwrap_or("failed (warm start)").to_string())
            }
            _ if y.is_finite() && roles.outputs.is_empty() => Outcome::Value(y),
            _ if y.is_finite() => {
                let mut values = Vec::with_capacity(output_cols.len());
                for (k, c) in output_cols.iter().enumerate() {
                    let v = match (k == objective, c) {
                        (true, _) => y,
                        (false, None) => f64::NAN,
                        (false, Some(j)) => match cell(*j) {
                            "" => f64::NAN,
                            t => t.parse::<f64>().map_err(|_| {
                                SettingsError(format!(
                                    "--warm-start {at}: column '{}' is '{t}', expected a \
                                     number (or empty)",
                                    header[*j]
                                ))
                            })?,
                        },
                    };
                    values.push(v);
                }
                Outcome::Outputs(values)
            }
            _ => {
                notes.push(format!(
                    "{at}: the objective is {}; the point is told as a failed trial",
                    if y_text.is_empty() { "empty" } else { y_text }
                ));
                Outcome::Failed("non-finite objective (warm start)".into())
            }
        };
        opt.tell_new(&x, outcome)
            .map_err(|e| SettingsError(format!("--warm-start {at}: {e}")))?;
    }
    Ok(notes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_fields_are_read_as_trials_csv_writes_them() {
        let rows =
            parse_csv("a,b,message\n1,2,\"x, y \"\"z\"\"\"\n\n3,4,\"two\nlines\"\n5,6,").unwrap();
        assert_eq!(rows.len(), 4);
        assert_eq!(rows[0], (1, vec!["a".into(), "b".into(), "message".into()]));
        assert_eq!(rows[1].1[2], "x, y \"z\"");
        assert_eq!(
            rows[2],
            (4, vec!["3".into(), "4".into(), "two\nlines".into()])
        );
        assert_eq!(rows[3], (6, vec!["5".into(), "6".into(), String::new()]));
        assert!(parse_csv("a\n\"open").unwrap_err().contains("line 2"));
    }
}
