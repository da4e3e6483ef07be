//! Plugin instances: the raw C instance with its status mapping, and the two ways of holding one
//! (moved with its evaluator when the plugin allows `INSTANCE_SEND`, else confined to a thread of
//! its own).

use super::error::{c_buf_message, status_name, PluginError};
use super::library::PluginLibrary;
use crate::{EvalError, Problem};
use krigopt_plugin::ffi::*;
use std::ffi::{CStr, CString};
use std::ptr::NonNull;
use std::sync::{mpsc, Arc};

/// Capacity of the error buffer passed to `create` and `evaluate`; longer messages are
/// truncated by the plugin.
pub(super) const ERR_CAP: usize = 1024;

/// One plugin instance; destroyed on drop. Not `Send` by itself: see [`SendInstance`].
pub(super) struct RawInstance {
    lib: &'static PluginLibrary,
    ptr: NonNull<KrigoptInstance>,
    n_in: i32,
    n_out: i32,
    err: Vec<u8>,
}

impl RawInstance {
    pub(super) fn create(
        lib: &'static PluginLibrary,
        config: &CStr,
        seed: u64,
        problem: &Problem,
    ) -> Result<Self, PluginError> {
        let mut err = vec![0u8; ERR_CAP];
        let mut out: *mut KrigoptInstance = std::ptr::null_mut();
        // SAFETY: config NUL-terminated, out and err valid for the call.
        let code = unsafe {
            (lib.create_fn)(
                config.as_ptr(),
                seed,
                &mut out,
                err.as_mut_ptr().cast(),
                ERR_CAP as i64,
            )
        };
        let path = lib.info.path.clone();
        if code != KRIGOPT_OK {
            if !out.is_null() {
                // A plugin that fails and still hands out an instance: destroy it rather than leak.
                // SAFETY: the plugin produced it.
                unsafe { (lib.destroy_fn)(out) };
            }
            let message = c_buf_message(&err);
            return Err(if code == KRIGOPT_BAD_ARGUMENT {
                PluginError::Config { path, message }
            } else {
                PluginError::Create {
                    path,
                    code,
                    message,
                }
            });
        }
        let ptr = NonNull::new(out).ok_or_else(|| PluginError::Create {
            path,
            code,
            message: "create returned KRIGOPT_OK but a NULL instance".into(),
        })?;
        Ok(RawInstance {
            lib,
            ptr,
            // Checked to fit in parse_description.
            n_in: problem.inputs.len() as i32,
            n_out: problem.outputs.len() as i32,
            err,
        })
    }

    /// One `evaluate` call, with the status mapped to [`EvalError`]. `Fatal` means the caller
    /// must drop this instance.
    pub(super) fn evaluate(&mut self, x: &[f64], seed: u64) -> Result<Vec<f64>, EvalError> {
        if x.len() != self.n_in as usize {
            return Err(EvalError::Failed(format!(
                "plugin {} expects {} inputs, got {}",
                self.lib.info.name,
                self.n_in,
                x.len()
            )));
        }
        let mut y = vec![f64::NAN; self.n_out as usize];
        self.err[0] = 0;
        let _guard = self
            .lib
            .serial
            .as_ref()
            .map(|m| m.lock().unwrap_or_else(|p| p.into_inner()));
        // SAFETY: the instance is live and used by one thread; x has n_in and y n_out elements;
        // err is valid for ERR_CAP bytes.
        let code = unsafe {
            (self.lib.evaluate_fn)(
                self.ptr.as_ptr(),
                x.as_ptr(),
                self.n_in,
                seed,
                y.as_mut_ptr(),
                self.n_out,
                self.err.as_mut_ptr().cast(),
                ERR_CAP as i64,
            )
        };
        drop(_guard);
        if code == KRIGOPT_OK {
            // Non-finite values pass through: whether that fails the trial is the engine's call.
            return Ok(y);
        }
        let msg = c_buf_message(&self.err);
        let msg = if msg.is_empty() {
            format!("no message ({})", status_name(code))
        } else {
            msg
        };
        let name = &self.lib.info.name;
        Err(match code {
            KRIGOPT_EVAL_FAILED => EvalError::Failed(msg),
            KRIGOPT_BAD_ARGUMENT => {
                EvalError::Failed(format!("plugin {name} rejected the arguments: {msg}"))
            }
            KRIGOPT_FATAL => EvalError::Fatal(format!("plugin {name}: {msg}")),
            other => EvalError::Fatal(format!(
                "plugin {name} returned {}, expected a KRIGOPT_* status: {msg}",
                status_name(other)
            )),
        })
    }
}

impl Drop for RawInstance {
    fn drop(&mut self) {
        // SAFETY: created by this library's create and not used after this.
        unsafe { (self.lib.destroy_fn)(self.ptr.as_ptr()) };
    }
}

/// A [`RawInstance`] of a plugin with `KRIGOPT_FLAG_INSTANCE_SEND`.
pub(super) struct SendInstance(pub(super) RawInstance);

// SAFETY: only constructed for plugins that declare INSTANCE_SEND, i.e. allow an instance to
// be moved to another thread; the owning evaluator still uses it from one thread at a time.
unsafe impl Send for SendInstance {}

enum Request {
    Evaluate { x: Vec<f64>, seed: u64 },
}

/// An instance of a plugin without `INSTANCE_SEND`, confined to its own thread.
pub(super) struct ThreadInstance {
    tx: Option<mpsc::Sender<Request>>,
    rx: mpsc::Receiver<Result<Vec<f64>, EvalError>>,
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
        let (rep_tx, rep_rx) = mpsc::channel::<Result<Vec<f64>, EvalError>>();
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
                while let Ok(Request::Evaluate { x, seed }) = req_rx.recv() {
                    let r = inst.evaluate(&x, seed);
                    let fatal = matches!(r, Err(EvalError::Fatal(_)));
                    if rep_tx.send(r).is_err() || fatal {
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

    pub(super) fn evaluate(&mut self, x: &[f64], seed: u64) -> Result<Vec<f64>, EvalError> {
        let gone = || EvalError::Fatal("the plugin instance thread is gone".into());
        let tx = self.tx.as_ref().ok_or_else(gone)?;
        tx.send(Request::Evaluate {
            x: x.to_vec(),
            seed,
        })
        .map_err(|_| gone())?;
        self.rx.recv().map_err(|_| gone())?
    }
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
    pub(super) fn evaluate(&mut self, x: &[f64], seed: u64) -> Result<Vec<f64>, EvalError> {
        match self {
            Backend::Direct(i) => i.0.evaluate(x, seed),
            Backend::Thread(t) => t.evaluate(x, seed),
        }
    }
}
