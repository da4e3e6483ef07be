//! How to run an `--exec` evaluator ([`ExecConfig`]) and why setting one up can fail
//! ([`ExecError`]).

use crate::Input;
use serde_json::Value;
use std::fmt;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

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
    /// Inputs from the user's `[problem]` table, if any: the problem when the worker declares
    /// no inputs. A worker's declaration is the problem otherwise (these are then not used):
    /// refining it by the user's entries (narrower bounds, fixed values) is the host's job,
    /// as for a plugin (the engine applies `[[problem.inputs]]` by name to the declared
    /// problem).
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
