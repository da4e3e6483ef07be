//! `krigopt worker --plugin NAME|PATH`: a plugin as an exec-protocol worker on stdin/stdout
//! (docs/protocol.md "exec"), so that it runs in a process of its own. `run --plugin NAME --isolate`
//! starts it as its `--exec` command; it can also be named in `--exec` directly.

use super::Failure;
use clap::Args;
use krigopt::worker::Worker;
use krigopt_evaluators::plugin;
use krigopt_evaluators::protocol::Software;
use krigopt_evaluators::EvaluatorFactory;

#[derive(Args, Debug)]
pub struct WorkerArgs {
    /// The plugin, by name (searched as for `run --plugin`) or path. Its configuration comes
    /// from the `initialize` request's options (the run's `[evaluator]` table and `--set`).
    #[arg(long, value_name = "NAME|PATH")]
    pub plugin: String,
}

pub fn run(args: &WorkerArgs) -> Result<(), Failure> {
    // Fails at once (exit 2) if the plugin cannot be found or loaded, before any request.
    let library = plugin::open(&args.plugin).map_err(|e| Failure::Usage(e.to_string()))?;
    let evaluator = Software {
        name: library.info().name.clone(),
        version: library.info().version.clone(),
    };
    let spec = args.plugin.clone();
    let build = move |options: &serde_json::Map<String, serde_json::Value>| {
        let text = serde_json::Value::Object(options.clone()).to_string();
        plugin::factory(&spec, &text)
            .map(|f| Box::new(f) as Box<dyn EvaluatorFactory>)
            .map_err(|e| e.to_string())
    };
    let mut worker = Worker::new(&build, evaluator);
    match worker.serve(std::io::stdin().lock(), std::io::stdout().lock()) {
        Ok(()) => Ok(()),
        // The engine closed the pipe: it is done with this worker.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        Err(e) => Err(Failure::Run(format!("stdin/stdout: {e}"))),
    }
}
