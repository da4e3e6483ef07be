//! `trials.csv`: one row per told trial, inputs and outputs by name, for a spreadsheet or
//! `pandas.read_csv` (docs/cli.md, "Files written in DIR").
//!
//! Columns: `trial, origin, status`, every input by name, `y` (the objective, mean over the
//! replicates), `y_std` (their sample standard deviation), every other output by name (means),
//! `replicates, wall_time, message`; a constrained problem adds `feasible` (`true` / `false`,
//! empty for a failure) after `y_std`. A row is appended as each trial is told; the journal is the
//! source of truth, so the file is rebuilt from it whenever a run starts or resumes (after a
//! crash the two always agree).

use crate::journal::ResultRecord;
use std::io::Write;
use std::path::{Path, PathBuf};

pub const TRIALS_FILE: &str = "trials.csv";

/// The fixed columns; an input or output with one of these names gets a prefix.
const FIXED: [&str; 9] = [
    "trial",
    "origin",
    "status",
    "y",
    "y_std",
    "feasible",
    "replicates",
    "wall_time",
    "message",
];

/// The column layout of one run's `trials.csv`.
#[derive(Clone, Debug)]
pub struct TrialsCsv {
    path: PathBuf,
    inputs: Vec<String>,
    /// The problem's outputs, in declared order.
    outputs: Vec<String>,
    /// The observations (the outputs other than the objective).
    observations: Vec<String>,
    /// Whether the problem has constraints (a `feasible` column).
    constrained: bool,
}

/// A CSV field: quoted when it holds a comma, quote or line break (RFC 4180).
fn field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn number(v: Option<f64>) -> String {
    match v {
        Some(v) if v.is_finite() => {
            let mut b = zmij::Buffer::new();
            b.format(v).to_string()
        }
        _ => String::new(),
    }
}

impl TrialsCsv {
    /// `outputs[0]` is the objective (written as `y`); [`TrialsCsv::objective`] names another.
    pub fn new(dir: &Path, inputs: &[String], outputs: &[String]) -> Self {
        TrialsCsv {
            path: dir.join(TRIALS_FILE),
            inputs: inputs.to_vec(),
            outputs: outputs.to_vec(),
            observations: outputs.iter().skip(1).cloned().collect(),
            constrained: false,
        }
    }

    /// The problem has constraints: each row says whether the trial is feasible.
    pub fn constrained(mut self, constrained: bool) -> Self {
        self.constrained = constrained;
        self
    }

    /// The objective is output `k` (`objectives = [...]`): it is written as `y`, the others
    /// by name.
    pub fn objective(mut self, k: usize) -> Self {
        self.observations = self
            .outputs
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != k)
            .map(|(_, n)| n.clone())
            .collect();
        self
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Column names, with a prefix (`input.`, `output.`) on names that clash.
    pub fn header(&self) -> Vec<String> {
        let name = |prefix: &str, n: &String| match FIXED.contains(&n.as_str()) {
            true => format!("{prefix}.{n}"),
            false => n.clone(),
        };
        let mut h: Vec<String> = ["trial", "origin", "status"].map(String::from).to_vec();
        h.extend(self.inputs.iter().map(|n| name("input", n)));
        h.push("y".into());
        h.push("y_std".into());
        if self.constrained {
            h.push("feasible".into());
        }
        h.extend(self.observations.iter().map(|n| name("output", n)));
        h.extend(["replicates", "wall_time", "message"].map(String::from));
        h
    }

    /// One row, from a journal result record.
    pub fn row(&self, r: &ResultRecord) -> String {
        let mut cells = vec![r.trial.to_string(), field(&r.origin), field(&r.status)];
        for (i, _) in self.inputs.iter().enumerate() {
            cells.push(number(r.x.get(i).copied()));
        }
        cells.push(number(r.y));
        cells.push(number(r.y_std));
        if self.constrained {
            cells.push(r.feasible.map_or(String::new(), |f| f.to_string()));
        }
        for name in &self.observations {
            cells.push(number(r.outputs.get(name).copied()));
        }
        cells.push(r.replicates.to_string());
        cells.push(number(Some(r.wall_time)));
        cells.push(field(r.message.as_deref().unwrap_or("")));
        cells.join(",")
    }

    /// Writes the whole file from these records (atomically: a reader never sees half a file).
    pub fn rewrite<'a>(
        &self,
        records: impl IntoIterator<Item = &'a ResultRecord>,
    ) -> std::io::Result<()> {
        let mut text = self
            .header()
            .iter()
            .map(|h| field(h))
            .collect::<Vec<_>>()
            .join(",");
        text.push('\n');
        for r in records {
            text.push_str(&self.row(r));
            text.push('\n');
        }
        let tmp = self.path.with_extension("csv.tmp");
        std::fs::write(&tmp, text)?;
        std::fs::rename(&tmp, &self.path)
    }

    /// Appends one row (the file exists: [`TrialsCsv::rewrite`] made it).
    pub fn append(&self, r: &ResultRecord) -> std::io::Result<()> {
        let mut f = std::fs::OpenOptions::new().append(true).open(&self.path)?;
        f.write_all(format!("{}\n", self.row(r)).as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    #[test]
    fn header_and_rows_name_inputs_and_outputs_and_quote_messages() {
        let dir = std::env::temp_dir().join(format!("krigopt-trials-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let csv = TrialsCsv::new(
            &dir,
            &["Kp".into(), "y".into()],
            &["J".into(), "ise".into()],
        );
        assert_eq!(
            csv.header().join(","),
            "trial,origin,status,Kp,input.y,y,y_std,ise,replicates,wall_time,message"
        );
        let rec = |trial: u64, y: Option<f64>, message: Option<&str>| ResultRecord {
            trial,
            x: vec![0.5, 2.0],
            seed: 1,
            origin: "design".into(),
            status: if y.is_some() { "ok" } else { "failed" }.into(),
            y,
            y_std: y.map(|_| 0.25),
            y_var: None,
            outputs: y
                .map(|_| BTreeMap::from([("ise".to_string(), 3.0)]))
                .unwrap_or_default(),
            message: message.map(String::from),
            replicates: 2,
            wall_time: 1.5,
            evaluations: trial as usize + 1,
            best_y: y,
            elapsed: 0.0,
            diagnostics: serde_json::Value::Null,
            params: Default::default(),
            feasible: None,
        };
        csv.rewrite([&rec(0, Some(1.25), None)]).unwrap();
        csv.append(&rec(1, None, Some("solver \"x\", diverged")))
            .unwrap();
        let text = std::fs::read_to_string(csv.path()).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[1], "0,design,ok,0.5,2.0,1.25,0.25,3.0,2,1.5,");
        assert_eq!(
            lines[2],
            "1,design,failed,0.5,2.0,,,,2,1.5,\"solver \"\"x\"\", diverged\""
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
