//! The `krigopt` commands: each parses its flags into the library's request types, calls the
//! library, and prints (results on stdout, messages on stderr).
//!
//! Exit status (docs/cli.md): 0 success, 2 usage or configuration error (the message names the flag,
//! key or file), 1 failure during a run.

mod args;
pub mod bench;
mod bench_strategies;
mod bench_surrogate;
pub mod eval;
pub mod fit;
mod fit_shared;
mod fit_sites;
pub mod init;
pub mod plugin;
pub mod reproduce;
pub mod run;
pub mod serve;
mod values;
pub mod worker;

use clap::{Parser, Subcommand};

/// A command's failure, with the exit status it maps to.
#[derive(Clone, Debug)]
pub enum Failure {
    /// Bad flags, files or configuration: exit 2.
    Usage(String),
    /// Something failed during the work itself: exit 1.
    Run(String),
    /// Stopped by a signal: exit 128 + the signal's number, as a shell reports it.
    Interrupted { signal: i32, message: String },
}

impl From<krigopt::settings::SettingsError> for Failure {
    fn from(e: krigopt::settings::SettingsError) -> Self {
        Failure::Usage(e.0)
    }
}

impl Failure {
    pub fn exit_code(&self) -> i32 {
        match self {
            Failure::Usage(_) => 2,
            Failure::Run(_) => 1,
            Failure::Interrupted { signal, .. } => 128 + signal,
        }
    }

    pub fn message(&self) -> &str {
        match self {
            Failure::Usage(m) | Failure::Run(m) => m,
            Failure::Interrupted { message, .. } => message,
        }
    }
}

#[derive(Parser, Debug)]
#[command(
    name = "krigopt",
    version,
    about = "Tune expensive simulations with kriging surrogates (ask/tell engine, plugin evaluators)"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Optimize: ask the strategy, evaluate, tell, until the budget is spent.
    Run(Box<run::RunArgs>),
    /// Ask/tell server on stdin/stdout (docs/protocol.md).
    Serve(Box<serve::ServeArgs>),
    /// Evaluate one point and print {"y":..., "outputs":{...}, "replicates":[...]}.
    Eval(Box<eval::EvalArgs>),
    /// List plugins or show one plugin's ABI, flags and description.
    #[command(subcommand)]
    Plugin(plugin::PluginCommand),
    /// Write a worker skeleton (worker.py) and a problem file (problem.toml) to start from.
    Init(init::InitArgs),
    /// Fit a DACE-style kriging surrogate to a CSV file and predict at the rows of another.
    Fit(fit::FitArgs),
    /// Run a built-in benchmark and print its table.
    Bench(bench::BenchArgs),
    /// The paper's experiments on the microgrid model: tables and figures beside its values.
    Reproduce(Box<reproduce::ReproduceArgs>),
    /// A plugin as an exec-protocol worker on stdin/stdout, in a process of its own (what
    /// `run --plugin NAME --isolate` starts).
    Worker(worker::WorkerArgs),
}

/// Runs the parsed command.
pub fn dispatch(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        Command::Run(args) => run::run_command(&args),
        Command::Serve(args) => serve::run(&args),
        Command::Eval(args) => eval::run(&args),
        Command::Plugin(cmd) => plugin::run(&cmd),
        Command::Fit(args) => fit::run(&args),
        Command::Init(args) => init::run(&args),
        Command::Bench(args) => bench::run(&args),
        Command::Reproduce(args) => reproduce::run(&args),
        Command::Worker(args) => worker::run(&args),
    }
}
