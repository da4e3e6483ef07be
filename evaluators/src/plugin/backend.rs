//! How an instance is held: moved with its evaluator when the plugin allows `INSTANCE_SEND`
//! ([`SendInstance`]), else confined to a thread of its own that creates, calls and destroys it,
//! with every call forwarded over a channel ([`ThreadInstance`]).

use super::batch::BatchOutcome;
use super::error::PluginError;
use super::instance::RawInstance;
use super::library::PluginLibrary;
use crate::{EvalError, Problem, Trace};
use krigopt_plugin::ffi::*;
use std::ffi::CString;
use std::sync::{mpsc, Arc};

/// A [`RawInstance`] of a plugin with `KRIGOPT_FLAG_INSTANCE_SEND`.
pub(super) struct SendInstance(pub(super) RawInstance);

// SAFETY: only constructed for plugins that declare INSTANCE_SEND, i.e. allow an instance to
// be moved to another thread; the owning evaluator still uses it from one thread at a time.
unsafe impl Send for SendInstance {}

enum Request {
    Evaluate {
        x: Vec<f64>,
        seed: u64,
    },
    Batch {
        jobs: Vec<(Vec<f64>, u64)>,
    },
    Trace {
        x: Vec<f64>,
        seed: u64,
        every: usize,
    },
}

enum Reply {
    Evaluate(Result<Vec<f64>, EvalError>),
    Batch(BatchOutcome),
    Trace(Result<Trace, EvalError>),
}

impl Request {
    /// Runs the request on the instance; also says whether the instance is now unusable.
    fn run(self, inst: &mut RawInstance) -> (Reply, bool) {
        match self {
            Request::Evaluate { x, seed } => {
                let r = inst.evaluate(&x, seed);
                let fatal = matches!(r, Err(EvalError::Fatal(_)));
                (Reply::Evaluate(r), fatal)
            }
            Request::Batch { jobs } => {
                let out = inst.evaluate_batch(&jobs);
                let lost = out.instance_lost;
                (Reply::Batch(out), lost)
            }
            Request::Trace { x, seed, every } => {
                let r = inst.trace(&x, seed, every);
                let fatal = matches!(r, Err(EvalError::Fatal(_)));
                (Reply::Trace(r), fatal)
            }
        }
    }
}

/// An instance of a plugin without `INSTANCE_SEND`, confined to its own thread.
pub(super) struct ThreadInstance {
    tx: Option<mpsc::Sender<Request>>,
    rx: mpsc::Receiver<Reply>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl ThreadInstance {
    pub(super) fn spawn(
        lib: &'static PluginLibrary,
        config: Arc<CString>,
        seed: u64,
        problem: Arc<Problem>,
    ) -> Result<Self, PluginError> {
        let (req_tx, req_rx) = mpsc::channel::<Request>();
        let (rep_tx, rep_rx) = mpsc::channel::<Reply>();
        let (created_tx, created_rx) = mpsc::channel::<Result<(), PluginError>>();
        let thread = std::thread::Builder::new()
            .name(format!("plugin-{}", lib.info.name))
            .spawn(move || {
                let mut inst = match RawInstance::create(lib, &config, seed, &problem) {
                    Ok(i) => {
                        let _ = created_tx.send(Ok(()));
                        i
                    }
                    Err(e) => {
                        let _ = created_tx.send(Err(e));
                        return;
                    }
                };
                while let Ok(req) = req_rx.recv() {
                    let (reply, lost) = req.run(&mut inst);
                    if rep_tx.send(reply).is_err() || lost {
                        break;
                    }
                }
            })
            .map_err(|e| PluginError::Create {
                path: lib.info.path.clone(),
                code: KRIGOPT_FATAL,
                message: format!("cannot start the instance thread: {e}"),
            })?;
        let lost = || PluginError::Create {
            path: lib.info.path.clone(),
            code: KRIGOPT_FATAL,
            message: "the instance thread ended during create".into(),
        };
        created_rx.recv().map_err(|_| lost())??;
        Ok(ThreadInstance {
            tx: Some(req_tx),
            rx: rep_rx,
            thread: Some(thread),
        })
    }

    fn call(&mut self, req: Request) -> Result<Reply, EvalError> {
        let gone = || EvalError::Fatal("the plugin instance thread is gone".into());
        let tx = self.tx.as_ref().ok_or_else(gone)?;
        tx.send(req).map_err(|_| gone())?;
        self.rx.recv().map_err(|_| gone())
    }

    pub(super) fn evaluate(&mut self, x: &[f64], seed: u64) -> Result<Vec<f64>, EvalError> {
        match self.call(Request::Evaluate {
            x: x.to_vec(),
            seed,
        })? {
            Reply::Evaluate(r) => r,
            _ => Err(unexpected()),
        }
    }

    pub(super) fn evaluate_batch(&mut self, jobs: Vec<(Vec<f64>, u64)>) -> BatchOutcome {
        let n = jobs.len();
        match self.call(Request::Batch { jobs }) {
            Ok(Reply::Batch(out)) => out,
            // The thread is gone: every job goes again, singly, on a fresh instance.
            _ => BatchOutcome {
                jobs: (0..n).map(|_| super::batch::JobOutcome::Rerun).collect(),
                instance_lost: true,
            },
        }
    }

    pub(super) fn trace(&mut self, x: &[f64], seed: u64, every: usize) -> Result<Trace, EvalError> {
        match self.call(Request::Trace {
            x: x.to_vec(),
            seed,
            every,
        })? {
            Reply::Trace(r) => r,
            _ => Err(unexpected()),
        }
    }
}

/// A reply of the wrong kind: the thread protocol is request → reply of the same kind, so
/// this cannot happen; treated as a lost instance rather than a panic.
fn unexpected() -> EvalError {
    EvalError::Fatal("the plugin instance thread answered a different request".into())
}

impl Drop for ThreadInstance {
    fn drop(&mut self) {
        // Closing the channel ends the loop; the thread destroys the instance, then we join so
        // the instance is gone before the evaluator is.
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

pub(super) enum Backend {
    Direct(SendInstance),
    Thread(ThreadInstance),
}

impl Backend {
    pub(super) fn evaluate_batch(&mut self, jobs: Vec<(Vec<f64>, u64)>) -> BatchOutcome {
        match self {
            Backend::Direct(i) => i.0.evaluate_batch(&jobs),
            Backend::Thread(t) => t.evaluate_batch(jobs),
        }
    }

    pub(super) fn trace(&mut self, x: &[f64], seed: u64, every: usize) -> Result<Trace, EvalError> {
        match self {
            Backend::Direct(i) => i.0.trace(x, seed, every),
            Backend::Thread(t) => t.trace(x, seed, every),
        }
    }

    pub(super) fn evaluate(&mut self, x: &[f64], seed: u64) -> Result<Vec<f64>, EvalError> {
        match self {
            Backend::Direct(i) => i.0.evaluate(x, seed),
            Backend::Thread(t) => t.evaluate(x, seed),
        }
    }
}
