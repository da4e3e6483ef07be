//! `report.html` in a real browser: headless Chromium lays the page out and runs its
//! self-check script, and every figure must have a drawn size and every table rows. `.ci/run`
//! installs Chromium from Debian's packages and sets `KRIGOPT_REQUIRE_BROWSER=1`; without a
//! browser and without that variable the test says so and passes.

use krigopt_tests::{describe, krigopt_timed, scratch_dir};
use std::path::Path;
use std::process::Command;
use std::time::Duration;

fn chromium() -> Option<String> {
    for name in ["chromium", "chromium-browser", "google-chrome"] {
        let ok = Command::new(name)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success());
        if ok {
            return Some(name.to_string());
        }
    }
    None
}

/// The `data-rendered` attribute the page's script sets: `id:WxH` per figure, `id:rows` per
/// table.
fn rendered(browser: &str, page: &Path, profile: &Path) -> String {
    let out = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--virtual-time-budget=5000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg("--dump-dom")
        .arg(format!("file://{}", page.display()))
        .output()
        .expect("run the browser");
    let dom = String::from_utf8_lossy(&out.stdout);
    let start = dom
        .find("data-rendered=\"")
        .unwrap_or_else(|| panic!("the page's check did not run:\n{dom}"));
    let rest = &dom[start + 15..];
    rest[..rest.find('"').unwrap_or(0)].to_string()
}

fn check(summary: &str, figures: &[&str], tables: &[(&str, usize)]) {
    let items: Vec<(&str, &str)> = summary
        .split_whitespace()
        .filter_map(|i| i.split_once(':'))
        .collect();
    for fig in figures {
        let (_, size) = items
            .iter()
            .find(|(id, _)| id == fig)
            .unwrap_or_else(|| panic!("figure {fig} missing: {summary}"));
        let (w, h) = size.split_once('x').expect("WxH");
        let (w, h): (f64, f64) = (w.parse().expect("w"), h.parse().expect("h"));
        assert!(w > 100.0 && h > 100.0, "{fig} drawn {w}x{h}: {summary}");
    }
    for (table, min_rows) in tables {
        let (_, rows) = items
            .iter()
            .find(|(id, _)| id == table)
            .unwrap_or_else(|| panic!("table {table} missing: {summary}"));
        let rows: usize = rows.parse().expect("rows");
        assert!(
            rows >= *min_rows,
            "table {table} has {rows} rows: {summary}"
        );
    }
}

#[test]
fn run_and_serve_reports_render_in_a_browser() {
    let Some(browser) = chromium() else {
        assert!(
            std::env::var_os("KRIGOPT_REQUIRE_BROWSER").is_none(),
            "KRIGOPT_REQUIRE_BROWSER is set but no Chromium was found"
        );
        eprintln!("no Chromium on this machine: report.html not checked in a browser");
        return;
    };
    let dir = scratch_dir("report-browser");
    let run = dir.join("run");
    let out = krigopt_timed(
        &[
            "run",
            "--builtin",
            "hartmann6",
            "--budget",
            "40",
            "--quiet",
            "--out",
            run.to_str().expect("utf-8"),
        ],
        &[],
        Duration::from_secs(120),
    );
    assert!(out.status.success(), "{}", describe(&out));
    let summary = rendered(&browser, &run.join("report.html"), &dir.join("profile"));
    check(
        &summary,
        &["fig-convergence", "fig-importance", "fig-slices"],
        &[("best", 8), ("facts", 8), ("trials", 11)],
    );
    // A serve session with --out writes the same report.
    let session = dir.join("serve");
    let script =         "import json,subprocess,sys\n\
         p=subprocess.Popen([sys.argv[1],'serve','--space','examples/python_serve_driver/space.toml','--budget','20','--quiet','--out',sys.argv[2]],stdin=subprocess.PIPE,stdout=subprocess.PIPE,text=True)\n\
         def call(i,m,params):\n p.stdin.write(json.dumps({'jsonrpc':'2.0','id':i,'method':m,'params':params})+'\\n');p.stdin.flush();return json.loads(p.stdout.readline())['result']\n\
         i=0\n\
         while True:\n i+=1\n r=call(i,'ask',{'n':1})\n if not r['trials']: break\n t=r['trials'][0];x=t['x']\n call(i+1000,'tell',{'trial':t['trial'],'y':sum((v-0.3)**2 for v in x)})\n\
         p.stdin.close();sys.exit(p.wait())\n";
    let py = std::env::var("KRIGOPT_PYTHON").unwrap_or_else(|_| "python3".into());
    let status = Command::new(py)
        .arg("-c")
        .arg(script)
        .arg(krigopt_tests::krigopt_bin())
        .arg(&session)
        .current_dir(krigopt_tests::workspace_root())
        .status()
        .expect("run the driver");
    assert!(status.success(), "the serve driver failed");
    let summary = rendered(&browser, &session.join("report.html"), &dir.join("profile"));
    check(
        &summary,
        &["fig-convergence", "fig-importance", "fig-slices"],
        &[("best", 3), ("facts", 8), ("trials", 11)],
    );
    let _ = std::fs::remove_dir_all(&dir);
}
