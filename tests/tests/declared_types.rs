//! Typed inputs declared by the evaluator itself (issue 14): an exec worker's `initialize`
//! problem and a plugin's `describe` JSON may carry `type`, `scale`, `levels`, `fixed` as a
//! configuration entry does; the host checks them with the same messages, and a run asks only
//! valid points. A worker that declares only bounds (as every worker did before) is unchanged.
//!
//! The worker is `examples/python_exec/typed_worker.py` (an integer `order` in 1..8, a `gain`
//! in [1e-3, 10] on a log scale, a plain `x`); the validity of each journaled point is checked
//! against that declaration, and the worker itself fails any fractional order it is asked.

use krigopt_tests::{describe, have, journal_results, krigopt_timed, path_str, scratch_dir};
use serde_json::Value;
use std::path::Path;
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(180);
const WORKER: &str = "python3 examples/python_exec/typed_worker.py";

fn run(out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "run",
        "--exec",
        WORKER,
        "--budget",
        "16",
        "--initial",
        "6",
        "--workers",
        "1",
        "--quiet",
        "--progress",
        "never",
        "--out",
    ];
    args.push(path_str(out));
    args.extend_from_slice(extra);
    krigopt_timed(&args, &[], LIMIT)
}

fn points(out: &Path) -> Vec<(Vec<f64>, Value)> {
    journal_results(out)
        .into_iter()
        .map(|r| {
            let x = krigopt_tests::floats(&r["x"]);
            (x, r["status"].clone())
        })
        .collect()
}

#[test]
fn a_worker_declaring_an_integer_and_a_log_input_is_asked_only_valid_points() {
    if !have("python3") {
        eprintln!("SKIPPED: python3 is not installed");
        return;
    }
    let dir = scratch_dir("declared-typed");
    let out = dir.join("typed");
    let o = run(&out, &[]);
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let pts = points(&out);
    assert_eq!(pts.len(), 16);
    let mut below_1e2 = 0;
    for (x, status) in &pts {
        assert_eq!(x.len(), 3, "{x:?}");
        assert!(
            x[0].fract() == 0.0 && (1.0..=8.0).contains(&x[0]),
            "order {} is not a whole number in 1..8",
            x[0]
        );
        assert!((1e-3..=10.0).contains(&x[1]), "gain {}", x[1]);
        assert!((-2.0..=2.0).contains(&x[2]), "x {}", x[2]);
        assert_eq!(status, "ok", "{x:?}");
        below_1e2 += usize::from(x[1] < 1e-2);
    }
    // On a log scale a quarter of [1e-3, 10]'s unit interval lies below 1e-2 (on a linear one,
    // 0.09 %, so two such points of 16 would have odds of about 1e-4): the design spreads over
    // decades, and the search reaches the optimum's decade.
    assert!(below_1e2 >= 2, "{below_1e2} of 16 gains below 1e-2");

    // The same worker declaring only its boxes (an older worker, which rounds the order
    // itself): the run is as before, continuous everywhere, so fractional orders are asked.
    let plain = dir.join("plain");
    let o = run(&plain, &["--set", "typed=false"]);
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let pts = points(&plain);
    assert_eq!(pts.len(), 16);
    let fractional = pts.iter().filter(|(x, _)| x[0].fract() != 0.0).count();
    assert!(fractional >= 14, "{fractional} of 16 orders fractional");
    assert!(pts.iter().all(|(_, s)| s == "ok"));
}

#[test]
fn a_problem_file_refines_a_declared_integer_and_cannot_loosen_it() {
    if !have("python3") {
        return;
    }
    let dir = scratch_dir("declared-refine");
    let cfg = dir.join("problem.toml");
    std::fs::write(
        &cfg,
        "[[problem.inputs]]\nname = \"order\"\nlower = 3\nupper = 6\n\n\
         [[problem.inputs]]\nname = \"x\"\nfixed = 0.5\n",
    )
    .unwrap();
    let out = dir.join("run");
    let o = run(&out, &["--config", path_str(&cfg)]);
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    for (x, status) in points(&out) {
        assert!(x[0].fract() == 0.0 && (3.0..=6.0).contains(&x[0]), "{x:?}");
        assert_eq!(x[2], 0.5, "{x:?}");
        assert_eq!(status, "ok");
    }
    std::fs::write(
        &cfg,
        "[[problem.inputs]]\nname = \"order\"\ntype = \"continuous\"\n",
    )
    .unwrap();
    let o = run(&dir.join("loose"), &["--config", path_str(&cfg)]);
    assert_eq!(o.status.code(), Some(2), "{}", describe(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("'order'") && err.contains("declares it integer"),
        "{err}"
    );
}

/// The example C plugin with its description edited to type two inputs (x1 integer in -5..5,
/// x2 in [0.01, 5] on a log scale, x3 plain in [0.01, 5]): `plugin info` shows the keys as the
/// plugin wrote them, and a run asks only whole x1 and spreads x2 over its decades.
#[test]
fn a_plugin_describing_an_integer_and_a_log_input_is_asked_only_valid_points() {
    let dir = scratch_dir("declared-plugin");
    let src =
        std::fs::read_to_string(krigopt_tests::workspace_root().join("examples/c_plugin/cquad.c"))
            .expect("cquad.c");
    let plain = r#""%s{\"name\":\"x%d\",\"lower\":-5,\"upper\":5}",
                              i ? "," : "", i + 1);"#;
    let typed = r#""%s{\"name\":\"x%d\",\"lower\":%s,\"upper\":5%s}",
                              i ? "," : "", i + 1, i == 0 ? "-5" : "0.01",
                              i == 0 ? ",\"type\":\"integer\"" : i == 1 ? ",\"scale\":\"log\"" : "");"#;
    assert!(
        src.contains(plain),
        "cquad.c's input format changed; update this test"
    );
    let Some(so) =
        krigopt_tests::compile_c_plugin(&dir, "libtyped_cquad.so", &src.replace(plain, typed))
    else {
        return;
    };
    let info = krigopt_timed(&["plugin", "info", path_str(&so)], &[], LIMIT);
    assert_eq!(info.status.code(), Some(0), "{}", describe(&info));
    let doc = krigopt_tests::stdout_json(&info);
    assert_eq!(doc["problem"]["inputs"][0]["type"], "integer", "{doc}");
    assert_eq!(doc["problem"]["inputs"][1]["scale"], "log", "{doc}");

    let out = dir.join("run");
    let o = krigopt_timed(
        &[
            "run",
            "--plugin",
            path_str(&so),
            "--budget",
            "16",
            "--initial",
            "6",
            "--quiet",
            "--progress",
            "never",
            "--out",
            path_str(&out),
        ],
        &[],
        LIMIT,
    );
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let pts = points(&out);
    assert_eq!(pts.len(), 16);
    let mut low = 0;
    for (x, status) in &pts {
        assert!(
            x[0].fract() == 0.0 && (-5.0..=5.0).contains(&x[0]),
            "x1 {}",
            x[0]
        );
        assert!(
            (0.01..=5.0).contains(&x[1]) && (0.01..=5.0).contains(&x[2]),
            "{x:?}"
        );
        assert_eq!(status, "ok");
        low += usize::from(x[1] < 0.1);
    }
    // Below 0.1 lies 37 % of x2's log axis and 1.8 % of its linear one.
    assert!(low >= 2, "{low} of 16 x2 values below 0.1");
}
