//! `--exec-oneshot "CMD"`: one process per evaluation, for shell scripts and legacy codes.
//!
//! The engine writes `{"trial":7,"replicate":0,"x":[...],"seed":123}` and a newline to the
//! process's stdin, closes it, and reads stdout: a JSON object like an `evaluate` result, or a
//! single number (docs/protocol.md). Exit status ≠ 0 or unparsable output is a failed evaluation
//! whose message includes the last stderr lines; past the timeout the process group is killed.
//!
//! Beyond the spec, for scripts that cannot easily parse JSON, the same values are also in the
//! environment (`KRIGOPT_TRIAL`, `KRIGOPT_REPLICATE`, `KRIGOPT_SEED`, `KRIGOPT_X` as
//! comma-separated numbers unless longer than 64 KiB, `KRIGOPT_OPTIONS` as JSON), and when stdout has chatter before the
//! answer, its last non-empty line is tried too.

use crate::process::child::{
    describe_status, kill_group, lock, register_group, spawn_stderr_drain, tail_suffix,
    unregister_group, wait_exited_until, StderrTail,
};
use crate::process::problem::{check_x, result_to_outputs};
use crate::protocol::{parse_json_lenient, parse_special_float, EvaluateParams, EvaluateResult};
use crate::{EvalContext, EvalError, Evaluator, EvaluatorFactory, Input, Problem, RunDefaults};
use serde::Deserialize;
use serde_json::Value;
use std::fs::File;
use std::io::{self, Read, Write};
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::thread;
use std::time::{Duration, Instant};

/// Inputs up to this size fit in a fresh pipe's buffer and are written inline.
const INLINE_WRITE: usize = 16 * 1024;

/// Most stdout kept from one evaluation; the answer is a number or a small object.
const MAX_STDOUT: usize = 1 << 20;

/// How to run a one-shot evaluator. There is no handshake, so the problem comes from the
/// user's configuration.
#[derive(Clone, Debug)]
pub struct OneshotConfig {
    /// Run as `sh -c COMMAND`, once per evaluation.
    pub command: String,
    pub inputs: Vec<Input>,
    /// Output names (first = objective); default `["y"]`.
    pub outputs: Option<Vec<String>>,
    /// The user's evaluator configuration, exported as `KRIGOPT_OPTIONS` and kept in
    /// [`Problem::config`].
    pub options: Value,
    /// `--eval-timeout`.
    pub timeout: Option<Duration>,
    pub working_dir: Option<PathBuf>,
    /// If set, each evaluation's stderr goes to `trial-<t>-r<r>.stderr.log` in this folder.
    pub log_dir: Option<PathBuf>,
    /// How many evaluations may run at once (default: no limit beyond the engine's workers).
    pub max_parallel: usize,
    /// Whether results depend on the seed (default true: nothing says otherwise).
    pub stochastic: bool,
}

impl OneshotConfig {
    pub fn new(command: impl Into<String>, inputs: Vec<Input>) -> Self {
        OneshotConfig {
            command: command.into(),
            inputs,
            outputs: None,
            options: Value::Object(Default::default()),
            timeout: None,
            working_dir: None,
            log_dir: None,
            max_parallel: usize::MAX,
            stochastic: true,
        }
    }
}

struct Inner {
    config: OneshotConfig,
    problem: Problem,
    auto_trial: AtomicU64,
    /// Serialises log-folder creation (cheap, once).
    log_ready: Mutex<bool>,
}

/// The `--exec-oneshot` evaluator factory; instances share its configuration.
pub struct OneshotFactory {
    inner: Arc<Inner>,
}

impl OneshotFactory {
    /// Checks the configuration (a command, valid inputs); no process is started yet.
    pub fn new(config: OneshotConfig) -> Result<Self, String> {
        if config.command.trim().is_empty() {
            return Err("--exec-oneshot: the command is empty".into());
        }
        let problem = crate::process::problem::resolve_problem(
            Some(&config.inputs),
            config.outputs.as_deref(),
            None,
            &config.options,
        )
        .map_err(|e| format!("--exec-oneshot: {e}"))?;
        let problem = Problem {
            stochastic: config.stochastic,
            run_defaults: RunDefaults::default(),
            // One process per evaluation answers with outputs only: no traces, and batches are
            // the trait's loop of single runs.
            traces: Vec::new(),
            objectives: Vec::new(),
            constraints: Vec::new(),
            ..problem
        };
        Ok(OneshotFactory {
            inner: Arc::new(Inner {
                config,
                problem,
                auto_trial: AtomicU64::new(0),
                log_ready: Mutex::new(false),
            }),
        })
    }

    /// Runs one evaluation from any thread.
    pub fn evaluate(&self, x: &[f64], seed: u64, ctx: &EvalContext) -> Result<Vec<f64>, EvalError> {
        self.inner.run(x, seed, *ctx)
    }
}

impl EvaluatorFactory for OneshotFactory {
    fn problem(&self) -> &Problem {
        &self.inner.problem
    }

    fn create(&self) -> Result<Box<dyn Evaluator>, EvalError> {
        Ok(Box::new(OneshotEvaluator {
            inner: self.inner.clone(),
        }))
    }

    fn max_parallel(&self) -> usize {
        self.inner.config.max_parallel.max(1)
    }
}

/// One instance of the one-shot evaluator (a handle on the shared configuration).
pub struct OneshotEvaluator {
    inner: Arc<Inner>,
}

impl Evaluator for OneshotEvaluator {
    fn problem(&self) -> &Problem {
        &self.inner.problem
    }

    /// Without a context, trials are numbered in call order, replicate 0.
    fn evaluate(&mut self, x: &[f64], seed: u64) -> Result<Vec<f64>, EvalError> {
        let trial = self.inner.auto_trial.fetch_add(1, Ordering::Relaxed);
        self.inner.run(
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
        self.inner.run(x, seed, *ctx)
    }
}

fn format_x(x: &[f64]) -> String {
    x.iter()
        .map(|v| format!("{v:?}"))
        .collect::<Vec<_>>()
        .join(",")
}

impl Inner {
    fn log_file(&self, ctx: EvalContext) -> Option<File> {
        let dir = self.config.log_dir.as_ref()?;
        {
            let mut ready = lock(&self.log_ready);
            if !*ready {
                std::fs::create_dir_all(dir).ok()?;
                *ready = true;
            }
        }
        File::create(dir.join(format!("trial-{}-r{}.stderr.log", ctx.trial, ctx.replicate))).ok()
    }

    fn run(&self, x: &[f64], seed: u64, ctx: EvalContext) -> Result<Vec<f64>, EvalError> {
        check_x(&self.problem, x)?;
        let cmd_text = &self.config.command;
        let params = EvaluateParams {
            trial: ctx.trial,
            replicate: ctx.replicate,
            x: x.to_vec(),
            seed,
        };
        let mut input = serde_json::to_string(&params)
            .map_err(|e| EvalError::Fatal(format!("cannot encode the one-shot input: {e}")))?;
        input.push('\n');

        let mut cmd = Command::new("sh");
        cmd.arg("-c")
            .arg(cmd_text)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .env("KRIGOPT_TRIAL", ctx.trial.to_string())
            .env("KRIGOPT_REPLICATE", ctx.replicate.to_string())
            .env("KRIGOPT_SEED", seed.to_string())
            .env("KRIGOPT_OPTIONS", self.config.options.to_string())
            .process_group(0);
        // Linux caps one environment string at 128 KiB; a huge x is on stdin only.
        let xs = format_x(x);
        if xs.len() <= 64 * 1024 {
            cmd.env("KRIGOPT_X", xs);
        }
        if let Some(d) = &self.config.working_dir {
            cmd.current_dir(d);
        }
        let mut child = cmd
            .spawn()
            .map_err(|e| EvalError::Fatal(format!("cannot run `sh -c {cmd_text:?}`: {e}")))?;
        let pid = child.id() as i32;
        register_group(pid);
        let started = Instant::now();

        let tail = StderrTail::new();
        let (out_tx, out_rx) = mpsc::sync_channel::<Vec<u8>>(1);
        let mut setup = Ok(());
        if let Some(err) = child.stderr.take() {
            setup = spawn_stderr_drain(
                err,
                self.log_file(ctx),
                tail.clone(),
                "oneshot-stderr".into(),
            );
        }
        if let (Ok(()), Some(mut out)) = (&setup, child.stdout.take()) {
            setup = thread::Builder::new()
                .name("oneshot-stdout".into())
                .spawn(move || {
                    let mut kept = Vec::new();
                    let mut buf = [0u8; 8192];
                    loop {
                        match out.read(&mut buf) {
                            Ok(0) => break,
                            Ok(n) => {
                                let room = MAX_STDOUT.saturating_sub(kept.len());
                                kept.extend_from_slice(&buf[..n.min(room)]);
                            }
                            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                            Err(_) => break,
                        }
                    }
                    let _ = out_tx.send(kept);
                })
                .map(|_| ());
        }
        if let Err(e) = setup {
            kill_group(pid, libc::SIGKILL);
            let _ = child.wait();
            unregister_group(pid);
            return Err(EvalError::Fatal(format!(
                "cannot start the one-shot's threads: {e}"
            )));
        }
        if let Some(mut stdin) = child.stdin.take() {
            // A command that ignores its input may exit before reading it: not an error. A
            // line too long for the pipe buffer is written from a helper thread, so that a
            // command that never reads cannot hold up the timeout (the kill ends the helper).
            if input.len() <= INLINE_WRITE {
                let _ = stdin.write_all(input.as_bytes());
            } else {
                let spawned =
                    thread::Builder::new()
                        .name("oneshot-stdin".into())
                        .spawn(move || {
                            let _ = stdin.write_all(input.as_bytes());
                        });
                if let Err(e) = spawned {
                    kill_group(pid, libc::SIGKILL);
                    let _ = child.wait();
                    unregister_group(pid);
                    return Err(EvalError::Fatal(format!(
                        "cannot start a writer thread: {e}"
                    )));
                }
            }
        }

        let deadline = match self.config.timeout {
            Some(t) => started + t,
            None => started + Duration::from_secs(60 * 60 * 24 * 365),
        };
        let finished = wait_exited_until(pid, deadline);
        // Kill what the command left running in its group (and the command itself on timeout)
        // before reaping, so the group id cannot have been reused.
        kill_group(pid, libc::SIGKILL);
        let status = child.wait();
        unregister_group(pid);
        if !finished {
            tail.wait_done(Duration::from_millis(200));
            let secs = self.config.timeout.map_or(0.0, |t| t.as_secs_f64());
            return Err(EvalError::Timeout(secs));
        }
        let status =
            status.map_err(|e| EvalError::Failed(format!("cannot wait for `{cmd_text}`: {e}")))?;
        // Output of a process that escaped the group (setsid) may never end: do not wait long.
        let out = out_rx
            .recv_timeout(Duration::from_secs(2))
            .unwrap_or_default();
        tail.wait_done(Duration::from_millis(200));
        if !status.success() {
            return Err(EvalError::Failed(format!(
                "`{cmd_text}` {}{}",
                describe_status(status),
                tail_suffix(&tail)
            )));
        }
        let text = String::from_utf8_lossy(&out);
        match parse_output(&text) {
            Ok(r) => result_to_outputs(&self.problem, r),
            Err(e) => Err(EvalError::Failed(format!(
                "`{cmd_text}`: {e}{}",
                tail_suffix(&tail)
            ))),
        }
    }
}

/// Reads a one-shot's stdout: a JSON object like an `evaluate` result, or one number (JSON, or
/// any spelling Rust's f64 parser or [`parse_special_float`] takes). When the whole output is
/// not that, its last non-empty line is tried.
pub fn parse_output(text: &str) -> Result<EvaluateResult, String> {
    let whole = text.trim();
    if whole.is_empty() {
        return Err("printed nothing on stdout (expected a number or a JSON object)".into());
    }
    let last = whole
        .lines()
        .map(str::trim)
        .rfind(|l| !l.is_empty())
        .unwrap_or(whole);
    let mut first_err = None;
    for candidate in [whole, last] {
        match parse_one(candidate) {
            Ok(r) => return Ok(r),
            Err(e) => {
                first_err.get_or_insert(e);
            }
        }
        if candidate == last {
            break;
        }
    }
    Err(first_err.unwrap_or_else(|| "unparsable output".into()))
}

fn ok(y: f64) -> EvaluateResult {
    EvaluateResult::Ok {
        y,
        outputs: Default::default(),
    }
}

fn parse_one(s: &str) -> Result<EvaluateResult, String> {
    let preview: String = s.chars().take(200).collect();
    if let Ok(v) = parse_json_lenient(s) {
        return match v {
            Value::Number(n) => n
                .as_f64()
                .map(ok)
                .ok_or_else(|| format!("unreadable number {n}")),
            Value::Null => Ok(ok(f64::NAN)),
            Value::String(t) => parse_special_float(&t)
                .or_else(|| t.trim().parse::<f64>().ok())
                .map(ok)
                .ok_or_else(|| format!("output {preview:?} is not a number")),
            Value::Object(_) => EvaluateResult::deserialize(&v)
                .map_err(|e| format!("output object is not an evaluate result: {e}")),
            _ => Err(format!(
                "output {preview:?} is neither a number nor an object"
            )),
        };
    }
    parse_special_float(s)
        .or_else(|| s.parse::<f64>().ok())
        .map(ok)
        .ok_or_else(|| {
            format!("unparsable output {preview:?} (expected a number or a JSON object)")
        })
}
