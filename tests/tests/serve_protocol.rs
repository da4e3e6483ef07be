//! `krigopt serve` end to end: the real binary driven over its stdin/stdout as docs/protocol.md
//! describes. Every read has a time limit, so a server that hangs fails its test instead of
//! blocking the suite.

use krigopt_tests::{
    describe, double_exact_seeds, krigopt, krigopt_bin, plugin_cdylib, scratch_dir,
};
use serde_json::{json, Value};
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Longest wait for one response (a debug build fitting a model is well under a second).
const LINE_TIMEOUT: Duration = Duration::from_secs(60);

/// A running `krigopt serve` with its stdout read on a thread (lines arrive on a channel) and
/// its stderr drained on another.
struct Serve {
    child: Child,
    stdin: Option<ChildStdin>,
    lines: Receiver<String>,
    stderr: Arc<Mutex<String>>,
    next_id: i64,
}

impl Serve {
    fn start(args: &[&str]) -> Serve {
        let mut child = Command::new(krigopt_bin())
            .arg("serve")
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn krigopt serve");
        let stdout = child.stdout.take().expect("stdout");
        let mut err = child.stderr.take().expect("stderr");
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let stderr = Arc::new(Mutex::new(String::new()));
        let sink = Arc::clone(&stderr);
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while let Ok(n) = err.read(&mut buf) {
                if n == 0 {
                    break;
                }
                sink.lock()
                    .unwrap()
                    .push_str(&String::from_utf8_lossy(&buf[..n]));
            }
        });
        Serve {
            stdin: child.stdin.take(),
            child,
            lines: rx,
            stderr,
            next_id: 1,
        }
    }

    fn stderr(&self) -> String {
        self.stderr.lock().unwrap().clone()
    }

    fn send_bytes(&mut self, bytes: &[u8]) {
        let stdin = self.stdin.as_mut().expect("stdin open");
        stdin.write_all(bytes).expect("write to server");
        stdin.flush().expect("flush");
    }

    fn send_raw(&mut self, line: &str) {
        self.send_bytes(format!("{line}\n").as_bytes());
    }

    fn recv(&mut self) -> Value {
        match self.lines.recv_timeout(LINE_TIMEOUT) {
            Ok(line) => serde_json::from_str(&line)
                .unwrap_or_else(|e| panic!("not JSON from the server ({e}): {line}")),
            Err(e) => panic!(
                "no response within {LINE_TIMEOUT:?} ({e}); stderr:\n{}",
                self.stderr()
            ),
        }
    }

    /// Sends a request and returns the response line as the server wrote it.
    fn call_raw(&mut self, method: &str, params: Value) -> String {
        let id = self.next_id;
        self.next_id += 1;
        let req = json!({"jsonrpc": "2.0", "id": id, "method": method, "params": params});
        self.send_raw(&req.to_string());
        self.lines.recv_timeout(LINE_TIMEOUT).unwrap_or_else(|e| {
            panic!(
                "no response within {LINE_TIMEOUT:?} ({e}); stderr:\n{}",
                self.stderr()
            )
        })
    }

    /// Sends a request and returns the whole response (checking its id).
    fn call(&mut self, method: &str, params: Value) -> Value {
        let id = self.next_id;
        self.next_id += 1;
        let req = json!({"jsonrpc": "2.0", "id": id, "method": method, "params": params});
        self.send_raw(&req.to_string());
        let resp = self.recv();
        assert_eq!(resp["jsonrpc"], "2.0", "{resp}");
        assert_eq!(resp["id"], id, "{resp}");
        resp
    }

    fn ok(&mut self, method: &str, params: Value) -> Value {
        let resp = self.call(method, params.clone());
        assert!(
            resp.get("error").is_none(),
            "{method} {params} failed: {resp}"
        );
        resp["result"].clone()
    }

    /// The error object of a request that must fail with `code`.
    fn err(&mut self, method: &str, params: Value, code: i64) -> Value {
        let resp = self.call(method, params.clone());
        let e = resp["error"].clone();
        assert_eq!(e["code"], code, "{method} {params}: {resp}");
        assert!(
            e["message"].as_str().is_some_and(|m| !m.is_empty()),
            "{resp}"
        );
        e
    }

    /// Closes stdin and waits for the exit (killing after a time limit).
    fn finish(mut self) -> (ExitStatus, String) {
        drop(self.stdin.take());
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            if let Some(status) = self.child.try_wait().expect("wait") {
                // Let the stderr thread catch up with the last lines.
                std::thread::sleep(Duration::from_millis(50));
                return (status, self.stderr());
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                panic!("server did not exit after EOF; stderr:\n{}", self.stderr());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Serve {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn branin(x: &[f64]) -> f64 {
    use std::f64::consts::PI;
    let (a, b, c) = (1.0, 5.1 / (4.0 * PI * PI), 5.0 / PI);
    let (r, s, t) = (6.0, 10.0, 1.0 / (8.0 * PI));
    a * (x[1] - b * x[0] * x[0] + c * x[0] - r).powi(2) + s * (1.0 - t) * x[0].cos() + s
}

/// A `--space` file with branin's box.
fn branin_space(dir: &Path) -> PathBuf {
    let p = dir.join("space.toml");
    std::fs::write(
        &p,
        "[[problem.inputs]]\nname = \"x0\"\nlower = -5.0\nupper = 10.0\n\n\
         [[problem.inputs]]\nname = \"x1\"\nlower = 0.0\nupper = 15.0\n",
    )
    .unwrap();
    p
}

fn xs(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// Starts `serve --space` on branin's box with extra args.
fn serve_branin(tag: &str, extra: &[&str]) -> (Serve, krigopt_tests::Scratch) {
    let dir = scratch_dir(tag);
    let space = branin_space(&dir);
    let mut args = vec!["--space", space.to_str().unwrap()];
    args.extend_from_slice(extra);
    (Serve::start(&args), dir)
}

/// Asks one point at a time and tells branin's value, `count` times; returns the points.
fn ask_tell_loop(s: &mut Serve, count: usize) -> Vec<Vec<f64>> {
    let mut out = Vec::new();
    for _ in 0..count {
        let r = s.ok("ask", json!({"n": 1}));
        let t = &r["trials"][0];
        let x = xs(&t["x"]);
        s.ok("tell", json!({"trial": t["trial"], "y": branin(&x)}));
        out.push(x);
    }
    out
}

/// `initialize` describes the space as the problem model does: each input's type, levels,
/// scale and fixed value as the `--space` file gave them, and the direction; and every point
/// asked obeys that description (checked against the file's values, not the server's echo).
#[test]
fn initialize_echoes_each_inputs_typing_and_the_direction() {
    let dir = scratch_dir("serve-typing");
    let space = dir.join("space.toml");
    std::fs::write(
        &space,
        "[[problem.inputs]]\nname = \"n\"\ntype = \"integer\"\nlower = 1\nupper = 16\n\
         scale = \"log\"\n\n\
         [[problem.inputs]]\nname = \"k\"\ntype = \"ordinal\"\nlevels = [0.5, 1.0, 3.0]\n\n\
         [[problem.inputs]]\nname = \"w\"\nlower = 0.0\nupper = 1.0\nfixed = 0.25\n\n\
         [[problem.inputs]]\nname = \"a\"\nlower = -1.0\nupper = 1.0\n",
    )
    .unwrap();
    for (extra, direction) in [(None, "minimize"), (Some("--maximize"), "maximize")] {
        let mut args = vec!["--space", space.to_str().unwrap(), "--budget", "12"];
        args.extend(extra);
        let mut s = Serve::start(&args);
        let init = s.ok("initialize", json!({}));
        assert_eq!(
            init["problem"]["inputs"],
            json!([
                {"name": "n", "lower": 1.0, "upper": 16.0, "type": "integer", "scale": "log"},
                {"name": "k", "lower": 0.5, "upper": 3.0, "type": "ordinal",
                 "levels": [0.5, 1.0, 3.0]},
                {"name": "w", "lower": 0.0, "upper": 1.0, "fixed": 0.25},
                {"name": "a", "lower": -1.0, "upper": 1.0},
            ]),
            "{init}"
        );
        assert_eq!(init["problem"]["direction"], direction, "{init}");
        let asked = s.ok("ask", json!({"n": 12}));
        for t in asked["trials"].as_array().unwrap() {
            let x = xs(&t["x"]);
            assert_eq!(x.len(), 4, "{t}");
            assert!(x[0].fract() == 0.0 && (1.0..=16.0).contains(&x[0]), "{t}");
            assert!([0.5, 1.0, 3.0].contains(&x[1]), "{t}");
            assert_eq!(x[2], 0.25, "{t}");
            assert!((-1.0..=1.0).contains(&x[3]), "{t}");
        }
        s.finish();
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sample_session_of_the_protocol() {
    let (mut s, _dir) = serve_branin("serve-sample", &["--budget", "40"]);
    let init = s.ok(
        "initialize",
        json!({"protocol": {"versions": [1]}, "client": {"name": "test", "version": "0"}}),
    );
    assert_eq!(init["protocol"]["version"], 1);
    assert_eq!(init["engine"]["name"], "krigopt");
    assert!(init["engine"]["version"].is_string());
    assert_eq!(
        init["problem"]["inputs"],
        json!([{"name":"x0","lower":-5.0,"upper":10.0},{"name":"x1","lower":0.0,"upper":15.0}])
    );
    assert_eq!(init["budget"], 40);
    assert_eq!(init["strategy"], "candidate");
    assert_eq!(init["seed"], 1);

    let asked = s.ok("ask", json!({"n": 2}));
    assert_eq!(asked["done"], false);
    let trials = asked["trials"].as_array().unwrap();
    assert_eq!(trials.len(), 2);
    for (i, t) in trials.iter().enumerate() {
        assert_eq!(t["trial"], i as u64);
        let x = xs(&t["x"]);
        assert!(
            (-5.0..=10.0).contains(&x[0]) && (0.0..=15.0).contains(&x[1]),
            "{t}"
        );
        assert!(t["seed"].is_u64(), "{t}");
    }
    let told = s.ok("tell", json!({"trial": 1, "y": 12.5}));
    assert_eq!(
        told,
        json!({"accepted": 1, "evaluations": 1, "pending": 1,
               "best": {"trial": 1, "x": trials[1]["x"], "y": 12.5}})
    );
    let e = s.err("tell", json!({"trial": 9, "y": 1.0}), -32002);
    assert_eq!(e["message"], "unknown trial 9: trials 0..1 were asked");

    s.ok("shutdown", json!({}));
    let (status, stderr) = s.finish();
    assert_eq!(status.code(), Some(0), "{stderr}");
    assert!(stderr.contains("best y = 12.5"), "{stderr}");
}

#[test]
fn every_error_code_and_the_server_reads_on() {
    let (mut s, dir) = serve_branin("serve-errors", &["--budget", "20"]);
    let alive = |s: &mut Serve| {
        let st = s.ok("status", json!({}));
        assert!(st["evaluations"].is_u64(), "{st}");
    };

    // -32700: not JSON (id null), over-long lines, invalid UTF-8.
    for bad in [
        "{not json",
        "{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"ask\"",
    ] {
        s.send_raw(bad);
        let r = s.recv();
        assert_eq!(r["error"]["code"], -32700, "{r}");
        assert_eq!(r["id"], Value::Null, "{r}");
        alive(&mut s);
    }
    let long = format!(
        "{{\"jsonrpc\":\"2.0\",\"id\":5,\"method\":\"status\",\"params\":{{\"pad\":\"{}\"}}}}",
        "a".repeat(1 << 20)
    );
    s.send_raw(&long);
    let r = s.recv();
    assert_eq!(r["error"]["code"], -32700, "{r}");
    assert!(
        r["error"]["message"].as_str().unwrap().contains("exceeds"),
        "{r}"
    );
    alive(&mut s);
    s.send_bytes(b"{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"\xff\"}\n");
    assert_eq!(s.recv()["error"]["code"], -32700);
    alive(&mut s);

    // -32600: valid JSON that is not a request (the id is echoed when it could be read).
    for (bad, id) in [
        ("[1,2]", Value::Null),
        ("42", Value::Null),
        ("{\"jsonrpc\":\"2.0\",\"id\":3}", json!(3)),
        ("{\"id\":4,\"method\":\"ask\"}", json!(4)),
        ("{\"jsonrpc\":\"2.0\",\"id\":5,\"method\":7}", json!(5)),
        (
            "{\"jsonrpc\":\"2.0\",\"id\":6,\"method\":\"ask\",\"params\":3}",
            json!(6),
        ),
        ("{\"jsonrpc\":\"2.0\",\"method\":\"ask\"}", Value::Null),
    ] {
        s.send_raw(bad);
        let r = s.recv();
        assert_eq!(r["error"]["code"], -32600, "{bad} -> {r}");
        assert_eq!(r["id"], id, "{bad} -> {r}");
        alive(&mut s);
    }

    // -32601: unknown methods; evaluate without --plugin.
    s.err("frobnicate", json!({}), -32601);
    let e = s.err("evaluate", json!({"trial": 0, "x": [0, 0]}), -32601);
    assert!(e["message"].as_str().unwrap().contains("--plugin"), "{e}");

    // -32602: the message names the field and says expected vs found.
    let e = s.err("ask", json!({"n": 0}), -32602);
    assert!(e["message"].as_str().unwrap().starts_with("n:"), "{e}");
    let e = s.err("ask", json!({"n": "two"}), -32602);
    assert!(e["message"].as_str().unwrap().contains("n"), "{e}");
    let e = s.err("ask", json!({"count": 2}), -32602);
    assert!(e["message"].as_str().unwrap().contains("count"), "{e}");
    let e = s.err("ask", json!([2]), -32602);
    assert!(e["message"].as_str().unwrap().contains("params"), "{e}");
    let e = s.err("tell", json!({"x": [1.0], "y": 1.0}), -32602);
    assert_eq!(e["message"], "x has 1 values, the problem has 2 inputs");
    let e = s.err("tell", json!({"x": [1.0, 99.0], "y": 1.0}), -32602);
    assert!(
        e["message"].as_str().unwrap().contains("outside [0, 15]"),
        "{e}"
    );
    let asked = s.ok("ask", json!({"n": 2}));
    let e = s.err("tell", json!({"trial": 0}), -32602);
    assert!(
        e["message"].as_str().unwrap().starts_with("y: missing"),
        "{e}"
    );
    let e = s.err(
        "tell",
        json!({"trial": 0, "y": 1, "status": "maybe"}),
        -32602,
    );
    assert!(e["message"].as_str().unwrap().contains("\"maybe\""), "{e}");
    let e = s.err("tell", json!({"trial": 0, "yy": 1}), -32602);
    assert!(e["message"].as_str().unwrap().contains("yy"), "{e}");
    let e = s.err("tell", json!({"trial": "zero", "y": 1}), -32602);
    assert!(e["message"].as_str().unwrap().starts_with("trial"), "{e}");
    let e = s.err("tell", json!({"y": 1}), -32602);
    assert!(
        e["message"].as_str().unwrap().starts_with("trial: missing"),
        "{e}"
    );
    let e = s.err(
        "tell",
        json!({"results": [{"trial": 0, "y": 1}, {"trial": 1, "y": "high"}]}),
        -32602,
    );
    assert!(
        e["message"].as_str().unwrap().starts_with("results[1].y"),
        "{e}"
    );
    let e = s.err("tell", json!({"trial": 0, "x": [0.0, 0.0], "y": 1}), -32602);
    assert!(
        e["message"]
            .as_str()
            .unwrap()
            .starts_with("x: expected trial 0"),
        "{e}"
    );
    s.err("checkpoint", json!({}), -32602);
    s.err("initialize", json!({"protocol": {"versions": "1"}}), -32602);
    // All or nothing: nothing of the bad batch above was recorded.
    assert_eq!(s.ok("status", json!({}))["evaluations"], 0);

    // -32001: no common protocol version.
    let e = s.err(
        "initialize",
        json!({"protocol": {"versions": [2, 3]}}),
        -32001,
    );
    assert_eq!(e["data"], json!({"supported": [1]}));

    // -32002 / -32003.
    s.err("tell", json!({"trial": 7, "y": 1.0}), -32002);
    let e = s.err(
        "tell",
        json!({"results": [{"trial": 0, "y": 1}, {"trial": 8, "y": 2}]}),
        -32002,
    );
    assert!(
        e["message"]
            .as_str()
            .unwrap()
            .starts_with("results[1]: unknown trial 8"),
        "{e}"
    );
    let e = s.err(
        "tell",
        json!({"results": [{"trial": 0, "y": 1}, 5]}),
        -32602,
    );
    assert!(
        e["message"]
            .as_str()
            .unwrap()
            .starts_with("results[1]: expected an object"),
        "{e}"
    );
    s.ok("tell", json!({"trial": 0, "y": 3.0}));
    let e = s.err("tell", json!({"trial": 0, "y": 3.0}), -32003);
    assert_eq!(e["message"], "trial 0 was already told");
    let e = s.err(
        "tell",
        json!({"results": [{"trial": 1, "y": 1}, {"trial": 1, "y": 2}]}),
        -32003,
    );
    assert!(e["message"].as_str().unwrap().contains("twice"), "{e}");

    // -32603: the request is fine but the server cannot write the file.
    let e = s.err(
        "checkpoint",
        json!({"path": dir.join("no/such/folder/state.bin").to_str().unwrap()}),
        -32603,
    );
    assert!(e["message"].as_str().unwrap().contains("state.bin"), "{e}");

    // Still the same session: trial 1 can be told.
    let told = s.ok(
        "tell",
        json!({"trial": 1, "x": asked["trials"][1]["x"], "y": 2.0}),
    );
    assert_eq!(told["evaluations"], 2);
    let (status, stderr) = s.finish();
    assert_eq!(status.code(), Some(0), "{stderr}");
}

#[test]
fn eof_without_shutdown_exits_zero_and_blank_lines_are_skipped() {
    let (mut s, _dir) = serve_branin("serve-eof", &[]);
    s.send_bytes(b"\n\r\n   \n");
    s.send_bytes(b"{\"jsonrpc\":\"2.0\",\"id\":\"a\",\"method\":\"best\"}\r\n");
    let r = s.recv();
    assert_eq!(r["id"], "a");
    assert_eq!(r["result"], Value::Null);
    let (status, _) = s.finish();
    assert_eq!(status.code(), Some(0));
}

#[test]
fn batch_ask_with_pending_points_tell_in_any_order_until_done() {
    let (mut s, _dir) = serve_branin("serve-batch", &["--budget", "14", "--initial", "6"]);
    let st = s.ok("status", json!({}));
    assert_eq!(st["phase"], "initial_design");
    assert_eq!(st["model"], Value::Null);
    assert_eq!(st["budget"], 14);

    let first = s.ok("ask", json!({"n": 4}));
    let ids: Vec<u64> = first["trials"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["trial"].as_u64().unwrap())
        .collect();
    assert_eq!(ids, vec![0, 1, 2, 3]);
    assert_eq!(s.ok("status", json!({}))["pending"], json!([0, 1, 2, 3]));
    let x = |r: &Value, i: usize| xs(&r["trials"][i]["x"]);
    s.ok("tell", json!({"trial": 2, "y": branin(&x(&first, 2))}));
    s.ok("tell", json!({"trial": 0, "y": branin(&x(&first, 0))}));
    // A failure, and a non-finite value without status (also a failure).
    s.ok(
        "tell",
        json!({"trial": 3, "y": null, "status": "failed", "message": "solver diverged"}),
    );
    let told = s.ok("tell", json!({"trial": 1, "y": "nan"}));
    assert_eq!(told["evaluations"], 4);
    assert_eq!(s.ok("status", json!({}))["failed"], 2);

    // Asynchronous: more points while some are pending, told back in a batch out of order.
    let second = s.ok("ask", json!({"n": 4}));
    assert_eq!(second["trials"][0]["trial"], 4);
    assert_eq!(s.ok("status", json!({}))["pending"], json!([4, 5, 6, 7]));
    let results: Vec<Value> = [3usize, 1, 0, 2]
        .iter()
        .map(|&i| {
            json!({"trial": second["trials"][i]["trial"], "y": branin(&x(&second, i)),
                   "outputs": {"ise": 0.5, "other": null}})
        })
        .collect();
    let told = s.ok("tell", json!({"results": results}));
    assert_eq!(told["accepted"], 4);
    assert_eq!(told["pending"], 0);

    // Adaptive phase: a proposal carries a model.
    let third = s.ok("ask", json!({"n": 2}));
    let st = s.ok("status", json!({}));
    assert_eq!(st["phase"], "adaptive");
    let model = &st["model"];
    assert_eq!(model["regression"], "constant", "{st}");
    // The default compares gauss with Matérn 5/2; the status names the one its theta is for.
    assert!(
        model["correlation"] == "gauss" || model["correlation"] == "matern52",
        "{st}"
    );
    assert_eq!(model["theta"].as_array().map(Vec::len), Some(2), "{st}");
    for i in 0..2 {
        s.ok(
            "tell",
            json!({"trial": third["trials"][i]["trial"], "y": branin(&x(&third, i))}),
        );
    }

    // 10 of 14 used: asking 9 gives 4 and done.
    let last = s.ok("ask", json!({"n": 9}));
    assert_eq!(last["trials"].as_array().unwrap().len(), 4, "{last}");
    assert_eq!(last["done"], true);
    let empty = s.ok("ask", json!({}));
    assert_eq!(
        empty,
        json!({"trials": [], "done": true, "reason": "budget"})
    );
    assert_eq!(s.ok("status", json!({}))["phase"], "adaptive");
    for i in 0..4 {
        s.ok(
            "tell",
            json!({"trial": last["trials"][i]["trial"], "y": branin(&x(&last, i))}),
        );
    }
    let st = s.ok("status", json!({}));
    assert_eq!(st["phase"], "done");
    assert_eq!(st["evaluations"], 14);
    let best = s.ok("best", json!({}));
    assert_eq!(best["evaluations"], 14);
    assert!(best["y"].as_f64().unwrap() < 200.0);
    let (status, _) = s.finish();
    assert_eq!(status.code(), Some(0));
}

#[test]
fn warm_start_points_get_the_next_trial_numbers() {
    let (mut s, _dir) = serve_branin("serve-warm", &["--budget", "20"]);
    let told = s.ok("tell", json!({"x": [3.0, 2.5], "y": branin(&[3.0, 2.5])}));
    assert_eq!(told["evaluations"], 1);
    assert_eq!(told["best"]["trial"], 0);
    assert_eq!(told["best"]["x"], json!([3.0, 2.5]));
    let asked = s.ok("ask", json!({}));
    assert_eq!(asked["trials"][0]["trial"], 1);
    // Mixed batch: an asked trial and two new points.
    let told = s.ok(
        "tell",
        json!({"results": [
            {"x": [0.0, 0.0], "y": branin(&[0.0, 0.0])},
            {"trial": 1, "y": 50.0},
            {"x": [9.0, 3.0], "y": null, "status": "failed"},
        ]}),
    );
    assert_eq!(told["accepted"], 3);
    assert_eq!(told["evaluations"], 4);
    let st = s.ok("status", json!({}));
    assert_eq!(st["failed"], 1);
    assert_eq!(s.ok("ask", json!({}))["trials"][0]["trial"], 4);
    let (status, _) = s.finish();
    assert_eq!(status.code(), Some(0));
}

#[test]
fn checkpoint_then_resume_continues_identically() {
    let (mut a, dir) = serve_branin("serve-resume", &["--budget", "30", "--seed", "7"]);
    ask_tell_loop(&mut a, 12);
    let ckpt = dir.join("state.bin");
    let r = a.ok("checkpoint", json!({"path": ckpt.to_str().unwrap()}));
    assert_eq!(r["path"], ckpt.to_str().unwrap());
    let after_a = ask_tell_loop(&mut a, 8);
    let best_a = a.ok("best", json!({}));
    let (status, _) = a.finish();
    assert_eq!(status.code(), Some(0));

    let mut b = Serve::start(&["--resume", ckpt.to_str().unwrap()]);
    let init = b.ok("initialize", json!({}));
    assert_eq!(init["budget"], 30);
    assert_eq!(init["seed"], 7);
    assert_eq!(b.ok("status", json!({}))["evaluations"], 12);
    let after_b = ask_tell_loop(&mut b, 8);
    assert_eq!(
        after_a, after_b,
        "the resumed session proposed other points"
    );
    assert_eq!(b.ok("best", json!({})), best_a);
    let (status, _) = b.finish();
    assert_eq!(status.code(), Some(0));
}

#[test]
fn resume_hands_out_pending_trials_again_and_journals() {
    let dir = scratch_dir("serve-pending");
    let space = branin_space(&dir);
    let out = dir.join("out");
    let mut a = Serve::start(&[
        "--space",
        space.to_str().unwrap(),
        "--budget",
        "10",
        "--out",
        out.to_str().unwrap(),
    ]);
    let asked = a.ok("ask", json!({"n": 3}));
    a.ok("tell", json!({"trial": 1, "y": 4.0}));
    let ckpt = dir.join("state.bin");
    a.ok("checkpoint", json!({"path": ckpt.to_str().unwrap()}));
    let (status, _) = a.finish();
    assert_eq!(status.code(), Some(0));
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["evaluations"], 1);

    // A fresh --out folder that already has a journal is refused.
    let o = krigopt(&[
        "serve",
        "--space",
        space.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", describe(&o));

    let mut b = Serve::start(&[
        "--resume",
        ckpt.to_str().unwrap(),
        "--space",
        space.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    b.ok("tell", json!({"trial": 2, "y": 5.0}));
    let again = b.ok("ask", json!({"n": 2}));
    assert_eq!(again["trials"][0], asked["trials"][0], "{again}");
    assert_eq!(again["trials"][1]["trial"], 3, "{again}");
    b.ok(
        "tell",
        json!({"trial": 0, "y": 6.0, "outputs": {"ise": 0.25}}),
    );
    let (status, _) = b.finish();
    assert_eq!(status.code(), Some(0));
    let journal = std::fs::read_to_string(out.join("journal.jsonl")).unwrap();
    let recs: Vec<Value> = journal
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let trials: Vec<u64> = recs.iter().map(|r| r["trial"].as_u64().unwrap()).collect();
    assert_eq!(trials, vec![1, 2, 0], "{journal}");
    assert!(recs.iter().all(|r| r["kind"] == "result"));
    assert_eq!(recs[2]["outputs"]["ise"], 0.25);
}

#[test]
fn plugin_evaluates_out_of_process_and_finds_branins_minimum() {
    let so = plugin_cdylib("krigopt-testfns");
    let mut s = Serve::start(&[
        "--plugin",
        so.to_str().unwrap(),
        "--set",
        "function=branin",
        "--budget",
        "60",
    ]);
    let init = s.ok("initialize", json!({"protocol": {"versions": [1]}}));
    assert_eq!(init["problem"]["inputs"].as_array().unwrap().len(), 2);
    assert_eq!(init["budget"], 60);
    let pi = std::f64::consts::PI;
    let r = s.ok(
        "evaluate",
        json!({"trial": 0, "replicate": 0, "x": [pi, 2.275], "seed": 5}),
    );
    assert_eq!(r["status"], "ok", "{r}");
    assert!((r["y"].as_f64().unwrap() - 0.397887).abs() < 1e-5, "{r}");
    for x in [[1.25, 7.5], [-3.1, 2.2], [9.9, 14.0]] {
        let r = s.ok("evaluate", json!({"trial": 1, "x": x}));
        let y = r["y"].as_f64().unwrap();
        assert!(
            (y - branin(&x)).abs() <= 1e-12 * branin(&x).abs().max(1.0),
            "{r}"
        );
    }
    let e = s.err(
        "evaluate",
        json!({"trial": 0, "x": [1.0, 2.0, 3.0]}),
        -32602,
    );
    assert_eq!(e["message"], "x has 3 values, the problem has 2 inputs");
    s.err("evaluate", json!({"x": [1.0, 2.0]}), -32602);

    // The whole loop through the server: ask, evaluate, tell.
    loop {
        let asked = s.ok("ask", json!({"n": 1}));
        for t in asked["trials"].as_array().unwrap() {
            let r = s.ok(
                "evaluate",
                json!({"trial": t["trial"], "x": t["x"], "seed": t["seed"]}),
            );
            s.ok("tell", json!({"trial": t["trial"], "y": r["y"]}));
        }
        if asked["done"] == true {
            break;
        }
    }
    let best = s.ok("best", json!({}));
    assert_eq!(best["evaluations"], 60);
    assert!(best["y"].as_f64().unwrap() < 0.5, "{best}");
    let (status, _) = s.finish();
    assert_eq!(status.code(), Some(0));
}

/// The seeds in `ask` results, read from the raw lines as a JavaScript or Go client reads
/// numbers (as doubles), are exact integers below 2^53 and distinct, for the smallest and the
/// largest run seed allowed; a run seed of 2^53 is refused before serving.
#[test]
fn ask_seeds_survive_clients_that_read_numbers_as_doubles() {
    for run_seed in ["1", "9007199254740991"] {
        let (mut s, _dir) = serve_branin("serve-seeds", &["--budget", "30", "--seed", run_seed]);
        let hello = s.call_raw("initialize", json!({"protocol": {"versions": [1]}}));
        assert_eq!(
            double_exact_seeds(&hello),
            [run_seed.parse::<u64>().unwrap()]
        );
        let mut seeds = Vec::new();
        while seeds.len() < 30 {
            let line = s.call_raw("ask", json!({"n": 4}));
            let resp: Value = serde_json::from_str(&line).expect("JSON");
            let trials = resp["result"]["trials"].as_array().expect("trials").clone();
            let found = double_exact_seeds(&line);
            assert_eq!(found.len(), trials.len(), "{line}");
            seeds.extend(found);
            for t in &trials {
                s.ok(
                    "tell",
                    json!({"trial": t["trial"], "y": branin(&xs(&t["x"]))}),
                );
            }
        }
        let distinct: std::collections::HashSet<u64> = seeds.iter().copied().collect();
        assert_eq!(distinct.len(), seeds.len(), "repeated seeds: {seeds:?}");
        s.ok("shutdown", json!({}));
    }
    let dir = scratch_dir("serve-seed-limit");
    let space = branin_space(&dir);
    let o = krigopt(&[
        "serve",
        "--space",
        space.to_str().unwrap(),
        "--seed",
        "9007199254740992",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", describe(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--seed") && err.contains("2^53"), "{err}");
}

#[test]
fn bad_flags_and_files_exit_2_before_serving() {
    let dir = scratch_dir("serve-flags");
    let space = branin_space(&dir);
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[problem]\ninputs = []\n").unwrap();
    let garbage = dir.join("garbage.bin");
    std::fs::write(&garbage, "not a checkpoint").unwrap();
    let cases: Vec<Vec<&str>> = vec![
        vec!["serve"],
        vec!["serve", "--space", "/no/such/space.toml"],
        vec!["serve", "--space", bad.to_str().unwrap()],
        vec!["serve", "--plugin", "/no/such/plugin.so"],
        vec![
            "serve",
            "--space",
            space.to_str().unwrap(),
            "--strategy",
            "magic",
        ],
        vec![
            "serve",
            "--space",
            space.to_str().unwrap(),
            "--initial",
            "9",
            "--budget",
            "5",
        ],
        vec!["serve", "--resume", garbage.to_str().unwrap()],
        vec!["serve", "--space", space.to_str().unwrap(), "--bogus"],
    ];
    for args in cases {
        let o = krigopt(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", describe(&o));
        assert!(!o.stderr.is_empty(), "{args:?}");
        assert!(o.stdout.is_empty(), "{args:?}: {}", describe(&o));
    }
}

/// With `--out`, the state after every ask and tell is in the folder's checkpoint: a server
/// killed mid-session (no `checkpoint` request, no shutdown) resumes with `--resume DIR`,
/// keeping what was told and handing out the pending trial again.
#[test]
fn a_killed_session_resumes_from_its_out_folder() {
    let dir = scratch_dir("serve-killed");
    let space = branin_space(&dir);
    let out = dir.join("out");
    let mut a = Serve::start(&[
        "--space",
        space.to_str().unwrap(),
        "--budget",
        "10",
        "--out",
        out.to_str().unwrap(),
    ]);
    let asked = a.ok("ask", json!({"n": 3}));
    for t in [0, 1] {
        let x = xs(&asked["trials"][t]["x"]);
        a.ok("tell", json!({"trial": t, "y": branin(&x)}));
    }
    a.child.kill().expect("kill -9");
    let _ = a.child.wait();
    assert!(out.join("checkpoint.bin").exists());

    let mut b = Serve::start(&["--resume", out.to_str().unwrap()]);
    let st = b.ok("status", json!({}));
    assert_eq!(st["evaluations"], 2, "{st}");
    assert_eq!(st["pending"], json!([2]), "{st}");
    let again = b.ok("ask", json!({"n": 1}));
    assert_eq!(again["trials"][0], asked["trials"][2], "{again}");
    let x = xs(&again["trials"][0]["x"]);
    b.ok("tell", json!({"trial": 2, "y": branin(&x)}));
    let (status, _) = b.finish();
    assert_eq!(status.code(), Some(0));
    let journal = std::fs::read_to_string(out.join("journal.jsonl")).unwrap();
    let trials: Vec<u64> = journal
        .lines()
        .map(|l| {
            serde_json::from_str::<Value>(l).unwrap()["trial"]
                .as_u64()
                .unwrap()
        })
        .collect();
    assert_eq!(trials, vec![0, 1, 2], "{journal}");
}

/// A `krigopt run` folder is not a serve session folder: serve would overwrite its checkpoint
/// with one `run --resume` cannot read, so it refuses and says what to do.
#[test]
fn a_run_folder_is_not_taken_as_a_serve_folder() {
    let dir = scratch_dir("serve-run-folder");
    let out = krigopt(&[
        "run",
        "--builtin",
        "branin",
        "--budget",
        "6",
        "--initial",
        "4",
        "--out",
        dir.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(out.status.success(), "{}", describe(&out));
    let o = krigopt(&["serve", "--resume", dir.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", describe(&o));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("krigopt run --resume"), "{e}");
}

/// `--resume A --out B`: B must be new or this session's own; another session's folder is
/// refused (its journal and checkpoint would be mixed with this one's), and a new B is made.
#[test]
fn resume_into_another_sessions_folder_is_refused_and_a_new_one_is_made() {
    let dir = scratch_dir("serve-two-sessions");
    let space = branin_space(&dir);
    let (a, b) = (dir.join("a"), dir.join("b"));
    for (out, seed) in [(&a, "1"), (&b, "2")] {
        let mut s = Serve::start(&[
            "--space",
            space.to_str().unwrap(),
            "--budget",
            "10",
            "--seed",
            seed,
            "--out",
            out.to_str().unwrap(),
        ]);
        ask_tell_loop(&mut s, 2);
        let (status, _) = s.finish();
        assert_eq!(status.code(), Some(0));
    }
    let journal_b = std::fs::read(b.join("journal.jsonl")).unwrap();
    let o = krigopt(&[
        "serve",
        "--resume",
        a.to_str().unwrap(),
        "--out",
        b.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", describe(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("another session"));
    assert_eq!(
        std::fs::read(b.join("journal.jsonl")).unwrap(),
        journal_b,
        "b untouched"
    );

    let fresh = dir.join("fresh");
    let mut s = Serve::start(&[
        "--resume",
        a.to_str().unwrap(),
        "--out",
        fresh.to_str().unwrap(),
    ]);
    let st = s.ok("status", json!({}));
    assert_eq!(st["evaluations"], 2, "{st}");
    ask_tell_loop(&mut s, 1);
    let (status, _) = s.finish();
    assert_eq!(status.code(), Some(0));
    assert!(fresh.join("checkpoint.bin").exists());
}

/// `serve --plugin X --isolate` evaluates in a worker process: an aborting plugin fails that
/// `evaluate` and the session goes on.
#[test]
fn serve_isolate_survives_an_aborting_plugin() {
    let so = plugin_cdylib("krigopt-testfns");
    let mut s = Serve::start(&[
        "--plugin",
        so.to_str().unwrap(),
        "--isolate",
        "--set",
        "fault=abort",
        "--set",
        "fault_x0_above=2.5",
        "--budget",
        "10",
    ]);
    let ok = s.ok("evaluate", json!({"trial": 0, "x": [1.0, 2.0], "seed": 1}));
    assert_eq!(ok["status"], "ok", "{ok}");
    let failed = s.ok("evaluate", json!({"trial": 1, "x": [5.0, 2.0], "seed": 1}));
    assert_eq!(failed["status"], "failed", "{failed}");
    let again = s.ok("evaluate", json!({"trial": 2, "x": [0.5, 2.0], "seed": 1}));
    assert_eq!(again["status"], "ok", "{again}");
    let (status, _) = s.finish();
    assert_eq!(status.code(), Some(0));
}

/// A tell may carry its measured noise (docs/protocol.md): `y_var`, or the `replicates`
/// themselves (y their mean, y_var their sample variance over their count). The journal
/// records them; a bad variance, or both fields, is refused naming the field; `best` and
/// `status` give `best_predicted`, null until a noise was measured, then the told point with
/// the lowest smoothed value: a draw far below its neighbours at a point whose truth is
/// poor is the best observation, not the recommendation.
#[test]
fn a_tell_carries_its_noise_and_best_predicted_sees_through_a_lucky_draw() {
    let dir = scratch_dir("serve-noise");
    let space = branin_space(&dir);
    let out = dir.join("out");
    let mut s = Serve::start(&[
        "--space",
        space.to_str().unwrap(),
        "--budget",
        "60",
        "--nugget",
        "replicates",
        "--out",
        out.to_str().unwrap(),
    ]);
    let asked = s.ok("ask", json!({"n": 1}));
    let t0 = asked["trials"][0]["trial"].as_u64().unwrap();
    s.ok("tell", json!({"trial": t0, "y": 50.0}));
    assert_eq!(s.ok("best", json!({}))["best_predicted"], Value::Null);
    assert_eq!(s.ok("status", json!({}))["best_predicted"], Value::Null);
    // Errors name the field; nothing is recorded.
    let asked = s.ok("ask", json!({"n": 1}));
    let t1 = asked["trials"][0]["trial"].clone();
    let e = s.err(
        "tell",
        json!({"trial": t1, "y": 1.0, "y_var": -1.0}),
        -32602,
    );
    assert!(e["message"].as_str().unwrap().contains("y_var"), "{e}");
    let e = s.err(
        "tell",
        json!({"trial": t1, "replicates": [1.0, 2.0], "y_var": 0.1}),
        -32602,
    );
    assert!(e["message"].as_str().unwrap().contains("not both"), "{e}");
    let e = s.err("tell", json!({"trial": t1, "replicates": []}), -32602);
    assert!(e["message"].as_str().unwrap().contains("replicates"), "{e}");
    // Replicates: y is their mean.
    s.ok(
        "tell",
        json!({"trial": t1, "replicates": [10.0, 12.0, 14.0]}),
    );
    // The rest of the budget: branin plus a deterministic ±1 "noise" as three replicates,
    // told with y_var; one warm-start point far from every minimum gets a lucky draw.
    let mut k = 0u64;
    loop {
        let r = s.ok("ask", json!({"n": 1}));
        let Some(t) = r["trials"].as_array().and_then(|a| a.first()).cloned() else {
            break;
        };
        let x = xs(&t["x"]);
        let f = branin(&x);
        k += 1;
        let shift = if k % 2 == 0 { 0.5 } else { -0.5 };
        let reps = [f + shift - 1.0, f + shift, f + shift + 1.0];
        if k == 30 {
            // The lucky draw: at a point where branin is 81, replicates with mean -30 and
            // sample sd 46 (y_var 700): 4 standard errors below the truth.
            let lucky = [2.0, 12.0];
            let truth = branin(&lucky);
            assert!(truth > 80.0, "{truth}");
            s.ok(
                "tell",
                json!({"x": lucky, "replicates": [-80.0, -20.0, 10.0]}),
            );
        }
        s.ok("tell", json!({"trial": t["trial"], "replicates": reps}));
        if r["done"] == true {
            break;
        }
    }
    let best = s.ok("best", json!({}));
    assert_eq!(best["y"], -30.0, "{best}");
    let p = &best["best_predicted"];
    let px = xs(&p["x"]);
    assert!(
        branin(&px) < 5.0,
        "best_predicted {p} has branin {} (the lucky draw's point has {})",
        branin(&px),
        branin(&[2.0, 12.0])
    );
    assert!(p["y_predicted"].as_f64().unwrap() > -30.0, "{p}");
    assert_eq!(s.ok("status", json!({}))["best_predicted"], *p);
    s.ok("shutdown", json!({}));
    let (status, stderr) = s.finish();
    assert_eq!(status.code(), Some(0), "{stderr}");
    let journal = std::fs::read_to_string(out.join("journal.jsonl")).unwrap();
    let recs: Vec<Value> = journal
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .filter(|r: &Value| r["kind"] == "result")
        .collect();
    // Trial t1's record: mean 12, sample sd 2, y_var = 4/3, three replicates.
    let r1 = recs.iter().find(|r| r["trial"] == t1).unwrap();
    assert_eq!(r1["y"], 12.0, "{r1}");
    assert_eq!(r1["y_std"], 2.0, "{r1}");
    assert!(
        (r1["y_var"].as_f64().unwrap() - 4.0 / 3.0).abs() < 1e-12,
        "{r1}"
    );
    assert_eq!(r1["replicates"], 3, "{r1}");
    let r0 = recs.iter().find(|r| r["trial"] == t0).unwrap();
    assert!(r0.get("y_var").is_none(), "{r0}");
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["best_predicted"]["trial"], p["trial"], "{summary}");
    let last: Value = serde_json::from_str(journal.lines().last().unwrap()).unwrap();
    assert_eq!(last["kind"], "recommendation", "{last}");
    assert_eq!(last["best_predicted"], *p, "{last}");
}
