//! Helpers shared by krigopt's end-to-end tests (`tests/tests/`): locate or build the real
//! `krigopt` binary and plugin libraries, make scratch folders, run commands with a time limit.
//!
//! The binary and the cdylibs are built with the same cargo that runs the tests
//! (`cargo build --message-format=json`, taking the artifact path from cargo's own messages),
//! because during `cargo test` a cdylib is not uplifted to `target/<profile>/` (cargo #8311,
//! #8193) and a binary of another package has no `CARGO_BIN_EXE_` variable. Environment
//! variables override each path: `KRIGOPT_BIN`, `KRIGOPT_PLUGIN_<NAME>` (e.g.
//! `KRIGOPT_PLUGIN_MICROGRID`).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .canonicalize()
        .expect("workspace root")
}

/// Builds `package` (the given cargo target selection, e.g. `["--bin", "krigopt"]`) and
/// returns the artifact whose target kinds include `kind` (`bin`: the executable; otherwise
/// the `.so`). Builds are cached per process.
pub fn cargo_artifact(package: &str, selection: &[&str], kind: &str) -> PathBuf {
    static CACHE: OnceLock<Mutex<HashMap<String, PathBuf>>> = OnceLock::new();
    let key = format!("{package} {selection:?} {kind}");
    let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
    if let Some(p) = cache.lock().expect("cache").get(&key) {
        return p.clone();
    }
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.current_dir(workspace_root())
        .args(["build", "--message-format=json", "-p", package])
        .args(selection);
    if cfg!(not(debug_assertions)) {
        cmd.arg("--release");
    }
    let out = cmd.output().expect("run cargo build");
    assert!(
        out.status.success(),
        "cargo build -p {package} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let found = stdout
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|m| m["reason"] == "compiler-artifact")
        .filter(|m| {
            m["target"]["kind"]
                .as_array()
                .is_some_and(|k| k.iter().any(|v| v == kind))
        })
        .find_map(|m| {
            if kind == "bin" {
                m["executable"].as_str().map(PathBuf::from)
            } else {
                m["filenames"]
                    .as_array()?
                    .iter()
                    .filter_map(|f| f.as_str())
                    .find(|f| f.ends_with(".so"))
                    .map(PathBuf::from)
            }
        })
        .unwrap_or_else(|| panic!("cargo build -p {package}: no {kind} artifact reported"));
    cache.lock().expect("cache").insert(key, found.clone());
    found
}

/// The `krigopt` binary under test.
pub fn krigopt_bin() -> PathBuf {
    if let Some(p) = std::env::var_os("KRIGOPT_BIN") {
        return PathBuf::from(p);
    }
    cargo_artifact("krigopt-cli", &["--bin", "krigopt"], "bin")
}

/// The cdylib of a plugin crate (`krigopt-microgrid`, `krigopt-testfns`, ...).
pub fn plugin_cdylib(package: &str) -> PathBuf {
    let var = format!(
        "KRIGOPT_PLUGIN_{}",
        package
            .trim_start_matches("krigopt-")
            .to_ascii_uppercase()
            .replace('-', "_")
    );
    if let Some(p) = std::env::var_os(var) {
        return PathBuf::from(p);
    }
    cargo_artifact(package, &["--lib"], "cdylib")
}

/// A fresh, empty scratch folder unique to this process and `tag`, removed when the value is
/// dropped, unless the test is failing (a panicking test keeps its folder to be looked at,
/// and says where it is).
pub fn scratch_dir(tag: &str) -> Scratch {
    let dir = std::env::temp_dir().join(format!("krigopt-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    Scratch(dir)
}

/// A test's scratch folder (see [`scratch_dir`]); it reads as the folder's path.
#[derive(Debug)]
pub struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("the failing test's files are kept in {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// Runs `krigopt ARGS` with no stdin and returns its output.
pub fn krigopt(args: &[&str]) -> Output {
    Command::new(krigopt_bin())
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("run krigopt")
}

/// `krigopt ARGS` with no stdin and the microgrid plugin's folder as `KRIGOPT_PLUGIN_PATH`, so
/// `--plugin microgrid` and `krigopt reproduce` find the cdylib under test.
pub fn krigopt_microgrid(args: &[&str]) -> Output {
    microgrid_command(args).output().expect("run krigopt")
}

/// The command of [`krigopt_microgrid`], not started (for a test that kills it mid-way).
pub fn microgrid_command(args: &[&str]) -> Command {
    let plugin = plugin_cdylib("krigopt-microgrid");
    let dir = plugin.parent().expect("plugin folder").to_path_buf();
    let mut cmd = Command::new(krigopt_bin());
    cmd.args(args)
        .env("KRIGOPT_PLUGIN_PATH", dir)
        .stdin(Stdio::null());
    cmd
}

/// Stdout and stderr of an output, for assertion messages.
pub fn describe(out: &Output) -> String {
    format!(
        "status {:?}\n--- stdout\n{}\n--- stderr\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// Runs `cmd` to completion in its own process group with both pipes drained on threads (a
/// chatty child never blocks on a full pipe); after `limit` the whole group is killed and the
/// test fails with the child's stderr, so a hang fails instead of blocking the suite.
pub fn run_with_limit(cmd: &mut Command, limit: Duration) -> Output {
    use std::io::Read;
    use std::os::unix::process::CommandExt;
    cmd.process_group(0);
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn the command under test");
    let mut out = child.stdout.take().expect("stdout");
    let mut err = child.stderr.take().expect("stderr");
    let t_out = std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = out.read_to_end(&mut v);
        v
    });
    let t_err = std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = err.read_to_end(&mut v);
        v
    });
    let deadline = Instant::now() + limit;
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait for the child") {
            break s;
        }
        if Instant::now() > deadline {
            let _ = Command::new("kill")
                .args(["-KILL", &format!("-{}", child.id())])
                .status();
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "{cmd:?} did not finish within {limit:?}; stderr:\n{}",
                String::from_utf8_lossy(&t_err.join().unwrap_or_default())
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    Output {
        status,
        stdout: t_out.join().unwrap_or_default(),
        stderr: t_err.join().unwrap_or_default(),
    }
}

/// `krigopt ARGS` from the workspace root (so the examples' relative paths work), with extra
/// environment variables, under [`run_with_limit`].
pub fn krigopt_timed(args: &[&str], env: &[(&str, &str)], limit: Duration) -> Output {
    let mut cmd = Command::new(krigopt_bin());
    cmd.args(args)
        .current_dir(workspace_root())
        .env("RUST_BACKTRACE", "0");
    for (k, v) in env {
        cmd.env(k, v);
    }
    run_with_limit(&mut cmd, limit)
}

/// The one JSON document a command printed on stdout.
pub fn stdout_json(out: &Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("stdout is not one JSON document ({e}):\n{}", describe(out)))
}

pub fn stderr_text(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A JSON array of numbers (a point `x`, a column) as floats; panics, naming the value, when
/// it is anything else.
pub fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("expected an array of numbers, found {v}"))
        .iter()
        .map(|x| {
            x.as_f64()
                .unwrap_or_else(|| panic!("expected a number, found {x}"))
        })
        .collect()
}

/// The `"kind":"result"` records of a run folder's journal.
pub fn journal_results(dir: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(dir.join("journal.jsonl")).expect("journal.jsonl");
    text.lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).expect("journal line is JSON"))
        .filter(|v| v["kind"] == "result")
        .collect()
}

/// Whether `program --version` runs.
pub fn have(program: &str) -> bool {
    Command::new(program)
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

pub fn path_str(p: &Path) -> &str {
    p.to_str().expect("UTF-8 path")
}

/// `$CC`, else gcc or cc if one runs.
pub fn c_compiler() -> Option<String> {
    if let Ok(cc) = std::env::var("CC") {
        return Some(cc);
    }
    ["gcc", "cc"]
        .into_iter()
        .find(|c| have(c))
        .map(str::to_owned)
}

/// Compiles C `src` into the shared library `dir/file` against the plugin header (C99,
/// -Wall -Wextra). None, after printing why, when no C compiler is installed.
pub fn compile_c_plugin(dir: &Path, file: &str, src: &str) -> Option<PathBuf> {
    let Some(cc) = c_compiler() else {
        eprintln!("SKIPPED: no C compiler (gcc/cc, or set CC) to build {file}");
        return None;
    };
    let src_path = dir.join(format!("{file}.c"));
    std::fs::write(&src_path, src).expect("write C source");
    let so = dir.join(file);
    let out = Command::new(&cc)
        .args([
            "-shared", "-fPIC", "-O1", "-std=c99", "-Wall", "-Wextra", "-I",
        ])
        .arg(workspace_root().join("plugins/include"))
        .arg("-o")
        .arg(&so)
        .arg(&src_path)
        .arg("-lm")
        .output()
        .expect("run the C compiler");
    assert!(
        out.status.success(),
        "{cc} failed on {file}:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(so)
}

/// The example C plugin `examples/c_plugin/cquad.c`, compiled into `dir`.
pub fn cquad(dir: &Path) -> Option<PathBuf> {
    let src = std::fs::read_to_string(workspace_root().join("examples/c_plugin/cquad.c"))
        .expect("examples/c_plugin/cquad.c");
    compile_c_plugin(dir, "libkrigopt_cquad.so", &src)
}

/// Every `"seed":` number in a raw JSON line, read as a client that holds numbers as doubles
/// would (JavaScript, Go's default decoding): the literal must be a plain integer below 2^53
/// whose text parsed as an f64 and converted back is the same integer. Panics naming the line
/// otherwise; returns the seeds in order.
pub fn double_exact_seeds(line: &str) -> Vec<u64> {
    const KEY: &str = "\"seed\":";
    let mut seeds = Vec::new();
    let mut rest = line;
    while let Some(at) = rest.find(KEY) {
        let after = rest[at + KEY.len()..].trim_start();
        let end = after
            .find(|c: char| !(c.is_ascii_digit() || "+-.eE".contains(c)))
            .unwrap_or(after.len());
        let token = &after[..end];
        assert!(
            !token.is_empty() && token.bytes().all(|b| b.is_ascii_digit()),
            "seed {token:?} is not a plain non-negative integer in: {line}"
        );
        let exact: u64 = token
            .parse()
            .unwrap_or_else(|e| panic!("seed {token}: {e} in: {line}"));
        let as_double: f64 = token
            .parse()
            .unwrap_or_else(|e| panic!("seed {token}: {e} in: {line}"));
        assert!(exact < 1 << 53, "seed {exact} is not below 2^53 in: {line}");
        assert_eq!(
            as_double as u64, exact,
            "seed {token} does not survive a double in: {line}"
        );
        seeds.push(exact);
        rest = &after[end..];
    }
    seeds
}

/// The number of `"kind":"result"` lines in a journal (0 while it does not exist).
pub fn result_lines(journal: &Path) -> usize {
    std::fs::read_to_string(journal)
        .map(|t| {
            t.lines()
                .filter(|l| l.contains("\"kind\":\"result\""))
                .count()
        })
        .unwrap_or(0)
}

/// Starts `cmd` (its stdout and stderr discarded), waits until `done()` holds (or the process
/// ended, or `limit` passed), then kills it with SIGKILL: no chance to clean up.
pub fn kill_when(cmd: &mut Command, limit: Duration, mut done: impl FnMut() -> bool) {
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start krigopt");
    let t0 = Instant::now();
    while !done() && t0.elapsed() < limit {
        if child.try_wait().ok().flatten().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let _ = child.kill();
    let _ = child.wait();
}

/// [`kill_when`] `journal` holds `cut` results. Returns the results the journal holds after
/// the kill.
pub fn kill_after_results(cmd: &mut Command, journal: &Path, cut: usize, limit: Duration) -> usize {
    kill_when(cmd, limit, || result_lines(journal) >= cut);
    result_lines(journal)
}
