//! `krigopt init DIR`: a starting point for "tune my own simulator": a worker that speaks the
//! exec protocol (docs/protocol.md) in a few lines of Python, and a problem file that runs it.
//! The worker computes a stand-in objective; the user replaces one function.

use std::path::{Path, PathBuf};

/// The worker skeleton: standard library only, every rule of docs/protocol.md that bites
/// newcomers shown in place (flush every line, logs to stderr, failures as data).
pub const WORKER_PY: &str = r#"#!/usr/bin/env python3
"""A krigopt worker (docs/protocol.md, "exec"): replace simulate() with your simulator."""
import json, math, sys

def simulate(gain, filter_s, seed):
    # Your simulation goes here: the inputs in problem.toml's order, and a seed for its random
    # numbers. Return the objective (minimised) and any other outputs you want recorded.
    y = (gain - 1.5) ** 2 + (math.log10(filter_s) + 1) ** 2
    return y, {"overshoot": abs(gain - 1.5)}

for line in sys.stdin:                       # one JSON-RPC request per line
    req = json.loads(line)
    result = {} if req["method"] == "initialize" else None
    if req["method"] == "evaluate":
        try:
            y, outputs = simulate(*req["params"]["x"], req["params"]["seed"])
            result = {"status": "ok", "y": y, "outputs": outputs}
        except Exception as e:               # a failed simulation is data, not a crash
            result = {"status": "failed", "message": str(e)}
    print(json.dumps({"jsonrpc": "2.0", "id": req["id"], "result": result}), flush=True)
    print(f"handled {req['method']}", file=sys.stderr)   # logs go to stderr, never stdout
"#;

/// The problem file the worker runs under.
pub const PROBLEM_TOML: &str = r#"# krigopt run --config problem.toml      (run it from this folder)
# The objective (the worker's "y") is minimised; trials.csv and report.html are in the run's folder.

[run]
exec = "python3 worker.py"
workers = 2          # evaluations at once: one worker process each

[strategy]
budget = 40          # evaluations in all, the initial design included

[problem]
outputs = ["y", "overshoot"]

[[problem.inputs]]
name = "gain"
lower = 0.0
upper = 5.0

[[problem.inputs]]
name = "filter_s"
lower = 0.001
upper = 1.0
scale = "log"        # a time constant spanning decades: equal ratios, equal steps
"#;

/// Why `init` refused.
#[derive(Debug, thiserror::Error)]
pub enum InitError {
    #[error("{}: already exists; krigopt init does not overwrite files (choose another folder)", .0.display())]
    Exists(PathBuf),
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// Writes `worker.py` and `problem.toml` into `dir` (created if missing); refuses to overwrite.
pub fn write_skeleton(dir: &Path) -> Result<Vec<PathBuf>, InitError> {
    let files = [("worker.py", WORKER_PY), ("problem.toml", PROBLEM_TOML)];
    for (name, _) in files {
        let p = dir.join(name);
        if p.exists() {
            return Err(InitError::Exists(p));
        }
    }
    std::fs::create_dir_all(dir).map_err(|source| InitError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut written = Vec::new();
    for (name, text) in files {
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(|source| InitError::Io {
            path: p.clone(),
            source,
        })?;
        written.push(p);
    }
    Ok(written)
}
