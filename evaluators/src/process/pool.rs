//! The pool of workers behind one [`super::ExecFactory`]: leases of request slots, restarts with
//! back-off, the exclusive retry after a death, and the staged shutdown.

use super::child::lock;
use super::problem::check_same_inputs;
use super::worker::{spawn_worker, CallError, SpawnSpec, Worker};
use crate::protocol::{self, ExecInitializeResult, RpcError};
use crate::{EvalError, Problem};
use serde_json::Value;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

pub(super) struct Slot {
    pub(super) worker: Option<Arc<Worker>>,
    pub(super) inflight: usize,
    pub(super) capacity: usize,
    pub(super) starting: bool,
    pub(super) generation: u64,
    /// Consecutive failed starts, and when the next start may be tried: a command that fails
    /// to start is retried with back-off rather than on every evaluation.
    pub(super) failed_starts: u32,
    pub(super) retry_at: Option<Instant>,
}

/// Wait before the next start after `failures` consecutive failed ones: 0.25 s doubling, at
/// most 10 s.
fn start_backoff(failures: u32) -> Duration {
    Duration::from_millis(250u64.saturating_mul(1 << failures.saturating_sub(1).min(6)))
        .min(Duration::from_secs(10))
}

pub(super) struct PoolState {
    pub(super) slots: Vec<Slot>,
    pub(super) shut_down: bool,
    /// Exclusive claims (retries) waiting for an idle worker.
    pub(super) exclusive_waiting: usize,
}

pub(super) struct Pool {
    pub(super) spec: SpawnSpec,
    pub(super) problem: Arc<Problem>,
    /// The first worker declared `capabilities.batch` / `capabilities.traces`.
    pub(super) batch: bool,
    pub(super) traces: bool,
    pub(super) eval_timeout: Option<Duration>,
    pub(super) grace: Duration,
    pub(super) cap: usize,
    pub(super) state: Mutex<PoolState>,
    pub(super) cond: Condvar,
    pub(super) auto_trial: AtomicU64,
}

/// A claim on one request slot of one worker, released on drop.
struct Lease<'a> {
    pool: &'a Pool,
    slot: usize,
    worker: Arc<Worker>,
    /// Request slots claimed: 1, or the worker's whole capacity for an exclusive claim.
    weight: usize,
}

impl Drop for Lease<'_> {
    fn drop(&mut self) {
        let mut st = lock(&self.pool.state);
        let s = &mut st.slots[self.slot];
        if s.worker
            .as_ref()
            .is_some_and(|w| Arc::ptr_eq(w, &self.worker))
        {
            s.inflight = s.inflight.saturating_sub(self.weight);
        }
        drop(st);
        self.pool.cond.notify_all();
    }
}

enum Attempt<T> {
    Done(T),
    /// The worker died under this request; the reason.
    Died(String),
}

/// One request the pool sends: the method, its params, its timeout, and what it is in words
/// ("this evaluation", "a batch of 10 evaluations") for messages.
pub(super) struct Call<'a> {
    pub(super) method: &'static str,
    pub(super) params: Value,
    pub(super) timeout: Option<Duration>,
    pub(super) what: &'a str,
}

impl Pool {
    fn capacity_of(&self, init: &ExecInitializeResult) -> usize {
        init.capabilities
            .as_ref()
            .and_then(|c| c.max_concurrency)
            .unwrap_or(1)
            .clamp(1, self.cap)
    }

    /// Checks that a (re)started worker still declares the run's inputs.
    fn check_restarted(&self, init: &ExecInitializeResult) -> Result<(), String> {
        check_same_inputs(&self.problem.inputs, init.problem.as_ref())
    }

    /// Claims room on a live worker, restarting a dead one when none has room. An `exclusive`
    /// claim (a retry after a worker died) takes a whole idle worker: the request that killed
    /// the worker is among the retried ones, and sharing a worker with it again would take the
    /// innocent ones down a second time. While one waits, ordinary claims hold back so that it
    /// cannot starve.
    fn acquire(&self, exclusive: bool) -> Result<Lease<'_>, EvalError> {
        let mut st = lock(&self.state);
        if exclusive {
            st.exclusive_waiting += 1;
        }
        let (mut st, r) = self.acquire_locked(st, exclusive);
        if exclusive {
            st.exclusive_waiting -= 1;
        }
        drop(st);
        // Whoever held back for this claim may go on.
        self.cond.notify_all();
        r
    }

    fn acquire_locked<'a>(
        &'a self,
        mut st: MutexGuard<'a, PoolState>,
        exclusive: bool,
    ) -> (MutexGuard<'a, PoolState>, Result<Lease<'a>, EvalError>) {
        let shut = || Err(EvalError::Fatal("the exec worker pool is shut down".into()));
        // Each caller tries at most one start: when that fails and no worker is left to wait
        // for, it fails with the reason instead of waiting for the command to get better.
        let mut own_start_failed: Option<String> = None;
        loop {
            if st.shut_down {
                return (st, shut());
            }
            let now = Instant::now();
            let may_claim = exclusive || st.exclusive_waiting == 0;
            let best = st
                .slots
                .iter()
                .enumerate()
                .filter(|(_, s)| {
                    may_claim
                        && s.worker.as_ref().is_some_and(|w| !w.is_dead())
                        && if exclusive {
                            s.inflight == 0
                        } else {
                            s.inflight < s.capacity
                        }
                })
                .min_by_key(|(_, s)| s.inflight)
                .map(|(i, _)| i);
            if let Some(i) = best {
                let s = &mut st.slots[i];
                let weight = if exclusive { s.capacity } else { 1 };
                if let Some(w) = s.worker.clone() {
                    s.inflight += weight;
                    return (
                        st,
                        Ok(Lease {
                            pool: self,
                            slot: i,
                            worker: w,
                            weight,
                        }),
                    );
                }
            }
            let dead = |s: &Slot| s.worker.as_ref().is_none_or(|w| w.is_dead());
            let restart = st
                .slots
                .iter()
                .position(|s| !s.starting && dead(s) && s.retry_at.is_none_or(|t| now >= t));
            let restart = restart.filter(|_| own_start_failed.is_none());
            if let Some(i) = restart {
                st.slots[i].starting = true;
                st.slots[i].generation += 1;
                let generation = st.slots[i].generation;
                drop(st);
                let started = spawn_worker(&self.spec, i, generation).and_then(|(w, init)| {
                    match self.check_restarted(&init) {
                        Ok(()) => Ok((w, self.capacity_of(&init))),
                        Err(e) => {
                            w.kill(e.clone());
                            Err(format!(
                                "restarted worker {i} declares a different problem: {e}"
                            ))
                        }
                    }
                });
                st = lock(&self.state);
                st.slots[i].starting = false;
                self.cond.notify_all();
                match started {
                    Ok((w, cap)) => {
                        if st.shut_down {
                            drop(st);
                            shutdown_workers(vec![w], self.grace);
                            return (lock(&self.state), shut());
                        }
                        let s = &mut st.slots[i];
                        s.worker = Some(w);
                        s.inflight = 0;
                        s.capacity = cap;
                        s.failed_starts = 0;
                        s.retry_at = None;
                        continue;
                    }
                    Err(e) => {
                        let s = &mut st.slots[i];
                        s.failed_starts += 1;
                        s.retry_at = Some(Instant::now() + start_backoff(s.failed_starts));
                        own_start_failed = Some(format!("cannot restart worker {i}: {e}"));
                        continue;
                    }
                }
            }
            let serving = st.slots.iter().any(|s| s.starting || !dead(s));
            if !serving {
                if let Some(e) = own_start_failed {
                    return (st, Err(EvalError::Unavailable(e)));
                }
            }
            // Wake for a released slot, a finished start, or the end of a back-off.
            let next_retry = st
                .slots
                .iter()
                .filter(|s| !s.starting && dead(s))
                .filter_map(|s| s.retry_at)
                .min();
            st = match next_retry {
                Some(t) => {
                    let d = t
                        .saturating_duration_since(Instant::now())
                        .max(Duration::from_millis(1));
                    match self.cond.wait_timeout(st, d) {
                        Ok((g, _)) => g,
                        Err(p) => p.into_inner().0,
                    }
                }
                None => match self.cond.wait(st) {
                    Ok(g) => g,
                    Err(p) => p.into_inner(),
                },
            };
        }
    }

    /// One try of `call` on a worker with room (an idle one for an `exclusive` try): sends the
    /// request and waits for its reply, the timeout or the worker's death. A timeout kills the
    /// worker; its death is left to the caller to retry.
    fn attempt<T>(
        &self,
        call: &Call<'_>,
        exclusive: bool,
        decode: &dyn Fn(usize, Result<Value, RpcError>) -> T,
        failed: &dyn Fn(EvalError) -> T,
    ) -> Attempt<T> {
        let lease = match self.acquire(exclusive) {
            Ok(l) => l,
            Err(e) => return Attempt::Done(failed(e)),
        };
        let w = &lease.worker;
        let slot = lease.slot;
        match w.call(call.method, call.params.clone(), call.timeout) {
            Ok(resp) => Attempt::Done(decode(slot, resp.outcome)),
            Err(CallError::Timeout) => {
                let secs = call.timeout.map_or(0.0, |t| t.as_secs_f64());
                w.kill(format!(
                    "worker {slot} was killed: {} exceeded the {secs:.3} s timeout",
                    call.what
                ));
                Attempt::Done(failed(EvalError::Timeout(secs)))
            }
            Err(CallError::Died(reason)) => Attempt::Died(reason),
        }
    }

    /// Sends `call` to a worker and decodes the reply; when the worker dies under it, retries
    /// once on a worker claimed exclusively (docs/protocol.md "Engine-side guarantees").
    pub(super) fn call<T>(
        &self,
        call: Call<'_>,
        decode: &dyn Fn(usize, Result<Value, RpcError>) -> T,
        failed: &dyn Fn(EvalError) -> T,
    ) -> T {
        match self.attempt(&call, false, decode, failed) {
            Attempt::Done(r) => r,
            Attempt::Died(first) => match self.attempt(&call, true, decode, failed) {
                Attempt::Done(r) => r,
                Attempt::Died(second) => failed(EvalError::Failed(format!(
                    "the worker died or misbehaved on {} twice (it was retried once on a fresh \
                     worker); first: {first}; then: {second}",
                    call.what
                ))),
            },
        }
    }

    pub(super) fn shutdown(&self) {
        let workers: Vec<Arc<Worker>> = {
            let mut st = lock(&self.state);
            if st.shut_down {
                return;
            }
            st.shut_down = true;
            st.slots
                .iter_mut()
                .filter_map(|s| s.worker.take())
                .collect()
        };
        self.cond.notify_all();
        shutdown_workers(workers, self.grace);
    }

    pub(super) fn pids(&self) -> Vec<Option<u32>> {
        let st = lock(&self.state);
        st.slots
            .iter()
            .map(|s| {
                s.worker
                    .as_ref()
                    .filter(|w| !w.is_dead())
                    .map(|w| w.pid as u32)
            })
            .collect()
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// `shutdown`, close stdin, grace; SIGTERM to the group, grace; SIGKILL. All workers at once.
pub(super) fn shutdown_workers(workers: Vec<Arc<Worker>>, grace: Duration) {
    let (live, dead): (Vec<Arc<Worker>>, Vec<Arc<Worker>>) =
        workers.into_iter().partition(|w| !w.is_dead());
    let deadline = Instant::now() + grace;
    for w in &live {
        w.stopping.store(true, Ordering::Release);
    }
    let waits: Vec<_> = live
        .iter()
        .map(|w| {
            w.send(
                protocol::method::SHUTDOWN,
                Value::Object(Default::default()),
            )
            .ok()
        })
        .collect();
    for rx in waits.into_iter().flatten() {
        let left = deadline.saturating_duration_since(Instant::now());
        let _ = rx.1.recv_timeout(left);
    }
    for w in &live {
        w.close_stdin();
    }
    let deadline = Instant::now() + grace;
    let mut stubborn = Vec::new();
    for w in &live {
        if !w.wait_reaped(deadline.saturating_duration_since(Instant::now())) {
            stubborn.push(w.clone());
        }
    }
    for w in &stubborn {
        w.signal_group(libc::SIGTERM);
    }
    let deadline = Instant::now() + grace.min(Duration::from_millis(500));
    for w in &stubborn {
        if !w.wait_reaped(deadline.saturating_duration_since(Instant::now())) {
            w.kill("worker killed at shutdown".into());
            w.wait_reaped(Duration::from_secs(2));
        }
    }
    // Workers already killed (a timeout, a bad line) are being reaped by their readers; wait
    // for that too, so that no process outlives the pool.
    for w in &dead {
        w.wait_reaped(Duration::from_secs(2));
    }
}
