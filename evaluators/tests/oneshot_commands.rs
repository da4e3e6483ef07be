//! The `--exec-oneshot` host: the shell example and commands that fail in every way.

use krigopt_evaluators::oneshot::{parse_output, OneshotConfig, OneshotFactory};
use krigopt_evaluators::protocol::EvaluateResult;
use krigopt_evaluators::{EvalContext, EvalError, EvaluatorFactory, Input};
use std::path::Path;
use std::time::{Duration, Instant};

fn inputs(n: usize) -> Vec<Input> {
    (0..n)
        .map(|i| Input {
            name: format!("x{i}"),
            lower: -2.0,
            upper: 3.0,
            ..Default::default()
        })
        .collect()
}

fn factory(cmd: &str, n: usize) -> OneshotFactory {
    OneshotFactory::new(OneshotConfig::new(cmd, inputs(n))).unwrap()
}

fn eval(f: &OneshotFactory, x: &[f64]) -> Result<Vec<f64>, EvalError> {
    f.evaluate(
        x,
        1,
        &EvalContext {
            trial: 3,
            replicate: 1,
        },
    )
}

fn failed(r: Result<Vec<f64>, EvalError>) -> String {
    match r {
        Err(EvalError::Failed(m)) => m,
        other => panic!("expected Failed, got {other:?}"),
    }
}

#[test]
fn the_shell_example_computes_its_function() {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/shell_oneshot/eval.sh");
    let f = factory(&format!("sh '{}'", script.display()), 3);
    assert_eq!(f.problem().outputs, vec!["y".to_string()]);
    let mut e = f.create().unwrap();
    for x in [[1.5, -0.2, 1.0], [0.0, 0.0, 0.0], [2.999, -1.999, 1e-3]] {
        let want: f64 = x.iter().map(|v| (v - 1.0) * (v - 1.0)).sum();
        let y = e.evaluate(&x, 7).unwrap();
        assert!(
            (y[0] - want).abs() <= 1e-12 * want.max(1.0),
            "{x:?}: {} vs {want}",
            y[0]
        );
    }
}

#[test]
fn stdin_and_environment_carry_the_trial() {
    let f = factory(
        r#"python3 -c 'import json,sys; d=json.loads(sys.stdin.readline()); print(d["x"][0] + 10*d["trial"] + 100*d["replicate"] + 1000*d["seed"])' 2>/dev/null || echo "$KRIGOPT_X" | awk -F, -v t="$KRIGOPT_TRIAL" -v r="$KRIGOPT_REPLICATE" -v s="$KRIGOPT_SEED" '{print $1 + 10*t + 100*r + 1000*s}'"#,
        2,
    );
    assert_eq!(eval(&f, &[0.5, 0.0]).unwrap(), vec![1130.5]);
    let f = factory(
        r#"cat >/dev/null; echo "$KRIGOPT_TRIAL $KRIGOPT_X" >&2; echo $KRIGOPT_TRIAL"#,
        2,
    );
    assert_eq!(eval(&f, &[0.5, 0.25]).unwrap(), vec![3.0]);
}

#[test]
fn object_outputs_map_to_named_observations() {
    let mut cfg = OneshotConfig::new(
        r#"echo '{"status":"ok","y":2.5,"outputs":{"cost":4,"other":1}}'"#,
        inputs(1),
    );
    cfg.outputs = Some(vec!["J".into(), "cost".into(), "absent".into()]);
    let f = OneshotFactory::new(cfg).unwrap();
    let y = eval(&f, &[0.0]).unwrap();
    assert_eq!(&y[..2], &[2.5, 4.0]);
    assert!(y[2].is_nan());
    let f = factory(
        r#"echo '{"status":"failed","message":"mesh did not converge"}'"#,
        1,
    );
    assert_eq!(failed(eval(&f, &[0.0])), "mesh did not converge");
}

#[test]
fn failing_commands_report_status_and_stderr() {
    let f = factory(
        "echo 'reading deck' >&2; echo 'fatal: no licence' >&2; exit 4",
        1,
    );
    let m = failed(eval(&f, &[0.0]));
    assert!(
        m.contains("exited with status 4") && m.contains("fatal: no licence"),
        "{m}"
    );

    let f = factory("echo 'Segfault ahead' >&2; kill -SEGV $$", 1);
    let m = failed(eval(&f, &[0.0]));
    assert!(
        m.contains("signal 11") && m.contains("Segfault ahead"),
        "{m}"
    );

    let f = factory("echo hello world; echo 'oops' >&2", 1);
    let m = failed(eval(&f, &[0.0]));
    assert!(
        m.contains("unparsable") && m.contains("hello world") && m.contains("oops"),
        "{m}"
    );

    let f = factory("true", 1);
    assert!(failed(eval(&f, &[0.0])).contains("printed nothing"));

    let f = factory("echo nan", 1);
    assert!(failed(eval(&f, &[0.0])).contains("non-finite"));

    let f = factory("no-such-krigopt-program-xyz", 1);
    let m = failed(eval(&f, &[0.0]));
    assert!(m.contains("127") && m.contains("not found"), "{m}");

    let err = eval(&f, &[0.0, 1.0]).unwrap_err();
    assert!(
        matches!(&err, EvalError::Failed(m) if m.contains("x has 2 values")),
        "{err:?}"
    );
}

#[test]
fn chatter_before_the_answer_is_tolerated() {
    let f = factory(
        "echo 'solver v1.2 starting'; echo 'iterations: 40'; echo 3.25",
        1,
    );
    assert_eq!(eval(&f, &[0.0]).unwrap(), vec![3.25]);
    assert_eq!(
        parse_output("  1e-3 \n").unwrap(),
        EvaluateResult::Ok {
            y: 1e-3,
            outputs: Default::default()
        }
    );
    assert!(parse_output("[1,2]").is_err());
}

fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(s) => {
            s.rsplit(')')
                .next()
                .and_then(|r| r.split_whitespace().next())
                != Some("Z")
        }
        Err(_) => false,
    }
}

#[test]
fn a_timeout_kills_the_whole_process_group() {
    let dir = std::env::temp_dir().join(format!("krigopt-oneshot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let pidfile = dir.join("bg.pid");
    let mut cfg = OneshotConfig::new(
        format!(
            "sleep 60 & echo $! > '{}'; sleep 60; echo 1",
            pidfile.display()
        ),
        inputs(1),
    );
    cfg.timeout = Some(Duration::from_millis(300));
    let f = OneshotFactory::new(cfg).unwrap();
    let t = Instant::now();
    match eval(&f, &[0.0]) {
        Err(EvalError::Timeout(s)) => assert_eq!(s, 0.3),
        other => panic!("expected a timeout, got {other:?}"),
    }
    assert!(t.elapsed() < Duration::from_secs(15), "{:?}", t.elapsed());
    let bg: u32 = std::fs::read_to_string(&pidfile)
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(2);
    while alive(bg) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!alive(bg), "background child {bg} survived the timeout");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn leftover_background_processes_do_not_block_a_finished_evaluation() {
    // The command answers but leaves a child holding stdout open; the group kill ends it.
    let f = factory("sleep 30 & echo 2.5", 1);
    let t = Instant::now();
    assert_eq!(eval(&f, &[0.0]).unwrap(), vec![2.5]);
    assert!(t.elapsed() < Duration::from_secs(15), "{:?}", t.elapsed());
}

#[test]
fn configuration_errors_are_caught_up_front() {
    assert!(OneshotFactory::new(OneshotConfig::new("  ", inputs(1))).is_err());
    assert!(OneshotFactory::new(OneshotConfig::new("true", vec![])).is_err());
    let bad = vec![Input {
        name: "a".into(),
        lower: 1.0,
        upper: 0.0,
        ..Default::default()
    }];
    let e = OneshotFactory::new(OneshotConfig::new("true", bad))
        .err()
        .unwrap();
    assert!(e.contains("bounds"), "{e}");
}

#[test]
fn a_long_input_to_a_command_that_does_not_read_still_times_out() {
    let mut cfg = OneshotConfig::new("exec sleep 30", inputs(20_000));
    cfg.timeout = Some(Duration::from_millis(300));
    let f = OneshotFactory::new(cfg).unwrap();
    let x = vec![0.123456789; 20_000];
    let t = Instant::now();
    let r = eval(&f, &x);
    assert!(matches!(r, Err(EvalError::Timeout(_))), "{r:?}");
    assert!(t.elapsed() < Duration::from_secs(15), "{:?}", t.elapsed());
}
