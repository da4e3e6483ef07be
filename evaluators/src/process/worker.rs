//! One worker process: spawning it in its own process group, the `initialize` handshake,
//! requests with one reply channel each, and the reader thread that dispatches responses by id,
//! notices death or garbage, and reaps the process.

use super::child::{
    describe_status, first_chars, kill_group, lock, register_group, spawn_stderr_drain,
    tail_suffix, unregister_group, wait_exited_until, StderrTail,
};
use super::config::Reporter;
use crate::protocol::{
    self, ExecInitializeResult, InitializeParams, LineReader, Request, Response, Software,
    VersionOffer, MAX_LINE_BYTES, MAX_TRACE_LINE_BYTES, METHOD_NOT_FOUND, PROTOCOL_VERSION,
};
use serde_json::Value;
use std::collections::HashMap;
use std::fs::{File, OpenOptions};
use std::io::{self, BufReader, Write};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicI64, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError, SyncSender};
use std::sync::{Arc, Condvar, Mutex};
use std::thread;
use std::time::{Duration, Instant};

/// Lines up to this size are written by the caller itself: at most a worker's
/// `max_concurrency` requests are unanswered at once, so such a line fits in the pipe unless
/// the worker stopped reading while earlier requests, whose timeouts run, are outstanding.
const INLINE_WRITE: usize = 4096;

pub(super) enum Reply {
    Response(Response),
    Died(String),
}

pub(super) enum CallError {
    Timeout,
    Died(String),
}

/// A request waiting for its reply, and the longest reply line it accepts.
struct Waiter {
    tx: SyncSender<Reply>,
    max_line: usize,
}

struct Pending {
    waiting: HashMap<i64, Waiter>,
    /// Set once, with the reason, when the worker is found dead or killed.
    dead: Option<String>,
}

pub(super) struct Worker {
    pub(super) slot: usize,
    pub(super) pid: i32,
    stdin: Mutex<Option<ChildStdin>>,
    pending: Mutex<Pending>,
    next_id: AtomicI64,
    dead: AtomicBool,
    /// Set when the engine stops the worker on purpose: its exit is then no news.
    pub(super) stopping: AtomicBool,
    pub(super) tail: Arc<StderrTail>,
    /// Set by the reader thread once the process is reaped and its reason recorded.
    reaped: Mutex<bool>,
    /// Set, under this lock, when the leader is reaped: from then on the group id is not ours.
    group_gone: Mutex<bool>,
    reaped_cv: Condvar,
}

impl Worker {
    pub(super) fn is_dead(&self) -> bool {
        self.dead.load(Ordering::Acquire)
    }

    /// Marks the worker dead (first reason wins) and fails every waiting request with it.
    fn mark_dead(&self, reason: String) {
        let mut p = lock(&self.pending);
        if p.dead.is_some() {
            return;
        }
        self.dead.store(true, Ordering::Release);
        for (_, w) in p.waiting.drain() {
            let _ = w.tx.try_send(Reply::Died(reason.clone()));
        }
        p.dead = Some(reason);
    }

    /// Marks the worker dead and kills its process group; the reader thread then reaps it.
    pub(super) fn kill(&self, reason: String) {
        self.mark_dead(reason);
        self.signal_group(libc::SIGKILL);
    }

    /// Signals the worker's process group unless the leader was already reaped (then the id
    /// may belong to someone else). The reader holds the same lock while it reaps.
    pub(super) fn signal_group(&self, sig: libc::c_int) {
        let reaped = lock(&self.group_gone);
        if !*reaped {
            kill_group(self.pid, sig);
        }
    }

    pub(super) fn wait_reaped(&self, timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout;
        let mut r = lock(&self.reaped);
        while !*r {
            let now = Instant::now();
            if now >= deadline {
                return false;
            }
            match self.reaped_cv.wait_timeout(r, deadline - now) {
                Ok((g, _)) => r = g,
                Err(p) => r = p.into_inner().0,
            }
        }
        true
    }

    /// Sends a request; returns the id and the channel its reply arrives on. Replies are
    /// limited to [`MAX_LINE_BYTES`] except those to `trace` ([`MAX_TRACE_LINE_BYTES`]).
    pub(super) fn send(
        self: &Arc<Self>,
        method: &str,
        params: Value,
    ) -> Result<(i64, mpsc::Receiver<Reply>), String> {
        let id = self.next_id.fetch_add(1, Ordering::Relaxed);
        let (tx, rx) = mpsc::sync_channel(1);
        {
            let mut p = lock(&self.pending);
            if let Some(reason) = &p.dead {
                return Err(reason.clone());
            }
            let max_line = if method == protocol::method::TRACE {
                MAX_TRACE_LINE_BYTES
            } else {
                MAX_LINE_BYTES
            };
            p.waiting.insert(id, Waiter { tx, max_line });
        }
        let line = Request::new(id, method, params).to_line();
        if line.len() <= INLINE_WRITE {
            self.write_line(&line);
        } else {
            // A long line can fill the pipe of a worker that has stopped reading; written from
            // a helper thread it cannot hold up the caller's timeout (the kill that follows a
            // timeout breaks the pipe and ends the helper).
            let w = self.clone();
            let spawned = thread::Builder::new()
                .name(format!("exec-{}-writer", self.slot))
                .spawn(move || w.write_line(&line));
            if let Err(e) = spawned {
                self.kill(format!(
                    "worker {}: cannot start a writer thread: {e}",
                    self.slot
                ));
            }
        }
        Ok((id, rx))
    }

    fn write_line(&self, line: &str) {
        let written = match lock(&self.stdin).as_mut() {
            Some(w) => w.write_all(line.as_bytes()).and_then(|()| w.flush()),
            None => Err(io::Error::new(
                io::ErrorKind::BrokenPipe,
                "stdin already closed",
            )),
        };
        if written.is_err() {
            // Usually the worker has already exited. Its exit status and stderr say more than
            // "broken pipe", so leave the reason to the reader, which sees EOF once the group
            // is gone.
            self.signal_group(libc::SIGKILL);
        }
    }

    pub(super) fn call(
        self: &Arc<Self>,
        method: &str,
        params: Value,
        timeout: Option<Duration>,
    ) -> Result<Response, CallError> {
        let (_, rx) = self.send(method, params).map_err(CallError::Died)?;
        let got = match timeout {
            Some(t) => rx.recv_timeout(t),
            None => rx.recv().map_err(|_| RecvTimeoutError::Disconnected),
        };
        match got {
            Ok(Reply::Response(r)) => Ok(r),
            Ok(Reply::Died(reason)) => Err(CallError::Died(reason)),
            // The entry stays registered: every caller kills the worker on a timeout, which
            // drains it. Removing it first would let a response racing the kill look like a
            // reply to nothing, i.e. a protocol violation.
            Err(RecvTimeoutError::Timeout) => Err(CallError::Timeout),
            Err(RecvTimeoutError::Disconnected) => {
                Err(CallError::Died(format!("worker {} went away", self.slot)))
            }
        }
    }

    /// Closes stdin, which a well-behaved worker reads as "exit now".
    pub(super) fn close_stdin(&self) {
        lock(&self.stdin).take();
    }
}

pub(super) struct SpawnSpec {
    pub(super) command: String,
    pub(super) options: Value,
    pub(super) init_timeout: Duration,
    pub(super) log_dir: Option<PathBuf>,
    pub(super) working_dir: Option<PathBuf>,
    pub(super) reporter: Reporter,
}

fn open_log(dir: &Path, slot: usize, pid: u32, generation: u64) -> Option<File> {
    let path = dir.join(format!("worker-{slot}.stderr.log"));
    let mut f = OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .ok()?;
    let _ = writeln!(
        f,
        "--- krigopt: worker {slot} start #{generation}, pid {pid} ---"
    );
    Some(f)
}

/// Starts worker `slot` and performs the `initialize` handshake.
pub(super) fn spawn_worker(
    spec: &SpawnSpec,
    slot: usize,
    generation: u64,
) -> Result<(Arc<Worker>, ExecInitializeResult), String> {
    let mut cmd = Command::new("sh");
    cmd.arg("-c")
        .arg(&spec.command)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .env("KRIGOPT_WORKER_ID", slot.to_string())
        .process_group(0);
    if let Some(d) = &spec.working_dir {
        cmd.current_dir(d);
    }
    let mut child = cmd
        .spawn()
        .map_err(|e| format!("cannot run `sh -c {:?}`: {e}", spec.command))?;
    let pid = child.id() as i32;
    register_group(pid);
    let (stdin, stdout, stderr) =
        match (child.stdin.take(), child.stdout.take(), child.stderr.take()) {
            (Some(a), Some(b), Some(c)) => (a, b, c),
            _ => {
                kill_group(pid, libc::SIGKILL);
                let _ = child.wait();
                unregister_group(pid);
                return Err("the worker's pipes could not be set up".into());
            }
        };
    let log = spec
        .log_dir
        .as_deref()
        .and_then(|d| open_log(d, slot, child.id(), generation));
    let tail = StderrTail::new();
    let worker = Arc::new(Worker {
        slot,
        pid,
        stdin: Mutex::new(Some(stdin)),
        pending: Mutex::new(Pending {
            waiting: HashMap::new(),
            dead: None,
        }),
        next_id: AtomicI64::new(1),
        dead: AtomicBool::new(false),
        stopping: AtomicBool::new(false),
        tail: tail.clone(),
        reaped: Mutex::new(false),
        group_gone: Mutex::new(false),
        reaped_cv: Condvar::new(),
    });
    let started =
        spawn_stderr_drain(stderr, log, tail, format!("exec-{slot}-stderr")).and_then(|()| {
            let w = worker.clone();
            let reporter = spec.reporter.clone();
            thread::Builder::new()
                .name(format!("exec-{slot}-reader"))
                .spawn(move || {
                    reader_loop(
                        w,
                        child,
                        BufReader::with_capacity(64 * 1024, stdout),
                        reporter,
                    )
                })
                .map(|_| ())
        });
    if let Err(e) = started {
        // The child was moved into the failed spawn closure and dropped; kill the group so it
        // does not linger (it becomes a zombie reaped at our exit, a rare resource failure).
        kill_group(pid, libc::SIGKILL);
        return Err(format!("cannot start the worker's threads: {e}"));
    }

    let params = InitializeParams {
        protocol: Some(VersionOffer {
            versions: protocol::SUPPORTED_VERSIONS.to_vec(),
        }),
        engine: Some(Software::krigopt()),
        client: None,
        options: if spec.options.is_null() {
            Value::Object(Default::default())
        } else {
            spec.options.clone()
        },
    };
    let params = serde_json::to_value(&params).unwrap_or(Value::Null);
    let fail = |msg: String| {
        worker.kill(msg.clone());
        worker.wait_reaped(Duration::from_secs(2));
        Err(msg)
    };
    let init = match worker.call(
        protocol::method::INITIALIZE,
        params,
        Some(spec.init_timeout),
    ) {
        Ok(resp) => match resp.outcome {
            Ok(v) => match protocol::decode_at_path::<ExecInitializeResult>(&v) {
                Ok(r) => r,
                Err(e) => return fail(format!("worker {slot}: malformed initialize result: {e}")),
            },
            // A worker with nothing to declare may not implement initialize at all.
            Err(e) if e.code == METHOD_NOT_FOUND => ExecInitializeResult::default(),
            Err(e) => return fail(format!("worker {slot} rejected initialize: {e}")),
        },
        Err(CallError::Timeout) => {
            return fail(format!(
                "worker {slot} did not answer initialize within {:.1} s (does it flush stdout \
                 after every line?){}",
                spec.init_timeout.as_secs_f64(),
                tail_suffix(&worker.tail)
            ))
        }
        Err(CallError::Died(reason)) => {
            worker.wait_reaped(Duration::from_secs(2));
            return Err(format!("worker {slot} died during initialize: {reason}"));
        }
    };
    if let Some(p) = &init.protocol {
        if p.version != PROTOCOL_VERSION {
            return fail(format!(
                "worker {slot} chose protocol version {}, this engine speaks {PROTOCOL_VERSION}",
                p.version
            ));
        }
    }
    Ok((worker, init))
}

/// Reads the worker's stdout, dispatching responses by id; on EOF or a bad line, marks the
/// worker dead, kills its group and reaps it.
fn reader_loop(
    worker: Arc<Worker>,
    mut child: Child,
    stdout: BufReader<std::process::ChildStdout>,
    reporter: Reporter,
) {
    let slot = worker.slot;
    // The longest line any reply may be; each reply is then held to its request's own limit.
    let mut lines = LineReader::with_limit(stdout, MAX_TRACE_LINE_BYTES);
    let mut bad: Option<String> = None;
    loop {
        let line = match lines.next_line() {
            Ok(None) => break,
            Ok(Some(Ok(l))) => l,
            Ok(Some(Err(e))) => {
                bad = Some(e.to_string());
                break;
            }
            Err(e) => {
                bad = Some(format!("reading its stdout failed: {e}"));
                break;
            }
        };
        if line.len() > MAX_LINE_BYTES
            && !lock(&worker.pending)
                .waiting
                .values()
                .any(|w| line.len() <= w.max_line)
        {
            // No request in flight may get a line this long (only `trace` replies may):
            // refused unread, as the line reader refuses any line over its limit.
            bad = Some(format!(
                "line of {} bytes exceeds the limit of {MAX_LINE_BYTES} bytes",
                line.len()
            ));
            break;
        }
        let resp = match protocol::parse_response(line) {
            Ok(r) => r,
            Err(rej) => {
                bad = Some(format!(
                    "{} in {:?}",
                    rej.error.message,
                    first_chars(line, 200)
                ));
                break;
            }
        };
        let waiter = match &resp.id {
            Some(protocol::Id::Num(n)) => lock(&worker.pending).waiting.remove(n),
            _ => None,
        };
        match waiter {
            Some(w) if line.len() > w.max_line => {
                let _ = w.tx.try_send(Reply::Died(format!(
                    "worker {slot} sent a line of {} bytes, over the limit of {} bytes",
                    line.len(),
                    w.max_line
                )));
                bad = Some(format!(
                    "line of {} bytes exceeds the limit of {} bytes",
                    line.len(),
                    w.max_line
                ));
                break;
            }
            Some(w) => {
                let _ = w.tx.try_send(Reply::Response(resp));
            }
            None => {
                bad = Some(format!(
                    "response to no pending request in {:?}",
                    first_chars(line, 200)
                ));
                break;
            }
        }
    }
    let was_dead = worker.is_dead();
    if let Some(what) = &bad {
        if !was_dead {
            reporter(&format!(
                "krigopt: exec worker {slot}: invalid line, restarting the worker: {what}"
            ));
        }
        worker.kill(format!(
            "worker {slot} sent an invalid line: {what} (stdout carries only protocol lines: \
             log to stderr)"
        ));
    }
    // EOF: the worker is exiting (or closed stdout and lingers: give it a moment, then kill).
    wait_exited_until(worker.pid, Instant::now() + Duration::from_secs(1));
    // Anything the worker left behind in its group goes too, before the leader is reaped.
    let status = {
        let mut gone = lock(&worker.group_gone);
        kill_group(worker.pid, libc::SIGKILL);
        let status = child.wait();
        unregister_group(worker.pid);
        *gone = true;
        status
    };
    worker.tail.wait_done(Duration::from_millis(200));
    let how = match status {
        Ok(s) => describe_status(s),
        Err(e) => format!("could not be waited for: {e}"),
    };
    let reason = format!(
        "worker {slot} (pid {}) {how}{}",
        worker.pid,
        tail_suffix(&worker.tail)
    );
    if !worker.is_dead() && !worker.stopping.load(Ordering::Acquire) {
        reporter(&format!(
            "krigopt: exec worker {slot} died: {how}; it will be restarted"
        ));
    }
    worker.mark_dead(reason);
    *lock(&worker.reaped) = true;
    worker.reaped_cv.notify_all();
}
