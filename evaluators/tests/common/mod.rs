//! Shared helpers of the plugin-host tests and the overhead bench: build the Rust testfns
//! cdylib, compile C plugins with gcc, scratch directories.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// Overrides the testfns cdylib path (skips the nested cargo build).
pub const TESTFNS_ENV: &str = "KRIGOPT_TESTFNS_CDYLIB";
/// Overrides the microgrid cdylib path (skips the nested cargo build).
pub const MICROGRID_ENV: &str = "KRIGOPT_MICROGRID_CDYLIB";

pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .canonicalize()
        .expect("workspace root")
}

/// The cdylib of `krigopt-testfns`, built on demand (docs/pitfalls.md "cdylib in tests": during
/// `cargo test` a cdylib is not uplifted, so run `cargo build --message-format=json` with the
/// same cargo and take the path from the `compiler-artifact` message whose kinds include
/// `cdylib`). The nested cargo inherits the environment, so `CARGO_TARGET_DIR` is respected.
pub fn testfns_cdylib(release: bool) -> PathBuf {
    static DEBUG: OnceLock<PathBuf> = OnceLock::new();
    static RELEASE: OnceLock<PathBuf> = OnceLock::new();
    let cell = if release { &RELEASE } else { &DEBUG };
    cell.get_or_init(|| {
        if let Some(p) = std::env::var_os(TESTFNS_ENV) {
            return PathBuf::from(p);
        }
        build_cdylib("krigopt-testfns", release)
    })
    .clone()
}

/// The cdylib of `krigopt-microgrid`, built on demand like [`testfns_cdylib`].
pub fn microgrid_cdylib(release: bool) -> PathBuf {
    static DEBUG: OnceLock<PathBuf> = OnceLock::new();
    static RELEASE: OnceLock<PathBuf> = OnceLock::new();
    let cell = if release { &RELEASE } else { &DEBUG };
    cell.get_or_init(|| {
        if let Some(p) = std::env::var_os(MICROGRID_ENV) {
            return PathBuf::from(p);
        }
        build_cdylib("krigopt-microgrid", release)
    })
    .clone()
}

fn build_cdylib(package: &str, release: bool) -> PathBuf {
    let mut cmd = Command::new(env!("CARGO"));
    cmd.current_dir(workspace_root()).args([
        "build",
        "-p",
        package,
        "--lib",
        "--message-format=json",
    ]);
    if release {
        cmd.arg("--release");
    }
    let out = cmd.output().expect("run cargo");
    assert!(
        out.status.success(),
        "cargo build -p {package} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    for line in stdout.lines() {
        let Ok(msg) = serde_json::from_str::<serde_json::Value>(line) else {
            continue;
        };
        if msg["reason"] != "compiler-artifact" {
            continue;
        }
        let kinds = msg["target"]["kind"]
            .as_array()
            .cloned()
            .unwrap_or_default();
        if !kinds.iter().any(|k| k == "cdylib") {
            continue;
        }
        let files = msg["filenames"].as_array().cloned().unwrap_or_default();
        if let Some(so) = files
            .iter()
            .filter_map(|f| f.as_str())
            .find(|f| f.ends_with(".so"))
        {
            return PathBuf::from(so);
        }
    }
    panic!("cargo build -p {package}: no cdylib artifact in its JSON messages");
}

/// A fresh scratch directory under the system temp dir, unique per process and tag.
pub fn scratch_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("krigopt-evtest-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    dir
}

/// `$CC` or gcc/cc, if one runs.
pub fn c_compiler() -> Option<String> {
    if let Ok(cc) = std::env::var("CC") {
        return Some(cc);
    }
    ["gcc", "cc", "clang"]
        .into_iter()
        .find(|c| {
            Command::new(c)
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success())
        })
        .map(str::to_owned)
}

/// Compiles C source `src` into the shared library `dir/file_name` against the plugin header,
/// with -Wall -Wextra -Werror. Returns None (after saying so) when no C compiler exists.
pub fn compile_c_plugin(dir: &Path, file_name: &str, src: &str) -> Option<PathBuf> {
    compile_c_plugin_with(
        dir,
        file_name,
        src,
        &workspace_root().join("plugins/include"),
    )
}

/// [`compile_c_plugin`] against the header in `include` (a copy of `#include "krigopt_plugin.h"`
/// next to the source would win over it, so the source is written to `dir`, which has none
/// unless the caller put one there).
pub fn compile_c_plugin_with(
    dir: &Path,
    file_name: &str,
    src: &str,
    include: &Path,
) -> Option<PathBuf> {
    let Some(cc) = c_compiler() else {
        eprintln!("SKIPPED: no C compiler (set CC or install gcc) to build {file_name}");
        return None;
    };
    let src_path = dir.join(file_name.replace(".so", ".c"));
    std::fs::write(&src_path, src).expect("write C source");
    let out_path = dir.join(file_name);
    let out = Command::new(&cc)
        .args([
            "-shared",
            "-fPIC",
            "-O2",
            "-std=c99",
            "-pedantic",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-I",
        ])
        .arg(include)
        .arg("-o")
        .arg(&out_path)
        .arg(&src_path)
        .arg("-lm")
        .output()
        .expect("run the C compiler");
    assert!(
        out.status.success(),
        "{cc} failed on {file_name}:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(out_path)
}

/// The example C plugin `examples/c_plugin/cquad.c`, compiled into `dir`.
pub fn cquad(dir: &Path) -> Option<PathBuf> {
    let src = std::fs::read_to_string(workspace_root().join("examples/c_plugin/cquad.c"))
        .expect("read examples/c_plugin/cquad.c");
    compile_c_plugin(dir, "libkrigopt_cquad.so", &src)
}

/// The ABI 1.0 C example as it was (`evaluators/tests/fixtures/abi_1_0/cquad.c`), compiled
/// against the frozen 1.0 header beside it, into `dir`: a real ABI 1.0 plugin.
pub fn cquad_1_0(dir: &Path) -> Option<PathBuf> {
    let fixture = workspace_root().join("evaluators/tests/fixtures/abi_1_0");
    let src = std::fs::read_to_string(fixture.join("cquad.c"))
        .expect("read evaluators/tests/fixtures/abi_1_0/cquad.c");
    compile_c_plugin_with(dir, "libkrigopt_cquad10.so", &src, &fixture)
}
