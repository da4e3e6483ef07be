//! The run loop hands a trial's replicates to one worker as one `evaluate_batch` call when the
//! evaluator has a native batch, and the run is the same as with one call per replicate: the
//! same trials, seeds and values in the journal (docs/design.md "Evaluators", run/driver.rs).

use krigopt::journal::{self, Record};
use krigopt::optimizer::{Optimizer, OptimizerConfig, StrategyConfig};
use krigopt::progress::Progress;
use krigopt::run::{self, Dispatch, RunOptions, RunState};
use krigopt::space::Space;
use krigopt::strategy::candidate::CandidateSettings;
use krigopt_evaluators::{
    EvalError, Evaluator, EvaluatorFactory, Input, Job, Problem, RunDefaults,
};
use std::sync::{Arc, Mutex};

/// A noisy sphere: y = Σ x² + a term from the seed, so replicates differ and a mixed-up seed
/// shows. `native` says whether it claims a native batch; `calls` records each batch's size.
#[derive(Clone)]
struct Noisy {
    problem: Arc<Problem>,
    native: bool,
    calls: Arc<Mutex<Vec<usize>>>,
}

fn value(x: &[f64], seed: u64) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>() + (seed % 1009) as f64 * 1e-4
}

impl Evaluator for Noisy {
    fn problem(&self) -> &Problem {
        &self.problem
    }

    fn evaluate(&mut self, x: &[f64], seed: u64) -> Result<Vec<f64>, EvalError> {
        if x[0] > 4.5 {
            return Err(EvalError::Failed("no value near the upper edge".into()));
        }
        Ok(vec![value(x, seed), seed as f64])
    }

    fn evaluate_batch(&mut self, jobs: &[Job<'_>]) -> Vec<Result<Vec<f64>, EvalError>> {
        self.calls
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push(jobs.len());
        jobs.iter().map(|j| self.evaluate(j.x, j.seed)).collect()
    }

    fn native_batch(&self) -> bool {
        self.native
    }
}

impl EvaluatorFactory for Noisy {
    fn problem(&self) -> &Problem {
        &self.problem
    }

    fn create(&self) -> Result<Box<dyn Evaluator>, EvalError> {
        Ok(Box::new(self.clone()))
    }

    fn native_batch(&self) -> bool {
        self.native
    }
}

struct Quiet;
impl Progress for Quiet {}

fn problem() -> Problem {
    Problem {
        inputs: (0..3)
            .map(|i| Input {
                name: format!("x{i}"),
                lower: -5.0,
                upper: 5.0,
                ..Default::default()
            })
            .collect(),
        outputs: vec!["y".into(), "seed".into()],
        stochastic: true,
        run_defaults: RunDefaults::default(),
        config: serde_json::Value::Null,
        traces: Vec::new(),
        objectives: Vec::new(),
        constraints: Vec::new(),
    }
}

/// Runs 16 trials of 4 replicates on 2 workers; returns the journal's records and the batch
/// calls the evaluator saw.
fn run_once(native: bool, tag: &str) -> (Vec<Record>, Vec<usize>) {
    let out = std::env::temp_dir().join(format!(
        "krigopt-batched-replicates-{tag}-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    let space = Space::from_bounds(&[(-5.0, 5.0); 3]).unwrap();
    let config = OptimizerConfig::new(
        StrategyConfig::Candidate(CandidateSettings::default()),
        8,
        Some(16),
        7,
    );
    let mut state = RunState {
        optimizer: Optimizer::new(space, config).unwrap(),
        repeats: 4,
        batch: 2,
        outputs: vec!["y".into(), "seed".into()],
        elapsed_before: 0.0,
        dispatch: Dispatch::Batch,
        max_consecutive_failures: 0,
    };
    let calls = Arc::new(Mutex::new(Vec::new()));
    let factory = Noisy {
        problem: Arc::new(problem()),
        native,
        calls: Arc::clone(&calls),
    };
    // As the run setup does: trials.csv exists (with its header) before the loop appends.
    let names: Vec<String> = (0..3).map(|i| format!("x{i}")).collect();
    run::TrialsCsv::new(&out, &names, &state.outputs)
        .rewrite(&[])
        .unwrap();
    let opts = RunOptions {
        workers: 2,
        out_dir: out.clone(),
        log_dir: None,
        reevaluate_best: 0,
    };
    run::run(&mut state, &factory, &opts, &Quiet).unwrap();
    let (records, _) = journal::read_noting_skipped(&out.join(run::JOURNAL_FILE)).unwrap();
    let _ = std::fs::remove_dir_all(&out);
    let calls = calls.lock().unwrap().clone();
    (records, calls)
}

/// What must not depend on how replicates were dispatched, per record, sorted by trial and
/// replicate (the order in which workers finish is timing).
fn essence(records: &[Record]) -> Vec<String> {
    let mut v: Vec<String> = records
        .iter()
        .map(|r| match r {
            Record::Replicate(r) => format!(
                "rep {} {} {:?} {} {} {:?} {:?} {:?}",
                r.trial,
                r.replicate,
                r.x.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                r.seed,
                r.status,
                r.y.map(f64::to_bits),
                r.outputs
                    .iter()
                    .map(|(k, v)| (k.clone(), v.to_bits()))
                    .collect::<Vec<_>>(),
                r.message
            ),
            Record::Result(r) => format!(
                "res {} {:?} {} {:?} {:?} {:?}",
                r.trial,
                r.x.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                r.status,
                r.y.map(f64::to_bits),
                r.y_std.map(f64::to_bits),
                r.message
            ),
            other => format!("{other:?}"),
        })
        .collect();
    v.sort();
    v
}

#[test]
fn batched_replicates_give_the_same_run_as_single_calls() {
    let (single, single_calls) = run_once(false, "single");
    let (batched, batched_calls) = run_once(true, "batched");
    assert!(
        single_calls.is_empty(),
        "no native batch: one call per replicate"
    );
    // One batch call of 4 replicates per trial.
    assert_eq!(batched_calls, vec![4; 16]);
    let (a, b) = (essence(&single), essence(&batched));
    let per_trial = single
        .iter()
        .filter(|r| matches!(r, Record::Replicate(_) | Record::Result(_)))
        .count();
    assert_eq!(
        per_trial,
        16 * 5,
        "4 replicate records and a result per trial"
    );
    // And, at the end, the recommendation (a stochastic evaluator with replicates has one).
    assert!(matches!(single.last(), Some(Record::Recommendation(_))));
    assert_eq!(a.len(), 16 * 5 + 1);
    assert_eq!(a, b);
    // The seeds reached the evaluator: each replicate's `seed` output is its record's seed.
    for r in &batched {
        if let Record::Replicate(r) = r {
            if let Some(s) = r.outputs.get("seed") {
                assert_eq!(*s, r.seed as f64);
            }
        }
    }
}
