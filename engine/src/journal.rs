//! The journal: an append-only JSON-lines history of a run (`journal.jsonl`).
//!
//! Each told trial adds its replicate records (one per evaluation, `"kind":"replicate"`) and
//! then one `"kind":"result"` record (the value told to the optimizer, the best so far and the
//! strategy's diagnostics), all in a single `write`, so a crash leaves at most one torn line
//! at the end. The journal is never truncated: on resume a torn last line is skipped (and a
//! newline appended before the next record), and results found in the journal but missing from
//! the checkpoint are told again from the journal instead of being evaluated again.

use crate::params::Params;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// The observations of a record, by name. An observation the evaluator did not report is NaN
/// in memory; JSON has no NaN (serde_json writes `null`), so it is left out of the map when
/// written, and a `null` (journals written before this rule) reads as left out. A reader
/// maps a missing name back to NaN (`run::recovery::told_outputs`).
mod observations {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};
    use std::collections::BTreeMap;

    pub fn serialize<S: Serializer>(map: &BTreeMap<String, f64>, s: S) -> Result<S::Ok, S::Error> {
        let finite: BTreeMap<&String, f64> = map
            .iter()
            .filter(|(_, v)| v.is_finite())
            .map(|(k, v)| (k, *v))
            .collect();
        finite.serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<BTreeMap<String, f64>, D::Error> {
        let raw = BTreeMap::<String, Option<f64>>::deserialize(d)?;
        Ok(raw
            .into_iter()
            .filter_map(|(k, v)| v.map(|v| (k, v)))
            .collect())
    }
}

/// One evaluation of one replicate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplicateRecord {
    pub trial: u64,
    pub replicate: u64,
    pub x: Vec<f64>,
    pub seed: u64,
    /// "ok" or "failed".
    pub status: String,
    pub y: Option<f64>,
    #[serde(default, with = "observations")]
    pub outputs: BTreeMap<String, f64>,
    pub message: Option<String>,
    /// Seconds the evaluation took.
    pub wall_time: f64,
}

/// The result told to the optimizer for one trial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ResultRecord {
    pub trial: u64,
    pub x: Vec<f64>,
    /// `x` by input name, in the problem's order.
    #[serde(default)]
    pub params: Params,
    pub seed: u64,
    /// "design", "restart", "strategy" or "warm_start".
    pub origin: String,
    pub status: String,
    pub y: Option<f64>,
    /// The sample standard deviation of the replicates' objectives (0 for one replicate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub y_std: Option<f64>,
    /// The noise variance told with `y` (for a mean of k replicates, s²/k; serve's `y_var`),
    /// when measured: a resume tells it again.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub y_var: Option<f64>,
    /// Mean of each observation over the successful replicates.
    #[serde(default, with = "observations")]
    pub outputs: BTreeMap<String, f64>,
    pub message: Option<String>,
    pub replicates: u64,
    /// Wall time of the trial's evaluations (sum over replicates).
    pub wall_time: f64,
    /// Results told so far, this one included.
    pub evaluations: usize,
    /// The best feasible objective so far (with constraints only feasible trials count).
    pub best_y: Option<f64>,
    /// With constraints: whether this result satisfies every one (absent when unconstrained
    /// or failed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feasible: Option<bool>,
    /// Seconds since the run started.
    pub elapsed: f64,
    /// The strategy's record at proposal time (theta, psi, weight, step scale, ...).
    #[serde(default)]
    pub diagnostics: serde_json::Value,
}

/// One evaluation of the recommended trial with a fresh seed (`[run] reevaluate_best`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReevaluationRecord {
    pub trial: u64,
    /// Which of the K re-evaluations (0-based): a resume skips the indices it finds.
    pub index: usize,
    pub seed: u64,
    /// "ok" or "failed".
    pub status: String,
    pub y: Option<f64>,
    #[serde(default, with = "observations")]
    pub outputs: BTreeMap<String, f64>,
    pub message: Option<String>,
    pub wall_time: f64,
}

/// The recommendation when a run (or session) ends: the best observed trial and, where the
/// noise was measured, `best_predicted` (as in `summary.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecommendationRecord {
    /// Results told so far.
    pub evaluations: usize,
    pub best_observed: Option<u64>,
    pub best_observed_y: Option<f64>,
    pub best_predicted: Option<crate::run::recommend::BestPredicted>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Record {
    Replicate(ReplicateRecord),
    Result(ResultRecord),
    Reevaluation(ReevaluationRecord),
    Recommendation(RecommendationRecord),
}

#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}:{line}: not a journal record: {message}", path.display())]
    Parse {
        path: PathBuf,
        line: usize,
        message: String,
    },
}

/// An open journal, appending.
pub struct Journal {
    path: PathBuf,
    file: std::fs::File,
}

impl Journal {
    /// Opens (creating if needed) for appending. A torn last line is terminated first so the
    /// next record starts on a line of its own.
    pub fn open(path: &Path) -> Result<Self, JournalError> {
        let io = |source| JournalError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .read(true)
            .append(true)
            .open(path)
            .map_err(io)?;
        let len = file.metadata().map_err(io)?.len();
        if len > 0 {
            file.seek(SeekFrom::End(-1)).map_err(io)?;
            let mut last = [0u8; 1];
            file.read_exact(&mut last).map_err(io)?;
            if last[0] != b'\n' {
                file.write_all(b"\n").map_err(io)?;
            }
        }
        Ok(Journal {
            path: path.to_path_buf(),
            file,
        })
    }

    /// Appends records in one write.
    pub fn append(&mut self, records: &[Record]) -> Result<(), JournalError> {
        let mut text = String::new();
        for r in records {
            let line = serde_json::to_string(r).map_err(|e| JournalError::Io {
                path: self.path.clone(),
                source: std::io::Error::other(e),
            })?;
            text.push_str(&line);
            text.push('\n');
        }
        self.file
            .write_all(text.as_bytes())
            .map_err(|source| JournalError::Io {
                path: self.path.clone(),
                source,
            })
    }
}

/// Reads every complete record. A torn final line (no newline, not valid JSON) is skipped;
/// a bad line elsewhere is an error naming the line.
pub fn read(path: &Path) -> Result<Vec<Record>, JournalError> {
    read_noting_skipped(path).map(|(records, _)| records)
}

/// [`read`], also returning the 1-based numbers of the lines skipped as torn writes (text that
/// is not JSON; a crash mid-write leaves one, and reopening terminates it), so that a caller
/// can say so instead of skipping them silently.
pub fn read_noting_skipped(path: &Path) -> Result<(Vec<Record>, Vec<usize>), JournalError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((Vec::new(), Vec::new())),
        Err(source) => {
            return Err(JournalError::Io {
                path: path.to_path_buf(),
                source,
            })
        }
    };
    let ends_clean = text.ends_with('\n');
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::with_capacity(lines.len());
    let mut skipped = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str::<Record>(line) {
            Ok(r) => out.push(r),
            Err(e) => {
                let last = i + 1 == lines.len();
                // A torn write can only be the last line; a line terminated by a later
                // newline that we appended on reopen is also torn.
                let torn = (last && !ends_clean)
                    || serde_json::from_str::<serde_json::Value>(line).is_err();
                if torn {
                    skipped.push(i + 1);
                    continue;
                }
                return Err(JournalError::Parse {
                    path: path.to_path_buf(),
                    line: i + 1,
                    message: e.to_string(),
                });
            }
        }
    }
    Ok((out, skipped))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result(trial: u64) -> Record {
        Record::Result(ResultRecord {
            trial,
            x: vec![0.1, 0.2],
            params: Params::zip(&["a", "b"], &[0.1, 0.2]),
            feasible: None,
            seed: 9,
            origin: "design".into(),
            status: "ok".into(),
            y: Some(1.5),
            y_std: Some(0.0),
            y_var: None,
            outputs: BTreeMap::new(),
            message: None,
            replicates: 1,
            wall_time: 0.001,
            evaluations: trial as usize + 1,
            best_y: Some(1.5),
            elapsed: 0.1,
            diagnostics: serde_json::Value::Null,
        })
    }

    #[test]
    fn append_read_and_torn_tail() {
        let dir = std::env::temp_dir().join(format!("krigopt-journal-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("journal.jsonl");
        let _ = std::fs::remove_file(&path);
        let mut j = Journal::open(&path).unwrap();
        j.append(&[result(0), result(1)]).unwrap();
        drop(j);
        // Simulate a crash in the middle of a write.
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .unwrap();
        f.write_all(b"{\"kind\":\"result\",\"tri").unwrap();
        drop(f);
        assert_eq!(read(&path).unwrap().len(), 2);
        let mut j = Journal::open(&path).unwrap();
        j.append(&[result(2)]).unwrap();
        let recs = read(&path).unwrap();
        assert_eq!(recs.len(), 3);
        assert_eq!(recs[2], result(2));
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// An observation the evaluator did not report (NaN) is left out of the written record,
    /// and a `null` written by an older engine reads as left out: both journals read back.
    #[test]
    fn a_missing_observation_round_trips() {
        let mut r = result(0);
        if let Record::Result(rr) = &mut r {
            rr.outputs = BTreeMap::from([("a".to_owned(), f64::NAN), ("b".to_owned(), 2.5)]);
        }
        let line = serde_json::to_string(&r).unwrap();
        assert!(line.contains(r#""outputs":{"b":2.5}"#), "{line}");
        let back: Record = serde_json::from_str(&line).unwrap();
        let Record::Result(back) = back else {
            panic!("{back:?}")
        };
        assert_eq!(back.outputs, BTreeMap::from([("b".to_owned(), 2.5)]));
        let old = line.replace(r#""outputs":{"b":2.5}"#, r#""outputs":{"a":null,"b":2.5}"#);
        let Record::Result(old) = serde_json::from_str::<Record>(&old).unwrap() else {
            panic!()
        };
        assert_eq!(old.outputs, back.outputs);
    }
}
