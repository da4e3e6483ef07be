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
//!
//! Files: `config` (what to run), `child` (process groups, stderr drains; shared with
//! `oneshot`), `worker` (one process and its reader thread), `problem` (the run's problem and
//! result mapping), `pool` (leases, restarts, retries, shutdown), `methods` (the requests:
//! `evaluate`, and `evaluate_batch` and `trace` where the worker declares them), `factory` (the
//! public face).

pub(crate) mod child;
mod config;
mod factory;
mod methods;
mod pool;
pub(crate) mod problem;
mod worker;

pub use child::kill_all_groups;
pub use config::{ExecConfig, ExecError, Reporter};
pub use factory::{ExecEvaluator, ExecFactory};
pub use problem::resolve_problem;
