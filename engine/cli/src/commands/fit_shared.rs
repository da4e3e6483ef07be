//! The work `krigopt fit` shares with a helper thread, which the calling thread never waits
//! for.
//!
//! While the calling thread fits the model, the helper reads the predict file and formats its
//! cells ([`Sites::read`]); then both predict and format blocks of rows, each taking the next
//! block nobody has taken. On an idle core this halves the work after the fit. On a loaded
//! machine, however, a thread that waits for another also waits for the scheduler to run it
//! again (milliseconds, when other processes hold the cores), which cost more than the whole
//! prediction of a small job. So nothing here waits: when the calling thread needs something
//! the helper has not delivered yet — the sites, or the block it is on — it computes it itself
//! (the values are the same to the bit, whoever computes them; the first one stored is kept),
//! and it never joins the helper: a helper that is late only finishes the piece it is on, and
//! the process does not wait for it when it exits.

use super::fit_sites::Sites;
use super::Failure;
use krigopt::kriging::{KrigingModel, PredictWorkspace};
use krigopt::table::Table;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};
use std::thread::Thread;

/// Rows per block of predictions: the predictor's own block ([`KrigingModel::predict_batch`]
/// solves 256 sites at a time), eight blocks for 2000 sites.
const ROWS_PER_BLOCK: usize = 256;

/// The prediction sites and a slot for each block of their output.
pub struct Job {
    pub sites: Sites,
    blocks: Vec<OnceLock<Block>>,
}

/// The predictions of one block of rows and their output text.
pub struct Block {
    pub y: Vec<f64>,
    pub text: String,
}

/// What the calling thread and the helper share.
pub struct Shared {
    predict: PathBuf,
    /// The training table (its header checks the predict file's columns) and its inputs.
    train: Table,
    dim: usize,
    job: OnceLock<Result<Job, Failure>>,
    model: OnceLock<KrigingModel>,
    next_block: AtomicUsize,
    /// Set when the calling thread has given up (an error): the helper stops waiting.
    quit: AtomicBool,
}

impl Shared {
    pub fn new(predict: PathBuf, train: &Table, dim: usize) -> Arc<Shared> {
        Arc::new(Shared {
            predict,
            train: train.clone(),
            dim,
            job: OnceLock::new(),
            model: OnceLock::new(),
            next_block: AtomicUsize::new(0),
            quit: AtomicBool::new(false),
        })
    }

    /// The sites, read on this thread unless they have been already (if the other thread is
    /// reading them meanwhile, both do, and the first result is kept).
    pub fn job(&self) -> &Result<Job, Failure> {
        if let Some(job) = self.job.get() {
            return job;
        }
        let job = Sites::read(&self.predict, &self.train, self.dim).map(|sites| Job {
            blocks: (0..sites.rows.div_ceil(ROWS_PER_BLOCK))
                .map(|_| OnceLock::new())
                .collect(),
            sites,
        });
        let _ = self.job.set(job);
        self.job.get().unwrap_or_else(|| unreachable!("set above"))
    }

    /// Hands the fitted model over; the helper starts on the blocks.
    pub fn set_model(&self, model: KrigingModel, helper: Option<&Thread>) -> &KrigingModel {
        let model = self.model.get_or_init(|| model);
        if let Some(h) = helper {
            h.unpark();
        }
        model
    }

    /// Tells a waiting helper to stop.
    pub fn give_up(&self, helper: Option<&Thread>) {
        self.quit.store(true, Ordering::Release);
        if let Some(h) = helper {
            h.unpark();
        }
    }

    /// Predicts and formats the blocks nobody has taken yet, then (`finish`) the ones taken
    /// but not done: after `work(.., true)` every block is there.
    fn work(&self, job: &Job, model: &KrigingModel, finish: bool) {
        let mut ws = PredictWorkspace::default();
        let n_blocks = job.blocks.len();
        let mut compute = |b: usize| {
            if job.blocks[b].get().is_none() {
                let _ = job.blocks[b].set(predict_block(model, &job.sites, b, &mut ws));
            }
        };
        loop {
            let b = self.next_block.fetch_add(1, Ordering::Relaxed);
            if b >= n_blocks {
                break;
            }
            compute(b);
        }
        if finish {
            (0..n_blocks).for_each(compute);
        }
    }

    /// Every block, in order, computed here where the helper has not delivered them.
    pub fn blocks<'j>(&self, job: &'j Job, model: &KrigingModel) -> Vec<&'j Block> {
        self.work(job, model, true);
        job.blocks
            .iter()
            .map(|b| b.get().unwrap_or_else(|| unreachable!("computed above")))
            .collect()
    }
}

/// Starts the helper: it reads the sites, waits for the model, then takes blocks. `None` if no
/// thread could be started (the calling thread then does everything).
pub fn spawn_helper(shared: &Arc<Shared>) -> Option<Thread> {
    let shared = Arc::clone(shared);
    let handle = std::thread::Builder::new()
        .name("fit-helper".into())
        .spawn(move || {
            let Ok(job) = shared.job() else { return };
            let model = loop {
                if shared.quit.load(Ordering::Acquire) {
                    return;
                }
                if let Some(model) = shared.model.get() {
                    break model;
                }
                std::thread::park();
            };
            shared.work(job, model, false);
        })
        .ok()?;
    // Not joined (module docs): the handle is dropped, the thread detached.
    Some(handle.thread().clone())
}

fn predict_block(
    model: &KrigingModel,
    sites: &Sites,
    b: usize,
    ws: &mut PredictWorkspace,
) -> Block {
    let dim = model.dim;
    let rows = b * ROWS_PER_BLOCK..((b + 1) * ROWS_PER_BLOCK).min(sites.rows);
    let m = rows.len();
    let (mut y, mut mse) = (vec![0.0; m], vec![0.0; m]);
    model.predict_batch(
        &sites.x[rows.start * dim..rows.end * dim],
        &mut y,
        Some(&mut mse),
        ws,
    );
    let mut text = String::new();
    sites.write_rows(&mut text, rows, &y, &mse);
    Block { y, text }
}
