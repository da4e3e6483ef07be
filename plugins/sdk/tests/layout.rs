//! Checks the Rust mirror in `krigopt_plugin::ffi` against `plugins/include/krigopt_plugin.h`:
//! a small C program compiled against the header prints every size, field offset and constant,
//! and this test compares them with the Rust side. The header is the ABI's source of truth.

use krigopt_plugin::ffi::*;
use std::collections::HashMap;
use std::mem::{offset_of, size_of};
use std::path::{Path, PathBuf};
use std::process::Command;

const PROGRAM: &str = r#"
#include <stddef.h>
#include <stdio.h>
#include "krigopt_plugin.h"
#define P(name, value) printf("%s %lld\n", name, (long long)(value))
int main(void) {
    P("host.size", sizeof(krigopt_host));
    P("host.align", _Alignof(krigopt_host));
    P("host.struct_size", offsetof(krigopt_host, struct_size));
    P("host.abi_major", offsetof(krigopt_host, abi_major));
    P("host.abi_minor", offsetof(krigopt_host, abi_minor));
    P("plugin.size", sizeof(krigopt_plugin_v1));
    P("plugin.align", _Alignof(krigopt_plugin_v1));
    P("plugin.struct_size", offsetof(krigopt_plugin_v1, struct_size));
    P("plugin.abi_major", offsetof(krigopt_plugin_v1, abi_major));
    P("plugin.abi_minor", offsetof(krigopt_plugin_v1, abi_minor));
    P("plugin.flags", offsetof(krigopt_plugin_v1, flags));
    P("plugin.name", offsetof(krigopt_plugin_v1, name));
    P("plugin.version", offsetof(krigopt_plugin_v1, version));
    P("plugin.description", offsetof(krigopt_plugin_v1, description));
    P("plugin.describe", offsetof(krigopt_plugin_v1, describe));
    P("plugin.create", offsetof(krigopt_plugin_v1, create));
    P("plugin.destroy", offsetof(krigopt_plugin_v1, destroy));
    P("plugin.evaluate", offsetof(krigopt_plugin_v1, evaluate));
    P("plugin.evaluate_batch", offsetof(krigopt_plugin_v1, evaluate_batch));
    P("plugin.trace", offsetof(krigopt_plugin_v1, trace));
    P("plugin.evaluate_batch.size", sizeof(((krigopt_plugin_v1 *)0)->evaluate_batch));
    P("plugin.trace.size", sizeof(((krigopt_plugin_v1 *)0)->trace));
    P("trace_sink.size", sizeof(krigopt_trace_sink));
    P("KRIGOPT_ABI_MAJOR", KRIGOPT_ABI_MAJOR);
    P("KRIGOPT_ABI_MINOR", KRIGOPT_ABI_MINOR);
    P("KRIGOPT_OK", KRIGOPT_OK);
    P("KRIGOPT_EVAL_FAILED", KRIGOPT_EVAL_FAILED);
    P("KRIGOPT_BAD_ARGUMENT", KRIGOPT_BAD_ARGUMENT);
    P("KRIGOPT_FATAL", KRIGOPT_FATAL);
    P("KRIGOPT_INCOMPATIBLE", KRIGOPT_INCOMPATIBLE);
    P("KRIGOPT_FLAG_INSTANCE_SEND", KRIGOPT_FLAG_INSTANCE_SEND);
    P("KRIGOPT_FLAG_INSTANCES_PARALLEL", KRIGOPT_FLAG_INSTANCES_PARALLEL);
    P("KRIGOPT_FLAG_STOCHASTIC", KRIGOPT_FLAG_STOCHASTIC);
    return 0;
}
"#;

fn include_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../include")
}

/// `$CC`, else the first of cc / gcc / clang that runs.
fn c_compiler() -> Option<String> {
    if let Ok(cc) = std::env::var("CC") {
        return Some(cc);
    }
    ["cc", "gcc", "clang"]
        .into_iter()
        .find(|c| {
            Command::new(c)
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success())
        })
        .map(str::to_owned)
}

fn scratch_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("krigopt-sdk-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn rust_mirror_matches_the_c_header() {
    let Some(cc) = c_compiler() else {
        eprintln!(
            "SKIPPED rust_mirror_matches_the_c_header: no C compiler (set CC or install gcc)"
        );
        return;
    };
    let dir = scratch_dir("layout");
    let src = dir.join("layout.c");
    let exe = dir.join("layout");
    std::fs::write(&src, PROGRAM).unwrap();
    let out = Command::new(&cc)
        .args(["-std=c11", "-Wall", "-Wextra", "-Werror", "-I"])
        .arg(include_dir())
        .arg("-o")
        .arg(&exe)
        .arg(&src)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{cc} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let run = Command::new(&exe).output().unwrap();
    assert!(run.status.success());
    let c: HashMap<String, i64> = String::from_utf8(run.stdout)
        .unwrap()
        .lines()
        .map(|l| {
            let (k, v) = l.split_once(' ').unwrap();
            (k.to_owned(), v.parse().unwrap())
        })
        .collect();

    let rust: Vec<(&str, i64)> = vec![
        ("host.size", size_of::<KrigoptHost>() as i64),
        ("host.align", std::mem::align_of::<KrigoptHost>() as i64),
        (
            "host.struct_size",
            offset_of!(KrigoptHost, struct_size) as i64,
        ),
        ("host.abi_major", offset_of!(KrigoptHost, abi_major) as i64),
        ("host.abi_minor", offset_of!(KrigoptHost, abi_minor) as i64),
        ("plugin.size", size_of::<KrigoptPluginV1>() as i64),
        (
            "plugin.align",
            std::mem::align_of::<KrigoptPluginV1>() as i64,
        ),
        (
            "plugin.struct_size",
            offset_of!(KrigoptPluginV1, struct_size) as i64,
        ),
        (
            "plugin.abi_major",
            offset_of!(KrigoptPluginV1, abi_major) as i64,
        ),
        (
            "plugin.abi_minor",
            offset_of!(KrigoptPluginV1, abi_minor) as i64,
        ),
        ("plugin.flags", offset_of!(KrigoptPluginV1, flags) as i64),
        ("plugin.name", offset_of!(KrigoptPluginV1, name) as i64),
        (
            "plugin.version",
            offset_of!(KrigoptPluginV1, version) as i64,
        ),
        (
            "plugin.description",
            offset_of!(KrigoptPluginV1, description) as i64,
        ),
        (
            "plugin.describe",
            offset_of!(KrigoptPluginV1, describe) as i64,
        ),
        ("plugin.create", offset_of!(KrigoptPluginV1, create) as i64),
        (
            "plugin.destroy",
            offset_of!(KrigoptPluginV1, destroy) as i64,
        ),
        (
            "plugin.evaluate",
            offset_of!(KrigoptPluginV1, evaluate) as i64,
        ),
        // ABI 1.1, appended: the 1.0 size is where the first of them starts.
        (
            "plugin.evaluate_batch",
            offset_of!(KrigoptPluginV1, evaluate_batch) as i64,
        ),
        ("plugin.trace", offset_of!(KrigoptPluginV1, trace) as i64),
        (
            "plugin.evaluate_batch.size",
            size_of::<Option<EvaluateBatchFn>>() as i64,
        ),
        ("plugin.trace.size", size_of::<Option<TraceFn>>() as i64),
        ("trace_sink.size", size_of::<Option<TraceSinkFn>>() as i64),
        ("KRIGOPT_ABI_MAJOR", KRIGOPT_ABI_MAJOR as i64),
        ("KRIGOPT_ABI_MINOR", KRIGOPT_ABI_MINOR as i64),
        ("KRIGOPT_OK", KRIGOPT_OK as i64),
        ("KRIGOPT_EVAL_FAILED", KRIGOPT_EVAL_FAILED as i64),
        ("KRIGOPT_BAD_ARGUMENT", KRIGOPT_BAD_ARGUMENT as i64),
        ("KRIGOPT_FATAL", KRIGOPT_FATAL as i64),
        ("KRIGOPT_INCOMPATIBLE", KRIGOPT_INCOMPATIBLE as i64),
        (
            "KRIGOPT_FLAG_INSTANCE_SEND",
            KRIGOPT_FLAG_INSTANCE_SEND as i64,
        ),
        (
            "KRIGOPT_FLAG_INSTANCES_PARALLEL",
            KRIGOPT_FLAG_INSTANCES_PARALLEL as i64,
        ),
        ("KRIGOPT_FLAG_STOCHASTIC", KRIGOPT_FLAG_STOCHASTIC as i64),
    ];
    // The constants hosts negotiate with are the header's sizes.
    assert_eq!(
        KRIGOPT_PLUGIN_V1_0_SIZE as i64, c["plugin.evaluate_batch"],
        "the 1.0 table ends where the first 1.1 field starts"
    );
    assert_eq!(KRIGOPT_PLUGIN_V1_1_SIZE as i64, c["plugin.size"]);
    assert_eq!(
        KrigoptPluginV1::FIELD_ENDS.map(|(_, end)| end as i64),
        [
            c["plugin.evaluate_batch"],
            c["plugin.evaluate_batch"] + c["plugin.evaluate_batch.size"],
            c["plugin.trace"] + c["plugin.trace.size"],
        ]
    );
    let mut mismatches = Vec::new();
    for (key, value) in &rust {
        match c.get(*key) {
            Some(cv) if cv == value => {}
            Some(cv) => mismatches.push(format!("{key}: header {cv}, Rust {value}")),
            None => mismatches.push(format!("{key}: not printed by the C program")),
        }
    }
    assert_eq!(
        c.len(),
        rust.len(),
        "the C program and the Rust list check different items"
    );
    assert!(
        mismatches.is_empty(),
        "Rust mirror differs from the header:\n{}",
        mismatches.join("\n")
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The header must compile cleanly as C99 and as C++ with -Wall -Wextra -Werror (docs/plugin-abi.md).
#[test]
fn header_compiles_as_c99_and_cxx() {
    let dir = scratch_dir("header");
    let body = "#include \"krigopt_plugin.h\"\nint krigopt_header_probe(void) { return (int)sizeof(krigopt_plugin_v1); }\n";
    let mut checked = 0;
    for (compiler, std, file) in [
        ("gcc", "-std=c99", "probe.c"),
        ("g++", "-std=c++11", "probe.cpp"),
        ("clang", "-std=c99", "probe.c"),
        ("clang++", "-std=c++11", "probe.cpp"),
    ] {
        if !Command::new(compiler)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
        {
            continue;
        }
        let src = dir.join(file);
        std::fs::write(&src, body).unwrap();
        let out = Command::new(compiler)
            .args([std, "-pedantic", "-Wall", "-Wextra", "-Werror", "-c", "-o"])
            .arg(dir.join("probe.o"))
            .arg("-I")
            .arg(include_dir())
            .arg(&src)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{compiler} {std} rejects the header:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        checked += 1;
    }
    if checked == 0 {
        eprintln!("SKIPPED header_compiles_as_c99_and_cxx: no gcc/g++/clang found");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
