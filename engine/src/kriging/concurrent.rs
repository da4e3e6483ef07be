//! ψ at two points at once, on two threads, for the theta search of a single large fit.
//!
//! A theta search is a chain of about fifty Cholesky factorisations, each too small (n of a
//! few hundred) to split across cores profitably. boxmin, however, often knows the next two
//! points it may need: the up and down steps of an explore, a pattern move and the move after
//! it ([`super::boxmin::Objective::pair`]). [`PairedPsi`] evaluates the second of them on a
//! helper thread with its own [`Likelihood`] workspace while the calling thread evaluates the
//! first. The search path is unchanged (boxmin drops what it does not need), so the result is
//! DACE's, only sooner: at n = 150 the 57 evaluations take 32 evaluation times, and `bench
//! kriging` measures the fit at about 65% of the sequential time (where both cores are free).
//!
//! The hand-over is a spin-then-park handshake on one atomic: the helper spins a short while
//! for the next request before it sleeps, because a futex wake-up costs a sizeable fraction of
//! one evaluation (tens of µs on a virtual machine). On a busy machine the helper may wait for
//! a core, or lose it in the middle of an evaluation; the caller never waits long for it: if
//! the helper has not picked the second point up by the time the caller has finished the
//! first, the caller takes it back, and if the helper has picked it up but is not done a
//! quarter of an evaluation later, the caller evaluates it too and drops the helper's value
//! when it comes (pairs are evaluated on the caller alone until then). A loaded machine thus
//! costs about the sequential time, not more. The helper lives only as long as the search.

use super::boxmin::Objective;
use super::data::TrainingSet;
use super::likelihood::Likelihood;
use super::spec::KrigingSpec;
use super::KrigingError;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::Mutex;
use std::thread::Thread;

const IDLE: u32 = 0;
/// A point waits in the slot; whoever moves the state on first (helper: to BUSY, caller: back
/// to IDLE) evaluates it.
const REQUEST: u32 = 1;
const BUSY: u32 = 2;
const DONE: u32 = 3;
const QUIT: u32 = 4;
/// Spin iterations before a waiting helper parks (some 20 µs: long enough to catch the next
/// request of a search in progress, short enough not to hold a core the machine needs).
const SPINS: u32 = 4_000;
/// How long the caller waits for a busy helper, as a fraction of its own evaluation's time.
const PATIENCE: f64 = 0.25;

/// The state shared by the caller and the helper.
struct Link {
    state: AtomicU32,
    /// The point to evaluate, then its value.
    slot: Mutex<(Vec<f64>, Result<f64, KrigingError>)>,
}

impl Link {
    /// Waits until `state` is one of `wanted`; returns it.
    fn wait_for(&self, wanted: &[u32]) -> u32 {
        let mut spins = 0;
        loop {
            let s = self.state.load(Ordering::Acquire);
            if wanted.contains(&s) {
                return s;
            }
            if spins < SPINS {
                spins += 1;
                std::hint::spin_loop();
            } else {
                // `unpark` before `park` is not lost: the token makes `park` return at once.
                std::thread::park_timeout(std::time::Duration::from_millis(1));
            }
        }
    }
}

/// An [`Objective`] over ψ that evaluates pairs on two threads. Fatal errors (a badly
/// conditioned F) are kept in `fatal` and turn the value into `+inf`, as in the sequential path.
pub struct PairedPsi<'a, 'd> {
    lik: &'a mut Likelihood<'d>,
    fatal: &'a mut Option<KrigingError>,
    link: &'a Link,
    helper: &'a Thread,
}

impl PairedPsi<'_, '_> {
    fn keep(&mut self, r: Result<f64, KrigingError>) -> f64 {
        r.unwrap_or_else(|e| {
            self.fatal.get_or_insert(e);
            f64::INFINITY
        })
    }
}

impl Objective for PairedPsi<'_, '_> {
    fn value(&mut self, t: &[f64]) -> f64 {
        let r = self.lik.psi(t);
        self.keep(r)
    }

    fn concurrent(&self) -> bool {
        true
    }

    fn pair(&mut self, a: &[f64], b: &[f64]) -> (f64, f64) {
        let link = self.link;
        match link.state.load(Ordering::Acquire) {
            // The value of a point given up on earlier: drop it.
            DONE => link.state.store(IDLE, Ordering::Release),
            // The helper is still on a point given up on: do without it this time.
            BUSY => return (self.value(a), self.value(b)),
            _ => {}
        }
        {
            let mut slot = link.slot.lock().unwrap_or_else(|e| e.into_inner());
            slot.0.clear();
            slot.0.extend_from_slice(b);
        }
        link.state.store(REQUEST, Ordering::Release);
        self.helper.unpark();
        let started = std::time::Instant::now();
        let va = self.value(a);
        let own_time = started.elapsed();
        let taken_back = link
            .state
            .compare_exchange(REQUEST, IDLE, Ordering::AcqRel, Ordering::Acquire)
            .is_ok();
        if taken_back {
            return (va, self.value(b));
        }
        // The helper has it: wait a little, then give up on it.
        let deadline = std::time::Instant::now() + own_time.mul_f64(PATIENCE);
        while link.state.load(Ordering::Acquire) != DONE {
            if std::time::Instant::now() > deadline {
                return (va, self.value(b));
            }
            std::hint::spin_loop();
        }
        let rb = {
            let mut slot = link.slot.lock().unwrap_or_else(|e| e.into_inner());
            std::mem::replace(&mut slot.1, Ok(f64::INFINITY))
        };
        link.state.store(IDLE, Ordering::Release);
        (va, self.keep(rb))
    }
}

/// Runs `search` with a [`PairedPsi`] on `lik` and a helper thread holding a second workspace
/// for the same data (built from the same data and spec as `lik`, so it cannot fail where `lik`
/// did not; if it did, its error would come back as the fatal error of the search).
pub fn with_paired_psi<R>(
    data: &TrainingSet,
    spec: &KrigingSpec,
    lik: &mut Likelihood<'_>,
    fatal: &mut Option<KrigingError>,
    search: impl FnOnce(&mut dyn Objective) -> R,
) -> R {
    let link = Link {
        state: AtomicU32::new(IDLE),
        slot: Mutex::new((Vec::new(), Ok(f64::INFINITY))),
    };
    std::thread::scope(|scope| {
        let link = &link;
        let handle = scope.spawn(move || {
            // The second workspace is built on the helper so the caller starts at once.
            let mut second = Likelihood::new(data, spec);
            loop {
                if link.wait_for(&[REQUEST, QUIT]) == QUIT {
                    return;
                }
                let claimed = link
                    .state
                    .compare_exchange(REQUEST, BUSY, Ordering::AcqRel, Ordering::Acquire)
                    .is_ok();
                if !claimed {
                    continue; // the caller took it back
                }
                let mut slot = link.slot.lock().unwrap_or_else(|e| e.into_inner());
                let value = match second.as_mut() {
                    Ok(l) => l.psi(&slot.0),
                    Err(e) => Err(e.clone()),
                };
                slot.1 = value;
                drop(slot);
                // Not a plain store: the caller may have said QUIT meanwhile.
                if link
                    .state
                    .compare_exchange(BUSY, DONE, Ordering::AcqRel, Ordering::Acquire)
                    .is_err()
                {
                    return;
                }
            }
        });
        let helper = handle.thread().clone();
        // Even if the search unwinds, the helper must hear QUIT, or the scope would wait for it
        // forever.
        let _quit = QuitOnDrop {
            link,
            helper: helper.clone(),
        };
        let mut objective = PairedPsi {
            lik,
            fatal,
            link,
            helper: &helper,
        };
        search(&mut objective)
    })
}

/// Tells the helper to stop when dropped.
struct QuitOnDrop<'l> {
    link: &'l Link,
    helper: Thread,
}

impl Drop for QuitOnDrop<'_> {
    fn drop(&mut self) {
        self.link.state.store(QUIT, Ordering::Release);
        self.helper.unpark();
    }
}
