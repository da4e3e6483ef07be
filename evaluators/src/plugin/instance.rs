//! The raw C instance: `create`, `evaluate` and `destroy`, with the status codes mapped to
//! [`EvalError`]. The 1.1 entries are in `batch` and `trace`; how an instance is held (moved
//! with its evaluator, or confined to a thread) is in `backend`.

use super::error::{c_buf_message, status_name, PluginError};
use super::library::PluginLibrary;
use crate::{EvalError, Problem, TraceSpec};
use krigopt_plugin::ffi::*;
use std::ffi::CStr;
use std::ptr::NonNull;
use std::sync::{Arc, MutexGuard};

/// Capacity of the error buffer passed to `create` and `evaluate`; longer messages are
/// truncated by the plugin.
pub(super) const ERR_CAP: usize = 1024;

/// One plugin instance; destroyed on drop. Not `Send` by itself: see [`SendInstance`].
pub(super) struct RawInstance {
    pub(super) lib: &'static PluginLibrary,
    pub(super) ptr: NonNull<KrigoptInstance>,
    pub(super) n_in: i32,
    pub(super) n_out: i32,
    /// The declared traces (empty at a negotiated minor 0).
    pub(super) traces: Arc<[TraceSpec]>,
    pub(super) err: Vec<u8>,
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
            traces: problem.traces.clone().into(),
            err,
        })
    }

    /// The library-wide lock of a plugin without `INSTANCES_PARALLEL`, held around each call.
    pub(super) fn serial_guard(&self) -> Option<MutexGuard<'static, ()>> {
        self.lib
            .serial
            .as_ref()
            .map(|m| m.lock().unwrap_or_else(|p| p.into_inner()))
    }

    /// Why `x` cannot be passed to the plugin, if it has the wrong length.
    pub(super) fn check_x(&self, x: &[f64]) -> Result<(), EvalError> {
        if x.len() != self.n_in as usize {
            return Err(EvalError::Failed(format!(
                "plugin {} expects {} inputs, got {}",
                self.lib.info.name,
                self.n_in,
                x.len()
            )));
        }
        Ok(())
    }

    /// One `evaluate` call, with the status mapped to [`EvalError`]. `Fatal` means the caller
    /// must drop this instance.
    pub(super) fn evaluate(&mut self, x: &[f64], seed: u64) -> Result<Vec<f64>, EvalError> {
        self.check_x(x)?;
        let mut y = vec![f64::NAN; self.n_out as usize];
        self.err[0] = 0;
        let _guard = self.serial_guard();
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
        Err(self.status_error(code, &self.err))
    }

    /// The [`EvalError`] of a status other than `KRIGOPT_OK`, with the message the plugin
    /// wrote into `err`. `Fatal` (also for a code that is no `KRIGOPT_*` status) means the
    /// caller must drop this instance.
    pub(super) fn status_error(&self, code: i32, err: &[u8]) -> EvalError {
        let msg = c_buf_message(err);
        let msg = if msg.is_empty() {
            format!("no message ({})", status_name(code))
        } else {
            msg
        };
        let name = &self.lib.info.name;
        match code {
            KRIGOPT_EVAL_FAILED => EvalError::Failed(msg),
            KRIGOPT_BAD_ARGUMENT => {
                EvalError::Failed(format!("plugin {name} rejected the arguments: {msg}"))
            }
            KRIGOPT_FATAL => EvalError::Fatal(format!("plugin {name}: {msg}")),
            other => EvalError::Fatal(format!(
                "plugin {name} returned {}, expected a KRIGOPT_* status: {msg}",
                status_name(other)
            )),
        }
    }
}

impl Drop for RawInstance {
    fn drop(&mut self) {
        // SAFETY: created by this library's create and not used after this.
        unsafe { (self.lib.destroy_fn)(self.ptr.as_ptr()) };
    }
}
