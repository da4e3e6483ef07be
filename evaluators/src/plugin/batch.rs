//! `evaluate_batch` (ABI 1.1) on a raw instance: one call for many (x, seed) jobs, with the
//! per-job statuses mapped as a single `evaluate`'s would be.
//!
//! The rule that keeps the batch path equal to a loop of single calls (docs/plugin-abi.md): the
//! first job with status `KRIGOPT_FATAL` keeps its error and the instance is dropped after the
//! call; every later `FATAL` job is [`JobOutcome::Rerun`]: the evaluator runs it again on its own,
//! on a fresh instance, as the loop would have. A rejected call (`BAD_ARGUMENT`) reruns every
//! job singly on the same instance; an unusable one (`FATAL`, or a code that is no status) reruns
//! them all on a fresh instance.

use super::instance::RawInstance;
use crate::{EvalError, Job};
use krigopt_plugin::ffi::*;

/// Capacity of each job's error slot in a batch (shorter than a single call's: a batch holds many).
pub(super) const JOB_ERR_CAP: usize = 512;

/// What became of one job of a batch.
#[derive(Debug)]
pub(super) enum JobOutcome {
    Done(Result<Vec<f64>, EvalError>),
    /// Not evaluated by this call (or not on a usable instance): evaluate it again singly.
    Rerun,
}

/// The jobs' outcomes, and whether the instance must be dropped before the next call.
#[derive(Debug)]
pub(super) struct BatchOutcome {
    pub(super) jobs: Vec<JobOutcome>,
    pub(super) instance_lost: bool,
}

impl BatchOutcome {
    fn all(n: usize, make: impl Fn() -> JobOutcome, instance_lost: bool) -> Self {
        BatchOutcome {
            jobs: (0..n).map(|_| make()).collect(),
            instance_lost,
        }
    }
}

impl RawInstance {
    /// One `evaluate_batch` call for `jobs` (their `x` have the right length: the caller
    /// checked). Without the entry every job is [`JobOutcome::Rerun`].
    pub(super) fn evaluate_batch(&mut self, jobs: &[(Vec<f64>, u64)]) -> BatchOutcome {
        let n = jobs.len();
        let Some(batch_fn) = self.lib.evaluate_batch_fn else {
            return BatchOutcome::all(n, || JobOutcome::Rerun, false);
        };
        if n == 0 {
            return BatchOutcome::all(0, || JobOutcome::Rerun, false);
        }
        let (n_in, n_out) = (self.n_in as usize, self.n_out as usize);
        let mut x = Vec::with_capacity(n * n_in);
        for (xj, _) in jobs {
            x.extend_from_slice(xj);
        }
        let seeds: Vec<u64> = jobs.iter().map(|(_, s)| *s).collect();
        let mut y = vec![f64::NAN; n * n_out];
        let mut status = vec![-1i32; n];
        let mut err = vec![0u8; n * JOB_ERR_CAP];
        let guard = self.serial_guard();
        // SAFETY: the instance is live and used by one thread; x holds n·n_in values, seeds n,
        // y n·n_out, status n, and err n·JOB_ERR_CAP bytes, all owned here for the call.
        let code = unsafe {
            batch_fn(
                self.ptr.as_ptr(),
                n as i64,
                x.as_ptr(),
                self.n_in,
                seeds.as_ptr(),
                y.as_mut_ptr(),
                self.n_out,
                status.as_mut_ptr(),
                err.as_mut_ptr().cast(),
                JOB_ERR_CAP as i64,
            )
        };
        drop(guard);
        match code {
            KRIGOPT_OK => {}
            // The call was refused as a whole: the instance is fine, the jobs go singly.
            KRIGOPT_BAD_ARGUMENT => return BatchOutcome::all(n, || JobOutcome::Rerun, false),
            // Unusable, or a code that is no status: nothing can be trusted.
            _ => return BatchOutcome::all(n, || JobOutcome::Rerun, true),
        }
        let mut lost = false;
        let outcomes = (0..n)
            .map(|j| {
                let code = status[j];
                let slot = &err[j * JOB_ERR_CAP..(j + 1) * JOB_ERR_CAP];
                if code == KRIGOPT_OK {
                    return JobOutcome::Done(Ok(y[j * n_out..(j + 1) * n_out].to_vec()));
                }
                let e = self.status_error(code, slot);
                if matches!(e, EvalError::Fatal(_)) {
                    if lost {
                        return JobOutcome::Rerun;
                    }
                    lost = true;
                }
                JobOutcome::Done(Err(e))
            })
            .collect();
        BatchOutcome {
            jobs: outcomes,
            instance_lost: lost,
        }
    }
}

/// The jobs of a batch as owned (x, seed) pairs, for a call that may cross to an instance
/// thread.
pub(super) fn owned_jobs(jobs: &[Job<'_>]) -> Vec<(Vec<f64>, u64)> {
    jobs.iter().map(|j| (j.x.to_vec(), j.seed)).collect()
}
