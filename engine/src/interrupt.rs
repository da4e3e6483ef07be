//! SIGINT and SIGTERM during `krigopt run`: the first one stops the run cleanly, a second one
//! kills the child process groups and ends the process at once.
//!
//! Why not the default (die on the spot): exec workers run in process groups of their own (so
//! that the engine alone decides when they stop), so a terminal's Ctrl-C never reaches them and
//! a killed engine would leave them running with nobody reading their output. Stopping cleanly
//! shuts them down, keeps the checkpoint and journal consistent (both are written after every
//! told trial already) and tells the user how to resume.

use std::sync::atomic::{AtomicI32, Ordering};

/// The signal received, 0 for none.
static RECEIVED: AtomicI32 = AtomicI32::new(0);

/// What a second signal writes before ending the process.
const SECOND: &[u8] = b"\nkrigopt: second signal: stopped at once, worker processes killed; every \
told result is in the run folder (krigopt run --resume DIR)\n";

extern "C" fn on_signal(signal: libc::c_int) {
    // Only async-signal-safe calls: atomics, kill(2), write(2), _exit(2).
    if RECEIVED.swap(signal, Ordering::SeqCst) != 0 {
        // The second one: the clean stop is taking too long for the user. Child process
        // groups would outlive us (a terminal's signal does not reach them), so kill them.
        krigopt_evaluators::process::kill_all_groups(libc::SIGKILL);
        // SAFETY: write and _exit are async-signal-safe; the buffer is a static.
        unsafe {
            libc::write(2, SECOND.as_ptr().cast(), SECOND.len());
            libc::_exit(128 + signal);
        }
    }
}

/// Routes SIGINT and SIGTERM to [`received`]; a second one kills the child process groups and
/// ends the process at once.
pub fn install() {
    for signal in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: a zeroed sigaction is valid (empty mask, no flags); the handler makes only
        // async-signal-safe calls.
        unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
            action.sa_flags = libc::SA_RESTART;
            libc::sigemptyset(&mut action.sa_mask);
            libc::sigaction(signal, &action, std::ptr::null_mut());
        }
    }
}

/// The signal that asked the run to stop, if any.
pub fn received() -> Option<i32> {
    match RECEIVED.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}

/// `SIGINT`, `SIGTERM` or the number.
pub fn name(signal: i32) -> String {
    match signal {
        libc::SIGINT => "SIGINT".into(),
        libc::SIGTERM => "SIGTERM".into(),
        s => format!("signal {s}"),
    }
}
