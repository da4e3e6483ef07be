//! Child-process plumbing shared by the exec workers and `oneshot`: the registry of live
//! process groups (for the signal handler), exit polling without reaping, and the stderr drain
//! with its tail of last lines for error messages.

use std::collections::VecDeque;
use std::fs::File;
use std::io::{self, Read, Write};
use std::process::ChildStderr;
use std::sync::atomic::{AtomicI32, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread;
use std::time::{Duration, Instant};

/// The process groups of live children (exec workers, one-shot runs). The engine's second
/// Ctrl-C ends the process from inside a signal handler, where only async-signal-safe calls are
/// allowed: hence a fixed array of atomics, and [`kill_all_groups`] uses nothing but kill(2).
static GROUPS: [AtomicI32; 256] = [const { AtomicI32::new(0) }; 256];

/// Records a child's process group (its leader's pid); a full table only loses the record.
pub(crate) fn register_group(pgid: i32) {
    for slot in &GROUPS {
        if slot
            .compare_exchange(0, pgid, Ordering::SeqCst, Ordering::SeqCst)
            .is_ok()
        {
            return;
        }
    }
}

/// Forgets a group once its leader is reaped (its id may be reused after that).
pub(crate) fn unregister_group(pgid: i32) {
    for slot in &GROUPS {
        let _ = slot.compare_exchange(pgid, 0, Ordering::SeqCst, Ordering::SeqCst);
    }
}

/// Sends `sig` to every recorded child process group. Async-signal-safe (atomic loads and
/// kill(2)), for a signal handler that is about to end the process.
pub fn kill_all_groups(sig: libc::c_int) {
    for slot in &GROUPS {
        kill_group(slot.load(Ordering::SeqCst), sig);
    }
}

/// Sends `sig` to every process of the group `pgid` (a no-op for an invalid id).
pub(crate) fn kill_group(pgid: i32, sig: libc::c_int) {
    if pgid > 1 {
        // SAFETY: kill(2) takes plain integers and has no memory-safety preconditions.
        unsafe {
            libc::kill(-pgid, sig);
        }
    }
}

/// Whether the child `pid` has exited, without reaping it (WNOWAIT), so that its group can
/// still be signalled safely afterwards. A pid that is no longer our child counts as exited.
pub(crate) fn has_exited(pid: i32) -> bool {
    // SAFETY: siginfo_t is plain data for which all-zero is valid; waitid only writes into it.
    unsafe {
        let mut info: libc::siginfo_t = std::mem::zeroed();
        let r = libc::waitid(
            libc::P_PID,
            pid as libc::id_t,
            &mut info,
            libc::WEXITED | libc::WNOHANG | libc::WNOWAIT,
        );
        r != 0 || info.si_pid() != 0
    }
}

/// Polls [`has_exited`] until `deadline`, sleeping a little longer each round so that a quick
/// exit is seen within microseconds and a slow one costs few wake-ups.
pub(crate) fn wait_exited_until(pid: i32, deadline: Instant) -> bool {
    let mut nap = Duration::from_micros(50);
    loop {
        if has_exited(pid) {
            return true;
        }
        let now = Instant::now();
        if now >= deadline {
            return false;
        }
        thread::sleep(nap.min(deadline - now));
        nap = (nap * 2).min(Duration::from_millis(10));
    }
}

/// A human description of an exit status ("exited with status 3", "killed by signal 9").
pub(crate) fn describe_status(status: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exited with status {c}"),
        (None, Some(s)) => format!("killed by signal {s}"),
        _ => format!("ended ({status})"),
    }
}

/// The last lines a child wrote to stderr, kept for error messages while the full stream goes
/// to a log file.
pub(crate) struct StderrTail {
    lines: Mutex<VecDeque<String>>,
    done: Mutex<bool>,
    done_cv: Condvar,
}

const TAIL_LINES: usize = 20;
const TAIL_LINE_CHARS: usize = 300;

impl StderrTail {
    pub(crate) fn new() -> Arc<Self> {
        Arc::new(StderrTail {
            lines: Mutex::new(VecDeque::new()),
            done: Mutex::new(false),
            done_cv: Condvar::new(),
        })
    }

    fn push(&self, raw: &[u8]) {
        let text = String::from_utf8_lossy(raw);
        let text = text.trim_end_matches('\r');
        let mut line: String = text.chars().take(TAIL_LINE_CHARS).collect();
        if text.chars().count() > TAIL_LINE_CHARS {
            line.push('…');
        }
        let mut g = lock(&self.lines);
        if g.len() == TAIL_LINES {
            g.pop_front();
        }
        g.push_back(line);
    }

    /// Waits (bounded) for the stream to end, so a dying child's last words are included.
    pub(crate) fn wait_done(&self, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        let mut done = lock(&self.done);
        while !*done {
            let now = Instant::now();
            if now >= deadline {
                return;
            }
            match self.done_cv.wait_timeout(done, deadline - now) {
                Ok((g, _)) => done = g,
                Err(p) => done = p.into_inner().0,
            }
        }
    }

    /// The last `n` non-empty lines joined by newlines (empty if none).
    pub(crate) fn last(&self, n: usize) -> String {
        let g = lock(&self.lines);
        let lines: Vec<&str> = g
            .iter()
            .map(String::as_str)
            .filter(|l| !l.trim().is_empty())
            .collect();
        lines[lines.len().saturating_sub(n)..].join("\n")
    }
}

/// Formats a stderr tail for appending to an error message.
pub(crate) fn tail_suffix(tail: &StderrTail) -> String {
    let t = tail.last(5);
    if t.is_empty() {
        String::new()
    } else {
        format!("; last stderr lines:\n{t}")
    }
}

/// Drains `stderr` on its own thread into `log` (if any) and the tail.
pub(crate) fn spawn_stderr_drain(
    mut stderr: ChildStderr,
    mut log: Option<File>,
    tail: Arc<StderrTail>,
    name: String,
) -> io::Result<()> {
    thread::Builder::new().name(name).spawn(move || {
        let mut buf = vec![0u8; 16 * 1024];
        let mut partial: Vec<u8> = Vec::new();
        loop {
            let n = match stderr.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => n,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(_) => break,
            };
            let chunk = &buf[..n];
            if let Some(f) = log.as_mut() {
                // A full disk must not stall the child: drop the log, keep draining.
                if f.write_all(chunk).is_err() {
                    log = None;
                }
            }
            let mut rest = chunk;
            while let Some(p) = rest.iter().position(|&b| b == b'\n') {
                partial.extend_from_slice(&rest[..p]);
                tail.push(&partial);
                partial.clear();
                rest = &rest[p + 1..];
            }
            if partial.len() < 4096 {
                partial.extend_from_slice(&rest[..rest.len().min(4096 - partial.len())]);
            }
        }
        if !partial.is_empty() {
            tail.push(&partial);
        }
        *lock(&tail.done) = true;
        tail.done_cv.notify_all();
    })?;
    Ok(())
}

/// Locks a mutex, ignoring poisoning: every structure guarded here stays consistent across a
/// panic in another thread (plain maps and counters), and a host must keep running.
pub(crate) fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

pub(crate) fn first_chars(s: &str, n: usize) -> String {
    let mut out: String = s.chars().take(n).collect();
    if s.chars().nth(n).is_some() {
        out.push('…');
    }
    out
}
