//! [`TraceSink`]: where [`Plugin::trace`](crate::Plugin::trace) puts its rows (ABI 1.1).
//!
//! Across the C boundary it wraps the host's `krigopt_trace_sink` callback; in Rust (tests, a
//! plugin's own tools) it wraps a closure. Either way the plugin streams rows during its one
//! simulation and keeps no buffer of its own.

use crate::ffi::{TraceSinkFn, KRIGOPT_BAD_ARGUMENT, KRIGOPT_OK};
use crate::plugin::EvalFailure;
use std::ffi::c_void;
use std::marker::PhantomData;

enum Target<'a> {
    C {
        sink: TraceSinkFn,
        ctx: *mut c_void,
        _borrow: PhantomData<&'a mut ()>,
    },
    Rust(&'a mut dyn FnMut(&[f64]) -> bool),
}

/// Receives the rows of one traced evaluation: one [`row`](TraceSink::row) per kept sample,
/// each with exactly [`width`](TraceSink::width) values (one per declared trace, in order).
pub struct TraceSink<'a> {
    target: Target<'a>,
    width: usize,
    rows: usize,
    /// The first non-OK answer of the host; the shim returns it from `trace`.
    stopped: Option<i32>,
}

impl<'a> TraceSink<'a> {
    /// A sink that hands each row to `f`; `f` returns `false` to stop the trace.
    pub fn new(width: usize, f: &'a mut dyn FnMut(&[f64]) -> bool) -> Self {
        TraceSink {
            target: Target::Rust(f),
            width,
            rows: 0,
            stopped: None,
        }
    }

    /// The host's C callback.
    ///
    /// # Safety
    /// `sink` must be callable with `ctx` for the lifetime `'a` (the duration of the `trace`
    /// call), as the ABI promises.
    pub(crate) unsafe fn from_c(sink: TraceSinkFn, ctx: *mut c_void, width: usize) -> Self {
        TraceSink {
            target: Target::C {
                sink,
                ctx,
                _borrow: PhantomData,
            },
            width,
            rows: 0,
            stopped: None,
        }
    }

    /// Values per row: the number of declared traces.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Rows delivered so far.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Delivers one sample. An error means the row was refused: a row of the wrong width, or
    /// the host asked to stop (then return the error from `trace` at once, with `?`).
    pub fn row(&mut self, values: &[f64]) -> Result<(), EvalFailure> {
        if let Some(code) = self.stopped {
            return Err(EvalFailure::Failed(format!(
                "the host stopped the trace (status {code})"
            )));
        }
        if values.len() != self.width {
            return Err(EvalFailure::Failed(format!(
                "trace row of {} values, the description declares {} traces",
                values.len(),
                self.width
            )));
        }
        let code = match &mut self.target {
            // SAFETY: `values` is valid for `width` reads for the call, which is all the ABI
            // gives the callback; the callback and ctx are valid per `from_c`'s contract. The
            // width fits i32: it was checked against the description when the instance was made.
            Target::C { sink, ctx, .. } => unsafe {
                sink(*ctx, values.as_ptr(), self.width as i32)
            },
            Target::Rust(f) => {
                if f(values) {
                    KRIGOPT_OK
                } else {
                    KRIGOPT_BAD_ARGUMENT
                }
            }
        };
        if code != KRIGOPT_OK {
            self.stopped = Some(code);
            return Err(EvalFailure::Failed(format!(
                "the host stopped the trace (status {code})"
            )));
        }
        self.rows += 1;
        Ok(())
    }

    /// The host's first non-OK answer, if it asked to stop.
    pub(crate) fn stopped(&self) -> Option<i32> {
        self.stopped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_checked_and_stopping_sticks() {
        let mut got: Vec<Vec<f64>> = Vec::new();
        let mut f = |r: &[f64]| {
            got.push(r.to_vec());
            got.len() < 2
        };
        let mut s = TraceSink::new(2, &mut f);
        assert!(s.row(&[1.0]).is_err(), "wrong width is refused");
        assert_eq!(s.rows(), 0);
        s.row(&[0.0, 1.0]).unwrap();
        let e = s.row(&[0.5, 2.0]).unwrap_err();
        assert!(e.message().contains("stopped"), "{e}");
        assert!(s.row(&[1.0, 3.0]).is_err(), "nothing after a stop");
        assert_eq!((s.rows(), s.stopped()), (1, Some(KRIGOPT_BAD_ARGUMENT)));
        assert_eq!(got, [vec![0.0, 1.0], vec![0.5, 2.0]]);
    }
}
