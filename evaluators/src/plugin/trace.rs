//! `trace` (ABI 1.1) on a raw instance: the plugin streams the rows of one simulation into a
//! host callback, which copies them into a buffer the host owns.
//!
//! Why a callback and not "ask the size, then fill": the length of a trace is known only once
//! the simulation has run (a run that blows up ends early), so a size query needs either two
//! simulations or a plugin that caches the trace between two calls. With the sink the plugin
//! simulates once, keeps nothing, and the host holds every buffer.

use super::instance::RawInstance;
use crate::{EvalError, Trace};
use krigopt_plugin::ffi::*;
use std::ffi::c_void;
use std::panic::{catch_unwind, AssertUnwindSafe};

/// Most values a host accepts in one trace (512 MiB of doubles); past it the sink stops the
/// plugin, and the error suggests a larger `every`.
pub const MAX_TRACE_VALUES: usize = 1 << 26;

/// What the sink callback writes into, through its context pointer.
struct SinkState {
    width: usize,
    rows: Vec<f64>,
    /// Why the sink stopped the plugin, if it did.
    refused: Option<String>,
}

/// The host's `krigopt_trace_sink`: copies one row, or refuses it (wrong width, too many
/// values) and records why. Never unwinds into the plugin.
///
/// # Safety
/// `ctx` is the `SinkState` of the running `trace` call; `row` holds `n` values.
unsafe extern "C" fn host_sink(ctx: *mut c_void, row: *const f64, n: i32) -> i32 {
    catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: ctx is the &mut SinkState passed to this trace call, used by no one else
        // while the plugin runs.
        let state = unsafe { &mut *ctx.cast::<SinkState>() };
        if row.is_null() || usize::try_from(n).ok() != Some(state.width) {
            state.refused = Some(format!(
                "the plugin passed a trace row of {n} values, its description declares {}",
                state.width
            ));
            return KRIGOPT_BAD_ARGUMENT;
        }
        if state.rows.len() + state.width > MAX_TRACE_VALUES {
            state.refused = Some(format!(
                "the trace has more than {MAX_TRACE_VALUES} values; record fewer samples \
                 (a larger `every`)"
            ));
            return KRIGOPT_BAD_ARGUMENT;
        }
        // SAFETY: non-NULL and n values long for the duration of this call, per the ABI.
        state
            .rows
            .extend_from_slice(unsafe { std::slice::from_raw_parts(row, state.width) });
        KRIGOPT_OK
    }))
    .unwrap_or(KRIGOPT_FATAL)
}

impl RawInstance {
    /// One `trace` call: the declared traces of evaluating `x` with `seed`, every `every`-th
    /// sample. `Fatal` means the caller must drop this instance.
    pub(super) fn trace(&mut self, x: &[f64], seed: u64, every: usize) -> Result<Trace, EvalError> {
        let name = &self.lib.info.name;
        let Some(trace_fn) = self.lib.trace_fn.filter(|_| !self.traces.is_empty()) else {
            return Err(EvalError::Failed(format!(
                "plugin {name} records no traces (its description declares none, or it \
                 negotiated ABI 1.0)"
            )));
        };
        self.check_x(x)?;
        if every == 0 {
            return Err(EvalError::Failed(
                "trace: `every` must be at least 1".into(),
            ));
        }
        let mut state = SinkState {
            width: self.traces.len(),
            rows: Vec::new(),
            refused: None,
        };
        let mut y = vec![f64::NAN; self.n_out as usize];
        self.err[0] = 0;
        let guard = self.serial_guard();
        // SAFETY: the instance is live and used by one thread; x has n_in and y n_out values;
        // the sink and its state live until the call returns; err is valid for its length.
        let code = unsafe {
            trace_fn(
                self.ptr.as_ptr(),
                x.as_ptr(),
                self.n_in,
                seed,
                i64::try_from(every).unwrap_or(i64::MAX),
                Some(host_sink),
                (&mut state as *mut SinkState).cast(),
                state.width as i32,
                y.as_mut_ptr(),
                self.n_out,
                self.err.as_mut_ptr().cast(),
                self.err.len() as i64,
            )
        };
        drop(guard);
        if let Some(why) = state.refused {
            return Err(EvalError::Failed(format!("plugin {name}: {why}")));
        }
        if code != KRIGOPT_OK {
            return Err(self.status_error(code, &self.err));
        }
        Ok(Trace::from_rows(&self.traces, &state.rows, Some(y)))
    }
}
