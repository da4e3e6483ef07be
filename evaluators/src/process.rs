//! `--exec "CMD"`: long-lived worker processes that speak docs/protocol.md (the worker is the
//! server, the engine the client).
//!
//! Shape: [`ExecFactory`] owns a pool of N workers; the [`ExecEvaluator`]s it hands out are
//! cheap handles onto that pool, so the engine's W run-loop threads can all call `evaluate`
//! at once and the pool keeps up to `max_concurrency` requests in flight on every worker.
//! Each worker has a reader thread that dispatches responses by id to the waiting callers
//! (one channel per request) and a thread that drains its stderr into a log file, so a chatty
//! worker never blocks on a full pipe and its stderr is never mistaken for an error.
//!
//! Failure handling (docs/protocol.md "Engine-side guarantees"):
//! - an evaluation past the timeout is [`EvalError::Timeout`]; its worker's process group is
//!   killed, and the worker is restarted when next needed;
//! - a worker that dies fails its in-flight requests; each is retried once, on an idle worker
//!   claimed exclusively (a dead one is restarted for it when no live one is idle), so that the
//!   request that killed the worker cannot take the innocent ones down a second time;
//! - a line that is not a valid response is reported with the worker id and its first 200
//!   characters, and the worker is killed and restarted (its in-flight requests retried once);
//! - a worker that fails to restart is retried with back-off (0.25 s doubling to 10 s); a
//!   trial fails ([`EvalError::Fatal`], with the start error) only when no worker is left.
//!
//! Wiring from the command line (docs/cli.md): `--exec CMD` → [`ExecConfig::new`]`(CMD)` with
//! `workers` = `--workers`, `options` = the `[evaluator]` table plus `--set`s, `inputs` = the
//! `[problem]` inputs if any, `eval_timeout` = `--eval-timeout`, `log_dir` = `OUT/workers`.
//! [`ExecFactory::start`] fails before any run with an [`ExecError`] naming the problem; the
//! engine then runs `max_parallel()` threads (the sum of the workers' `max_concurrency`), each
//! with its own [`ExecEvaluator`] from `create()`, calling [`Evaluator::evaluate_ctx`] so the
//! worker sees the real trial and replicate numbers.
//!
//! Workers run as `sh -c CMD` in their own process group so that killing the group also
//! reaches anything CMD started (a wrapper script's simulator, for instance). Only the reader
//! thread reaps a worker, and it always signals the group *before* reaping the leader: the
//! zombie leader keeps the group id reserved, so the kill cannot hit an unrelated process
//! that reused the id.

use crate::protocol::{
    self, EvaluateParams, EvaluateResult, ExecInitializeResult, InitializeParams, LineReader,
    ProblemDecl, Request, Response, Software, VersionOffer, METHOD_NOT_FOUND, PROTOCOL_VERSION,
};
use crate::{EvalContext, EvalError, Evaluator, EvaluatorFactory, Input, Problem, RunDefaults};
use serde_json::Value;
use std::collections::{HashMap, VecDeque};
use std::fmt;
use std::fs::{File, OpenOptions};
use std::io::{self, BufReader, Read, Write};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStderr, ChildStdin, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicI32, AtomicI64, AtomicU64, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError, SyncSender};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread;
use std::time::{Duration, Instant};

/// Where the host's own diagnostics go (garbage lines, deaths). Defaults to stderr.
pub type Reporter = Arc<dyn Fn(&str) + Send + Sync>;

/// How to run an `--exec` evaluator.
#[derive(Clone)]
pub struct ExecConfig {
    /// The command, run as `sh -c COMMAND`.
    pub command: String,
    /// Number of worker processes (at least 1).
    pub workers: usize,
    /// The user's evaluator configuration (`[evaluator]`), sent untouched in `initialize`.
    pub options: Value,
    /// Inputs from the user's `[problem]` table, if any. When the worker declares inputs too,
    /// both must agree.
    pub inputs: Option<Vec<Input>>,
    /// Output names from the user's configuration, if any (first = objective).
    pub outputs: Option<Vec<String>>,
    /// `--eval-timeout`: time allowed for one evaluation, from the moment it is sent.
    pub eval_timeout: Option<Duration>,
    /// Time allowed for a worker to start and answer `initialize`.
    pub init_timeout: Duration,
    /// How long a worker gets, at each step of shutdown, before the next harsher one.
    pub shutdown_grace: Duration,
    /// Folder for `worker-<i>.stderr.log` (created if missing); `None` discards stderr (the
    /// last lines are still kept for error messages).
    pub log_dir: Option<PathBuf>,
    /// Working directory of the workers (default: the engine's).
    pub working_dir: Option<PathBuf>,
    /// Upper bound on the concurrency a worker declares (e.g. 1 to force serial workers).
    pub max_concurrency: Option<usize>,
    /// Receives the host's diagnostics; `None` prints them on stderr.
    pub reporter: Option<Reporter>,
}

impl ExecConfig {
    pub fn new(command: impl Into<String>) -> Self {
        ExecConfig {
            command: command.into(),
            workers: 1,
            options: Value::Object(Default::default()),
            inputs: None,
            outputs: None,
            eval_timeout: None,
            init_timeout: Duration::from_secs(60),
            shutdown_grace: Duration::from_secs(2),
            log_dir: None,
            working_dir: None,
            max_concurrency: None,
            reporter: None,
        }
    }
}

impl fmt::Debug for ExecConfig {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ExecConfig")
            .field("command", &self.command)
            .field("workers", &self.workers)
            .field("options", &self.options)
            .field("inputs", &self.inputs)
            .field("outputs", &self.outputs)
            .field("eval_timeout", &self.eval_timeout)
            .field("init_timeout", &self.init_timeout)
            .field("shutdown_grace", &self.shutdown_grace)
            .field("log_dir", &self.log_dir)
            .field("working_dir", &self.working_dir)
            .field("max_concurrency", &self.max_concurrency)
            .finish_non_exhaustive()
    }
}

/// Why an exec evaluator could not be set up (before any run).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ExecError {
    #[error("--exec configuration: {0}")]
    Config(String),
    #[error("--exec worker failed to start: {0}")]
    Start(String),
    #[error("--exec problem: {0}")]
    Problem(String),
}

// ---------------------------------------------------------------------------------------------
// Child-process plumbing shared with `oneshot`
// ---------------------------------------------------------------------------------------------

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

fn first_chars(s: &str, n: usize) -> String {
    let mut out: String = s.chars().take(n).collect();
    if s.chars().nth(n).is_some() {
        out.push('…');
    }
    out
}

// ---------------------------------------------------------------------------------------------
// One worker process
// ---------------------------------------------------------------------------------------------

/// Lines up to this size are written by the caller itself: at most a worker's
/// `max_concurrency` requests are unanswered at once, so such a line fits in the pipe unless
/// the worker stopped reading while earlier requests, whose timeouts run, are outstanding.
const INLINE_WRITE: usize = 4096;

enum Reply {
    Response(Response),
    Died(String),
}

enum CallError {
    Timeout,
    Died(String),
}

struct Pending {
    waiting: HashMap<i64, SyncSender<Reply>>,
    /// Set once, with the reason, when the worker is found dead or killed.
    dead: Option<String>,
}

struct Worker {
    slot: usize,
    pid: i32,
    stdin: Mutex<Option<ChildStdin>>,
    pending: Mutex<Pending>,
    next_id: AtomicI64,
    dead: AtomicBool,
    /// Set when the engine stops the worker on purpose: its exit is then no news.
    stopping: AtomicBool,
    tail: Arc<StderrTail>,
    /// Set by the reader thread once the process is reaped and its reason recorded.
    reaped: Mutex<bool>,
    /// Set, under this lock, when the leader is reaped: from then on the group id is not ours.
    group_gone: Mutex<bool>,
    reaped_cv: Condvar,
}

impl Worker {
    fn is_dead(&self) -> bool {
        self.dead.load(Ordering::Acquire)
    }

    /// Marks the worker dead (first reason wins) and fails every waiting request with it.
    fn mark_dead(&self, reason: String) {
        let mut p = lock(&self.pending);
        if p.dead.is_some() {
            return;
        }
        self.dead.store(true, Ordering::Release);
        for (_, tx) in p.waiting.drain() {
            let _ = tx.try_send(Reply::Died(reason.clone()));
        }
        p.dead = Some(reason);
    }

    /// Marks the worker dead and kills its process group; the reader thread then reaps it.
    fn kill(&self, reason: String) {
        self.mark_dead(reason);
        self.signal_group(libc::SIGKILL);
    }

    /// Signals the worker's process group unless the leader was already reaped (then the id
    /// may belong to someone else). The reader holds the same lock while it reaps.
    fn signal_group(&self, sig: libc::c_int) {
        let reaped = lock(&self.group_gone);
        if !*reaped {
            kill_group(self.pid, sig);
        }
    }

    fn wait_reaped(&self, timeout: Duration) -> bool {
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

    /// Sends a request; returns the id and the channel its reply arrives on.
    fn send(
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
            p.waiting.insert(id, tx);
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

    fn call(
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
    fn close_stdin(&self) {
        lock(&self.stdin).take();
    }
}

struct SpawnSpec {
    command: String,
    options: Value,
    init_timeout: Duration,
    log_dir: Option<PathBuf>,
    working_dir: Option<PathBuf>,
    reporter: Reporter,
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
fn spawn_worker(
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
    let mut lines = LineReader::new(stdout);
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
        let tx = match &resp.id {
            Some(protocol::Id::Num(n)) => lock(&worker.pending).waiting.remove(n),
            _ => None,
        };
        match tx {
            Some(tx) => {
                let _ = tx.try_send(Reply::Response(resp));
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
        worker.kill(format!("worker {slot} sent an invalid line: {what}"));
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

// ---------------------------------------------------------------------------------------------
// Problem resolution
// ---------------------------------------------------------------------------------------------

fn names(inputs: &[Input]) -> String {
    inputs
        .iter()
        .map(|i| i.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

fn same_bound(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() <= 1e-12 * a.abs().max(b.abs())
}

fn check_inputs(inputs: &[Input], who: &str) -> Result<(), String> {
    if inputs.is_empty() {
        return Err(format!("{who} declares no inputs"));
    }
    let mut seen = std::collections::HashSet::with_capacity(inputs.len());
    for (k, i) in inputs.iter().enumerate() {
        if i.name.trim().is_empty() {
            return Err(format!("{who}: input {k} has an empty name"));
        }
        if !seen.insert(i.name.as_str()) {
            return Err(format!("{who}: input name {:?} appears twice", i.name));
        }
        if !(i.lower.is_finite() && i.upper.is_finite() && i.lower < i.upper) {
            return Err(format!(
                "{who}: input {:?} has bounds [{}, {}]; need finite lower < upper",
                i.name, i.lower, i.upper
            ));
        }
    }
    Ok(())
}

/// The problem of an exec run: the worker's declaration and the user's configuration, which
/// must agree where both exist. Outputs default to `["y"]`.
pub fn resolve_problem(
    user_inputs: Option<&[Input]>,
    user_outputs: Option<&[String]>,
    declared: Option<&ProblemDecl>,
    options: &Value,
) -> Result<Problem, String> {
    let worker_inputs: Option<Vec<Input>> = declared
        .and_then(|d| d.inputs.as_ref())
        .map(|v| v.iter().cloned().map(Input::from).collect());
    if let Some(w) = &worker_inputs {
        check_inputs(w, "the worker")?;
    }
    if let Some(u) = user_inputs {
        check_inputs(u, "the configuration's [problem]")?;
    }
    let inputs = match (worker_inputs, user_inputs) {
        (None, None) => {
            return Err(
                "the worker declares no inputs in its initialize result and the \
                        configuration has no [problem] inputs: declare them in one place"
                    .into(),
            )
        }
        (Some(w), None) => w,
        (None, Some(u)) => u.to_vec(),
        (Some(w), Some(u)) => {
            if w.len() != u.len() {
                return Err(format!(
                    "the worker declares {} inputs ({}) but the configuration's [problem] has {} \
                     ({})",
                    w.len(),
                    names(&w),
                    u.len(),
                    names(u)
                ));
            }
            for (k, (a, b)) in w.iter().zip(u).enumerate() {
                if a.name != b.name
                    || !same_bound(a.lower, b.lower)
                    || !same_bound(a.upper, b.upper)
                {
                    return Err(format!(
                        "input {k}: the worker declares {:?} in [{}, {}], the configuration's \
                         [problem] {:?} in [{}, {}]",
                        a.name, a.lower, a.upper, b.name, b.lower, b.upper
                    ));
                }
            }
            u.to_vec()
        }
    };
    let worker_outputs: Option<Vec<String>> = declared
        .and_then(|d| d.outputs.as_ref())
        .filter(|o| !o.is_empty())
        .map(|o| o.iter().map(|x| x.name.clone()).collect());
    let outputs = match (worker_outputs, user_outputs.filter(|o| !o.is_empty())) {
        (Some(w), Some(u)) if w != u => {
            return Err(format!(
                "the worker declares outputs {w:?} but the configuration says {u:?}"
            ))
        }
        (Some(w), _) => w,
        (None, Some(u)) => u.to_vec(),
        (None, None) => vec!["y".to_owned()],
    };
    Ok(Problem {
        inputs,
        outputs,
        stochastic: declared.and_then(|d| d.stochastic).unwrap_or(true),
        run_defaults: RunDefaults::default(),
        config: options.clone(),
    })
}

/// Orders an `ok` result by the problem's outputs: `y` first, then each named observation
/// (NaN when the evaluator did not report it). A non-finite objective is a failure.
pub(crate) fn result_to_outputs(
    problem: &Problem,
    result: EvaluateResult,
) -> Result<Vec<f64>, EvalError> {
    match result {
        EvaluateResult::Failed { message } => Err(EvalError::Failed(message)),
        EvaluateResult::Ok { y, outputs } => {
            if !y.is_finite() {
                return Err(EvalError::Failed(format!("non-finite objective (y = {y})")));
            }
            let mut v = Vec::with_capacity(problem.outputs.len().max(1));
            v.push(y);
            for name in problem.outputs.iter().skip(1) {
                v.push(outputs.get(name).copied().unwrap_or(f64::NAN));
            }
            Ok(v)
        }
    }
}

pub(crate) fn check_x(problem: &Problem, x: &[f64]) -> Result<(), EvalError> {
    if x.len() != problem.dim() {
        return Err(EvalError::Failed(format!(
            "x has {} values, the problem has {} inputs",
            x.len(),
            problem.dim()
        )));
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// The pool
// ---------------------------------------------------------------------------------------------

struct Slot {
    worker: Option<Arc<Worker>>,
    inflight: usize,
    capacity: usize,
    starting: bool,
    generation: u64,
    /// Consecutive failed starts, and when the next start may be tried: a command that fails
    /// to start is retried with back-off rather than on every evaluation.
    failed_starts: u32,
    retry_at: Option<Instant>,
}

/// Wait before the next start after `failures` consecutive failed ones: 0.25 s doubling, at
/// most 10 s.
fn start_backoff(failures: u32) -> Duration {
    Duration::from_millis(250u64.saturating_mul(1 << failures.saturating_sub(1).min(6)))
        .min(Duration::from_secs(10))
}

struct PoolState {
    slots: Vec<Slot>,
    shut_down: bool,
    /// Exclusive claims (retries) waiting for an idle worker.
    exclusive_waiting: usize,
}

struct Pool {
    spec: SpawnSpec,
    problem: Arc<Problem>,
    eval_timeout: Option<Duration>,
    grace: Duration,
    cap: usize,
    state: Mutex<PoolState>,
    cond: Condvar,
    auto_trial: AtomicU64,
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

enum Attempt {
    Done(Result<Vec<f64>, EvalError>),
    /// The worker died under this request; the reason.
    Died(String),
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
        let user: Option<Vec<Input>> = Some(self.problem.inputs.clone());
        let declared = init.problem.as_ref();
        resolve_problem(user.as_deref(), None, declared, &Value::Null).map(|_| ())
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

    fn attempt(&self, params: &Value, exclusive: bool) -> Result<Attempt, EvalError> {
        let lease = self.acquire(exclusive)?;
        let w = &lease.worker;
        let slot = lease.slot;
        let r = match w.call(
            protocol::method::EVALUATE,
            params.clone(),
            self.eval_timeout,
        ) {
            Ok(resp) => match resp.outcome {
                Ok(v) => match protocol::decode_at_path::<EvaluateResult>(&v) {
                    Ok(res) => Attempt::Done(result_to_outputs(&self.problem, res)),
                    Err(e) => Attempt::Done(Err(EvalError::Failed(format!(
                        "worker {slot} returned a malformed evaluate result: {e}"
                    )))),
                },
                Err(e) => Attempt::Done(Err(EvalError::Failed(format!(
                    "worker {slot} rejected the evaluate request: {} (code {})",
                    e.message, e.code
                )))),
            },
            Err(CallError::Timeout) => {
                let secs = self.eval_timeout.map_or(0.0, |t| t.as_secs_f64());
                w.kill(format!(
                    "worker {slot} was killed: an evaluation exceeded the {secs:.3} s timeout"
                ));
                Attempt::Done(Err(EvalError::Timeout(secs)))
            }
            Err(CallError::Died(reason)) => Attempt::Died(reason),
        };
        Ok(r)
    }

    fn evaluate(&self, x: &[f64], seed: u64, ctx: EvalContext) -> Result<Vec<f64>, EvalError> {
        check_x(&self.problem, x)?;
        let params = EvaluateParams {
            trial: ctx.trial,
            replicate: ctx.replicate,
            x: x.to_vec(),
            seed,
        };
        let params = serde_json::to_value(&params)
            .map_err(|e| EvalError::Fatal(format!("cannot encode evaluate params: {e}")))?;
        match self.attempt(&params, false)? {
            Attempt::Done(r) => r,
            Attempt::Died(first) => match self.attempt(&params, true)? {
                Attempt::Done(r) => r,
                Attempt::Died(second) => Err(EvalError::Failed(format!(
                    "the worker died or misbehaved on this evaluation twice (it was retried once on a \
                     fresh worker); first: {first}; then: {second}"
                ))),
            },
        }
    }

    fn shutdown(&self) {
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

    fn pids(&self) -> Vec<Option<u32>> {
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
fn shutdown_workers(workers: Vec<Arc<Worker>>, grace: Duration) {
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

// ---------------------------------------------------------------------------------------------
// Public face
// ---------------------------------------------------------------------------------------------

/// The `--exec` evaluator: a pool of long-lived workers shared by every instance it creates.
pub struct ExecFactory {
    pool: Arc<Pool>,
    evaluator: Option<Software>,
}

impl ExecFactory {
    /// Starts `config.workers` workers, performs the handshake with each, and settles the
    /// problem. Any failure here (command not found, a worker that does not answer, a problem
    /// disagreement) is returned before a single evaluation.
    pub fn start(config: ExecConfig) -> Result<Self, ExecError> {
        if config.command.trim().is_empty() {
            return Err(ExecError::Config("the command is empty".into()));
        }
        if config.workers == 0 {
            return Err(ExecError::Config("need at least one worker".into()));
        }
        if let Some(d) = &config.log_dir {
            std::fs::create_dir_all(d)
                .map_err(|e| ExecError::Config(format!("cannot create {}: {e}", d.display())))?;
        }
        let reporter: Reporter = config
            .reporter
            .clone()
            .unwrap_or_else(|| Arc::new(|m: &str| eprintln!("{m}")));
        let spec = SpawnSpec {
            command: config.command.clone(),
            options: config.options.clone(),
            init_timeout: config.init_timeout,
            log_dir: config.log_dir.clone(),
            working_dir: config.working_dir.clone(),
            reporter,
        };
        let started: Vec<Result<(Arc<Worker>, ExecInitializeResult), String>> =
            thread::scope(|s| {
                let handles: Vec<_> = (0..config.workers)
                    .map(|i| {
                        s.spawn({
                            let spec = &spec;
                            move || spawn_worker(spec, i, 1)
                        })
                    })
                    .collect();
                handles
                    .into_iter()
                    .map(|h| {
                        h.join()
                            .unwrap_or_else(|_| Err("worker start-up panicked".into()))
                    })
                    .collect()
            });
        let mut workers = Vec::new();
        let mut errors = Vec::new();
        for r in started {
            match r {
                Ok(w) => workers.push(w),
                Err(e) => errors.push(e),
            }
        }
        let grace = config.shutdown_grace;
        let abort = |workers: Vec<(Arc<Worker>, ExecInitializeResult)>| {
            shutdown_workers(workers.into_iter().map(|(w, _)| w).collect(), grace);
        };
        if let Some(e) = errors.into_iter().next() {
            abort(workers);
            return Err(ExecError::Start(e));
        }
        let first = workers.first().and_then(|(_, i)| i.problem.as_ref());
        let problem = match resolve_problem(
            config.inputs.as_deref(),
            config.outputs.as_deref(),
            first,
            &config.options,
        ) {
            Ok(p) => p,
            Err(e) => {
                abort(workers);
                return Err(ExecError::Problem(e));
            }
        };
        for (w, init) in workers.iter().skip(1) {
            if let Err(e) = resolve_problem(
                Some(&problem.inputs),
                None,
                init.problem.as_ref(),
                &Value::Null,
            ) {
                let msg = format!("worker {} disagrees with worker 0: {e}", w.slot);
                abort(workers);
                return Err(ExecError::Problem(msg));
            }
        }
        let cap = config.max_concurrency.unwrap_or(usize::MAX).max(1);
        let evaluator = workers.first().and_then(|(_, i)| i.evaluator.clone());
        let slots = workers
            .into_iter()
            .map(|(w, init)| Slot {
                worker: Some(w),
                inflight: 0,
                failed_starts: 0,
                retry_at: None,
                capacity: init
                    .capabilities
                    .and_then(|c| c.max_concurrency)
                    .unwrap_or(1)
                    .clamp(1, cap),
                starting: false,
                generation: 1,
            })
            .collect();
        let pool = Pool {
            spec,
            problem: Arc::new(problem),
            eval_timeout: config.eval_timeout,
            grace,
            cap,
            state: Mutex::new(PoolState {
                slots,
                shut_down: false,
                exclusive_waiting: 0,
            }),
            cond: Condvar::new(),
            auto_trial: AtomicU64::new(0),
        };
        Ok(ExecFactory {
            pool: Arc::new(pool),
            evaluator,
        })
    }

    /// Evaluates through the pool from any thread (the factory is `Sync`); blocks until a
    /// worker has room, then until the result, the timeout or the worker's death.
    pub fn evaluate(&self, x: &[f64], seed: u64, ctx: &EvalContext) -> Result<Vec<f64>, EvalError> {
        self.pool.evaluate(x, seed, *ctx)
    }

    /// The worker's self-description from `initialize`, if it gave one.
    pub fn evaluator_info(&self) -> Option<&Software> {
        self.evaluator.as_ref()
    }

    /// Total requests the pool keeps in flight: the sum of the workers' `max_concurrency`.
    pub fn capacity(&self) -> usize {
        lock(&self.pool.state)
            .slots
            .iter()
            .map(|s| s.capacity)
            .sum()
    }

    /// The process id of each live worker (`None` for a dead one not yet restarted).
    pub fn worker_pids(&self) -> Vec<Option<u32>> {
        self.pool.pids()
    }

    /// Stops every worker (`shutdown`, close stdin, grace, SIGTERM, SIGKILL to the process
    /// group). Later evaluations fail with [`EvalError::Fatal`]. Also done on drop.
    pub fn shutdown(&self) {
        self.pool.shutdown();
    }
}

impl Drop for ExecFactory {
    fn drop(&mut self) {
        self.pool.shutdown();
    }
}

impl EvaluatorFactory for ExecFactory {
    fn problem(&self) -> &Problem {
        &self.pool.problem
    }

    fn interrupt(&self) {
        self.pool.shutdown();
    }

    fn create(&self) -> Result<Box<dyn Evaluator>, EvalError> {
        Ok(Box::new(ExecEvaluator {
            pool: self.pool.clone(),
        }))
    }

    fn max_parallel(&self) -> usize {
        self.capacity()
    }
}

/// A handle onto an [`ExecFactory`]'s pool; as many as there are engine threads.
pub struct ExecEvaluator {
    pool: Arc<Pool>,
}

impl Evaluator for ExecEvaluator {
    fn problem(&self) -> &Problem {
        &self.pool.problem
    }

    /// Without a context, trials are numbered by the pool in call order, replicate 0.
    fn evaluate(&mut self, x: &[f64], seed: u64) -> Result<Vec<f64>, EvalError> {
        let trial = self.pool.auto_trial.fetch_add(1, Ordering::Relaxed);
        self.pool.evaluate(
            x,
            seed,
            EvalContext {
                trial,
                replicate: 0,
            },
        )
    }

    fn evaluate_ctx(
        &mut self,
        x: &[f64],
        seed: u64,
        ctx: &EvalContext,
    ) -> Result<Vec<f64>, EvalError> {
        self.pool.evaluate(x, seed, *ctx)
    }
}
