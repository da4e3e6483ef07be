//! `krigopt reproduce all` in quick mode (2 runs, 60 evaluations of 2 realizations, 20 SLHD
//! points): every table has all its rows, every figure is a well-formed, titled SVG, a rerun
//! reuses every stored run and writes the same tables, a stored run equals what
//! `krigopt run --plugin microgrid` does with the same flags and seed (both go through the
//! plugin; this pins the reproduction's own run loop to `run`'s bit for bit), and without the
//! plugin the command exits 2 naming where it looked.

use krigopt_tests::{
    describe, krigopt_bin, krigopt_microgrid as krigopt_with_plugins, microgrid_command,
    plugin_cdylib, scratch_dir,
};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Instant;

const QUICK: [&str; 12] = [
    "--runs",
    "2",
    "--budget",
    "60",
    "--initial",
    "20",
    "--repeats",
    "2",
    "--realizations",
    "10",
    "--workers",
    "2",
];

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Data rows of a Markdown table (lines starting with '|', minus header and separator).
fn md_rows(text: &str) -> Vec<&str> {
    let lines: Vec<&str> = text.lines().filter(|l| l.starts_with('|')).collect();
    lines.into_iter().skip(2).collect()
}

fn check_svg(path: &Path, title: &str) {
    let svg = read(path);
    let name = path.display();
    assert!(svg.starts_with("<svg"), "{name} does not start with <svg");
    assert!(svg.trim_end().ends_with("</svg>"), "{name} is not closed");
    assert_eq!(
        svg.matches("<svg").count(),
        svg.matches("</svg>").count(),
        "{name}: unbalanced <svg> elements"
    );
    assert!(svg.contains(title), "{name} has no title '{title}'");
    // A data line: a path of at least two segments, stroked, not filled (krigopt-report draws
    // series as `<path d="M…L…L…" fill="none" stroke=…>`).
    let lines = svg
        .split("<path d=\"M")
        .skip(1)
        .filter(|p| {
            let d = p.split('"').next().unwrap_or("");
            d.matches('L').count() >= 2 && p.contains("fill=\"none\" stroke=")
        })
        .count();
    assert!(lines >= 1, "{name} draws no line");
}

#[test]
fn quick_reproduction_writes_complete_tables_and_figures_and_resumes() {
    let out = scratch_dir("reproduce-quick");
    let out_s = out.to_str().expect("utf-8 path").to_string();
    let mut args = vec!["reproduce", "all", "--out", &out_s];
    args.extend(QUICK);
    // Build the binary and the plugin before timing the reproduction itself.
    let _ = (krigopt_bin(), plugin_cdylib("krigopt-microgrid"));
    let started = Instant::now();
    let first = krigopt_with_plugins(&args);
    let first_time = started.elapsed().as_secs_f64();
    assert!(first.status.success(), "{}", describe(&first));
    let summary: serde_json::Value =
        serde_json::from_slice(&first.stdout).expect("summary JSON on stdout");
    assert_eq!(summary["runs"], 28, "7 optimizers x 2 controllers x 2 runs");
    assert_eq!(summary["runs_computed"], 28);
    eprintln!("quick reproduction: {first_time:.1} s");

    let t2 = read(&out.join("table2.md"));
    assert_eq!(md_rows(&t2).len(), 14, "{t2}");
    for label in [
        "Exponential",
        "Gaussian",
        "Linear",
        "Sphere",
        "Spline",
        "GA",
        "krigopt default",
    ] {
        assert_eq!(
            md_rows(&t2)
                .iter()
                .filter(|r| r.starts_with(&format!("| {label}")))
                .count(),
            2,
            "{label} PID and FOPID rows in\n{t2}"
        );
    }
    let csv = read(&out.join("table2.csv"));
    let header: Vec<&str> = csv.lines().next().unwrap_or("").split(',').collect();
    for col in [
        "optimizer",
        "controller",
        "J_min",
        "mean",
        "std",
        "paper_J_min",
        "paper_mean",
        "paper_std",
    ] {
        assert!(header.contains(&col), "table2.csv lacks {col}: {header:?}");
    }
    assert_eq!(csv.lines().count(), 15, "{csv}");
    // The paper's spline FOPID values sit beside ours.
    assert!(
        csv.contains("Spline,fopid,2,") && csv.contains(",0.00382,0.00604,0.0023"),
        "{csv}"
    );
    assert_eq!(md_rows(&read(&out.join("table3.md"))).len(), 14);
    assert_eq!(read(&out.join("table3.csv")).lines().count(), 15);
    assert_eq!(
        md_rows(&read(&out.join("table4.md"))).len(),
        16,
        "8 parameters x 2"
    );
    assert_eq!(read(&out.join("table4.csv")).lines().count(), 17);
    let claims = read(&out.join("claims.md"));
    assert!(
        claims.contains("switching transients") && claims.contains("Table 4"),
        "{claims}"
    );

    for n in 4..=13 {
        check_svg(&out.join(format!("fig{n:02}.svg")), &format!("Fig. {n} —"));
    }

    // A rerun reuses every stored run and reproduces the tables exactly.
    let second = krigopt_with_plugins(&args);
    assert!(second.status.success(), "{}", describe(&second));
    let summary: serde_json::Value = serde_json::from_slice(&second.stdout).expect("JSON");
    assert_eq!(summary["runs_computed"], 0, "{}", describe(&second));
    assert_eq!(read(&out.join("table2.csv")), csv);

    // The stored spline PID run, seed 1, equals `krigopt run` through the plugin.
    let run_out = out.join("krigopt-run");
    let run_s = run_out.to_str().expect("utf-8").to_string();
    let run = krigopt_with_plugins(&[
        "run",
        "--plugin",
        "microgrid",
        "--set",
        "controller=pid",
        "--strategy",
        "candidate",
        "--preset",
        "paper",
        "--correlation",
        "spline",
        "--initial",
        "20",
        "--budget",
        "60",
        "--repeats",
        "2",
        "--seed",
        "1",
        "--workers",
        "2",
        // The reproduction asks one point per step, as the paper's method does (the default
        // batch follows --workers).
        "--batch",
        "1",
        "--out",
        &run_s,
        "--quiet",
        "--progress",
        "never",
    ]);
    assert!(run.status.success(), "{}", describe(&run));
    let via_run: serde_json::Value = serde_json::from_slice(&run.stdout).expect("summary");
    let stored: serde_json::Value =
        serde_json::from_str(&read(&out.join("runs/spline/pid/seed001.json"))).expect("run JSON");
    assert_eq!(via_run["best"]["y"], stored["best_y"], "best J differs");
    assert_eq!(via_run["best"]["x"], stored["best_x"], "best x differs");

    // Usage errors exit 2 and name the flag.
    let bad = krigopt_with_plugins(&[
        "reproduce",
        "all",
        "--set",
        "controller=pid",
        "--out",
        &out_s,
    ]);
    assert_eq!(bad.status.code(), Some(2), "{}", describe(&bad));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--controllers"));
    let _ = std::fs::remove_dir_all(&out);
}

/// A reproduction killed mid-way keeps its finished runs; the rerun computes only the rest.
#[test]
fn killed_reproduction_resumes_from_its_finished_runs() {
    let out = scratch_dir("reproduce-kill");
    let out_s = out.to_str().expect("utf-8 path").to_string();
    let args = [
        "reproduce",
        "table4",
        "--controllers",
        "pid",
        "--runs",
        "4",
        "--budget",
        "60",
        "--initial",
        "20",
        "--repeats",
        "2",
        "--realizations",
        "10",
        "--workers",
        "1",
        "--out",
        &out_s,
    ];
    let mut child = microgrid_command(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start krigopt");
    let runs_dir = out.join("runs/spline/pid");
    let finished = || -> usize {
        std::fs::read_dir(&runs_dir)
            .map(|d| {
                d.filter_map(Result::ok)
                    .filter(|e| e.path().extension().is_some_and(|x| x == "json"))
                    .count()
            })
            .unwrap_or(0)
    };
    let deadline = Instant::now() + std::time::Duration::from_secs(60);
    while finished() == 0 && Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
    let kept = finished();
    assert!(kept >= 1, "no run finished before the deadline");
    let again = krigopt_with_plugins(&args);
    assert!(again.status.success(), "{}", describe(&again));
    let summary: serde_json::Value = serde_json::from_slice(&again.stdout).expect("JSON");
    assert_eq!(summary["runs"], 4);
    assert_eq!(summary["runs_computed"], 4 - kept as u64, "kept {kept}");
    assert_eq!(md_rows(&read(&out.join("table4.md"))).len(), 8);
    let _ = std::fs::remove_dir_all(&out);
}

/// Without the plugin (a copy of the binary in a folder of its own, no KRIGOPT_PLUGIN_PATH), the
/// reproduction stops before any work with exit 2, saying which file it looked for and where,
/// as `run --plugin microgrid` does.
#[test]
fn a_missing_plugin_is_a_usage_error_naming_the_search() {
    let dir = scratch_dir("reproduce-noplugin");
    let bin = dir.join("krigopt");
    std::fs::copy(krigopt_bin(), &bin).expect("copy the binary");
    let out_dir = dir.join("out");
    let out = Command::new(&bin)
        .args(["reproduce", "table2", "--runs", "1", "--out"])
        .arg(&out_dir)
        .env_remove("KRIGOPT_PLUGIN_PATH")
        .stdin(Stdio::null())
        .output()
        .expect("run krigopt");
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("libkrigopt_microgrid.so") && err.contains(dir.to_str().expect("utf-8")),
        "{err}"
    );
    assert!(!out_dir.exists(), "the command wrote before failing");
    let run = Command::new(&bin)
        .args(["run", "--plugin", "microgrid", "--budget", "2", "--quiet"])
        .env_remove("KRIGOPT_PLUGIN_PATH")
        .current_dir(&dir)
        .stdin(Stdio::null())
        .output()
        .expect("run krigopt");
    assert_eq!(run.status.code(), Some(2), "{}", describe(&run));
    assert!(
        String::from_utf8_lossy(&run.stderr).contains(dir.to_str().expect("utf-8")),
        "run searches the same folders: {}",
        describe(&run)
    );
    let _ = std::fs::remove_dir_all(&dir);
}
