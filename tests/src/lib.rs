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
    cargo_artifact("krigopt", &["--bin", "krigopt"], "bin")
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

/// A fresh, empty scratch folder unique to this process and `tag`.
pub fn scratch_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("krigopt-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    dir
}

/// Runs `krigopt ARGS` with no stdin and returns its output.
pub fn krigopt(args: &[&str]) -> Output {
    Command::new(krigopt_bin())
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("run krigopt")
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
