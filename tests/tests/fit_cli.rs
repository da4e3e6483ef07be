//! `krigopt fit` end to end: the real binary against the DACE reference values, and every kind
//! of bad input named in the issue (exit status 2 with a message that locates the problem).

use krigopt_tests::{describe, floats, krigopt, scratch_dir, workspace_root};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn reference(name: &str) -> Value {
    let path = workspace_root().join("engine/tests/data/dace").join(name);
    serde_json::from_str(&std::fs::read_to_string(path).expect("reference file")).unwrap()
}

fn rows(v: &Value) -> Vec<Vec<f64>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect()
}

/// Writes the reference set's training and test sites as CSV files; returns their paths.
fn write_set(dir: &Path, set: &Value) -> (PathBuf, PathBuf) {
    let s = rows(&set["S"]);
    let y = floats(&set["Y"]);
    let d = s[0].len();
    let names: Vec<String> = (1..=d).map(|k| format!("x{k}")).collect();
    let mut train = format!("{},y\n", names.join(","));
    for (row, yi) in s.iter().zip(&y) {
        let cells: Vec<String> = row.iter().map(|v| v.to_string()).collect();
        train.push_str(&format!("{},{yi}\n", cells.join(",")));
    }
    let mut predict = format!("{}\n", names.join(","));
    for row in rows(&set["X_test"]) {
        let cells: Vec<String> = row.iter().map(|v| v.to_string()).collect();
        predict.push_str(&format!("{}\n", cells.join(",")));
    }
    let (tp, pp) = (dir.join("train.csv"), dir.join("predict.csv"));
    std::fs::write(&tp, train).unwrap();
    std::fs::write(&pp, predict).unwrap();
    (tp, pp)
}

fn case<'a>(set: &'a Value, regr: &str, corr: &str) -> &'a Value {
    set["cases"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["regr"] == regr && c["corr"] == corr)
        .expect("case")
}

fn parse_prediction(out: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut lines = out.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let data = lines
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    (header, data)
}

#[test]
fn fixed_theta_prediction_matches_dace() {
    let dir = scratch_dir("fit-fixed");
    let set = reference("dace_b_sinquad5_d5_n50.json");
    let (train, predict) = write_set(&dir, &set);
    let c = case(&set, "regpoly2", "corrspline");
    let out = krigopt(&[
        "fit",
        "--train",
        train.to_str().unwrap(),
        "--predict",
        predict.to_str().unwrap(),
        "--regression",
        "quadratic",
        "--correlation",
        "spline",
        "--theta",
        "0.3,0.5,0.7,0.9,1.1",
    ]);
    assert!(out.status.success(), "{}", describe(&out));
    let (header, data) = parse_prediction(&String::from_utf8_lossy(&out.stdout));
    assert_eq!(header, ["x1", "x2", "x3", "x4", "x5", "y", "mse", "std"]);
    let y_ref = floats(&c["fixed"]["y_pred"]);
    let mse_ref = floats(&c["fixed"]["mse"]);
    let ys = floats(&set["Y"]);
    let spread =
        ys.iter().cloned().fold(f64::MIN, f64::max) - ys.iter().cloned().fold(f64::MAX, f64::min);
    let mse_scale = mse_ref.iter().cloned().fold(0.0, f64::max);
    assert_eq!(data.len(), y_ref.len());
    for (i, row) in data.iter().enumerate() {
        assert!(
            (row[5] - y_ref[i]).abs() < 1e-10 * spread,
            "y[{i}] {} vs {}",
            row[5],
            y_ref[i]
        );
        assert!((row[6] - mse_ref[i]).abs() < 1e-10 * mse_scale, "mse[{i}]");
        assert_eq!(
            row[7],
            row[6].max(0.0).sqrt(),
            "std[{i}] is the root of mse"
        );
    }
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("psi"), "{stderr}");
}

#[test]
fn fitted_theta_matches_dace_and_out_file_is_written() {
    let dir = scratch_dir("fit-fitted");
    let set = reference("dace_a_branin_d2_n20.json");
    let (train, predict) = write_set(&dir, &set);
    let out_csv = dir.join("pred.csv");
    let out = krigopt(&[
        "fit",
        "--train",
        train.to_str().unwrap(),
        "--predict",
        predict.to_str().unwrap(),
        "--correlation",
        "gauss",
        // DACE's search (the default is the gradient search since issue 16).
        "--optimizer",
        "boxmin",
        "--theta0",
        "1",
        "--lower",
        "1e-3",
        "--upper",
        "1e2",
        "--out",
        out_csv.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", describe(&out));
    assert!(
        out.stdout.is_empty(),
        "prediction goes to --out, not stdout"
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    let theta_line = stderr
        .lines()
        .find(|l| l.starts_with("theta"))
        .expect("theta line");
    let theta: Vec<f64> = theta_line
        .split('=')
        .nth(1)
        .unwrap()
        .split(',')
        .map(|v| v.trim().parse().unwrap())
        .collect();
    let theta_ref = floats(&case(&set, "regpoly0", "corrgauss")["fitted"]["theta"]);
    for (a, b) in theta.iter().zip(&theta_ref) {
        assert!((a - b).abs() < 1e-8 * b, "theta {theta:?} vs {theta_ref:?}");
    }
    let (_, data) = parse_prediction(&std::fs::read_to_string(&out_csv).unwrap());
    assert_eq!(data.len(), 30);
}

#[test]
fn one_and_two_threads_write_identical_predictions() {
    // The 5-D reference set: boxmin pairs many evaluations there, so the paired search and the
    // split predictions and formatting are all exercised.
    let dir = scratch_dir("fit-threads");
    let set = reference("dace_b_sinquad5_d5_n50.json");
    let (train, _) = write_set(&dir, &set);
    // 700 prediction sites (more than one block of 256, so the predictions are split too):
    // midpoints and thirds between pairs of training sites.
    let s = rows(&set["S"]);
    let mut text = format!(
        "{}\n",
        (1..=s[0].len())
            .map(|k| format!("x{k}"))
            .collect::<Vec<_>>()
            .join(",")
    );
    for i in 0..700 {
        let (a, b) = (&s[i % s.len()], &s[(i * 7 + 3) % s.len()]);
        let w = [0.5, 1.0 / 3.0][i % 2];
        let cells: Vec<String> = a
            .iter()
            .zip(b)
            .map(|(p, q)| (w * p + (1.0 - w) * q).to_string())
            .collect();
        text.push_str(&(cells.join(",") + "\n"));
    }
    let predict = dir.join("predict700.csv");
    std::fs::write(&predict, text).unwrap();
    let mut outputs = Vec::new();
    for threads in ["1", "2"] {
        let out_csv = dir.join(format!("pred{threads}.csv"));
        let out = krigopt(&[
            "fit",
            "--train",
            train.to_str().unwrap(),
            "--predict",
            predict.to_str().unwrap(),
            "--threads",
            threads,
            "--out",
            out_csv.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", describe(&out));
        let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
        let theta = stderr
            .lines()
            .find(|l| l.starts_with("theta"))
            .map(str::to_owned);
        outputs.push((std::fs::read(&out_csv).unwrap(), theta));
    }
    assert!(outputs[0].1.is_some());
    assert_eq!(outputs[0].1, outputs[1].1, "theta");
    assert!(outputs[0].0 == outputs[1].0, "prediction files differ");
}

/// Runs `fit` on the given training and predict texts (written to a scratch folder) and flags.
fn fit_on(
    tag: &str,
    train: impl AsRef<[u8]>,
    predict: &str,
    flags: &[&str],
) -> std::process::Output {
    let dir = scratch_dir(tag);
    let (tp, pp) = (dir.join("train.csv"), dir.join("predict.csv"));
    std::fs::write(&tp, train).unwrap();
    std::fs::write(&pp, predict).unwrap();
    let mut args = vec![
        "fit",
        "--train",
        tp.to_str().unwrap(),
        "--predict",
        pp.to_str().unwrap(),
    ];
    args.extend_from_slice(flags);
    krigopt(&args)
}

/// [`fit_on`], expecting exit 2; returns stderr.
fn fit_error(tag: &str, train: impl AsRef<[u8]>, predict: &str, flags: &[&str]) -> String {
    let out = fit_on(tag, train, predict, flags);
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// [`fit_on`], expecting success; returns stdout and stderr.
fn fit_ok(tag: &str, train: &str, predict: &str, flags: &[&str]) -> (String, String) {
    let out = fit_on(tag, train, predict, flags);
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

const GOOD: &str = "a,b,y\n0,0,1\n1,0,2\n0,1,3\n1,1,5\n0.5,0.2,2\n";
const PRED: &str = "a,b\n0.3,0.3\n";

/// A predict file with the true values gets them back beside the predictions (`y_true`), and
/// the RMSE on stderr is the one those columns give.
#[test]
fn the_output_keeps_the_true_values_beside_the_predictions() {
    let pred = "a,b,y\n0.3,0.3,2.0\n0.7,0.1,2.1\n0.9,0.9,4.6\n";
    let (out, err) = fit_ok("truth", GOOD, pred, &[]);
    let mut lines = out.lines();
    assert_eq!(lines.next(), Some("a,b,y,mse,std,y_true"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    assert_eq!(
        rows.iter().map(|r| r[5]).collect::<Vec<_>>(),
        [2.0, 2.1, 4.6]
    );
    let rmse = (rows.iter().map(|r| (r[2] - r[5]).powi(2)).sum::<f64>() / 3.0).sqrt();
    let printed: f64 = err
        .lines()
        .find_map(|l| l.strip_prefix("rmse against column 'y' = "))
        .expect("an rmse line")
        .parse()
        .unwrap();
    assert!(
        (printed - rmse).abs() <= 1e-12 * rmse.max(1e-300),
        "{printed} vs {rmse}"
    );
}

#[test]
fn ragged_csv_names_file_and_line() {
    let e = fit_error("ragged", "a,b,y\n0,0,1\n1,0\n0,1,3\n", PRED, &[]);
    assert!(
        e.contains("train.csv:3:") && e.contains("2 cells") && e.contains("3 columns"),
        "{e}"
    );
}

#[test]
fn nan_and_non_numeric_cells_name_line_and_column() {
    let e = fit_error("nan", "a,b,y\n0,0,1\n1,nan,2\n0,1,3\n", PRED, &[]);
    assert!(
        e.contains("train.csv:3:") && e.contains("column 2 ('b')"),
        "{e}"
    );
    let e = fit_error("text", "a,b,y\n0,0,1\n1,0,2\n0,1,abc\n", PRED, &[]);
    assert!(
        e.contains("train.csv:4:") && e.contains("'abc' is not a number"),
        "{e}"
    );
    let e = fit_error("pred-bad", GOOD, "a,b\n0.3,x\n", &[]);
    assert!(e.contains("predict.csv:2:"), "{e}");
}

#[test]
fn too_few_rows_for_the_regression() {
    let e = fit_error("few", GOOD, PRED, &["--regression", "quadratic"]);
    assert!(
        e.contains("5 data row(s)") && e.contains("at least 6"),
        "{e}"
    );
}

#[test]
fn duplicate_sites_name_both_lines() {
    let e = fit_error("dup", "a,b,y\n0,0,1\n1,0,2\n0,0,3\n1,1,5\n", PRED, &[]);
    assert!(
        e.contains("lines 2 and 4") && e.contains("duplicate"),
        "{e}"
    );
}

#[test]
fn theta_of_wrong_length_and_reversed_bounds_name_the_flag() {
    let e = fit_error("theta-len", GOOD, PRED, &["--theta", "1,2,3"]);
    assert!(e.contains("--theta has 3 values"), "{e}");
    let e = fit_error("bounds", GOOD, PRED, &["--lower", "1,5", "--upper", "2,3"]);
    assert!(
        e.contains("--lower value 2") && e.contains("--upper value 2"),
        "{e}"
    );
    let e = fit_error("theta-text", GOOD, PRED, &["--theta", "1,x"]);
    assert!(e.contains("--theta"), "{e}");
    let e = fit_error("pred-cols", GOOD, "a,c\n0.3,0.3\n", &[]);
    assert!(e.contains("column 2 is 'c'"), "{e}");
}

#[test]
fn expg_exponent_beyond_two_is_rejected_naming_the_flag() {
    // Above 2 the generalised exponential is not a correlation (R is not positive definite on
    // scattered sites); DACE documents 0 < p ≤ 2 without checking it. The library's
    // non-positive-definite error itself is tested in `kriging::fit` (no valid input reaches it
    // through the CLI any more).
    let e = fit_error(
        "expg-fixed",
        GOOD,
        PRED,
        &["--correlation", "expg", "--theta", "1,3"],
    );
    assert!(
        e.contains("--theta") && e.contains("exponent") && e.contains("(0, 2]"),
        "{e}"
    );
    let e = fit_error(
        "expg-upper",
        GOOD,
        PRED,
        &["--correlation", "expg", "--upper", "10"],
    );
    assert!(e.contains("--upper") && e.contains("exponent"), "{e}");
    assert!(!e.contains("panicked"), "{e}");
}

#[test]
fn expg_search_keeps_the_exponent_in_its_domain() {
    // The default upper bound of the exponent is 2, not theta's 1e2.
    let mut train = String::from("a,b,y\n");
    for i in 0..30 {
        let (a, b) = ((i as f64 * 0.618034) % 1.0, (i as f64 * 0.414214) % 1.0);
        train.push_str(&format!("{a},{b},{}\n", (6.0 * a).sin() + b));
    }
    let (_, err) = fit_ok(
        "fit-expg",
        &train,
        PRED,
        &["--correlation", "expg", "--theta0", "1,1.9"],
    );
    let theta: Vec<f64> = err
        .lines()
        .find_map(|l| l.strip_prefix("theta  = "))
        .expect("theta line")
        .split(", ")
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(theta.len(), 3, "{err}");
    assert!(theta[2] > 0.0 && theta[2] <= 2.0, "exponent {}", theta[2]);
}

#[test]
fn values_too_large_to_normalise_name_the_column() {
    let e = fit_error(
        "huge-x",
        "a,b,y\n0,0,1\n1e308,0,2\n1.7e308,1,3\n",
        PRED,
        &[],
    );
    assert!(
        e.contains("train.csv") && e.contains("column 1 ('a')") && e.contains("too large"),
        "{e}"
    );
    let e = fit_error(
        "huge-y",
        "a,b,y\n0,0,1e308\n1,0,1.5e308\n0,1,3\n",
        PRED,
        &[],
    );
    assert!(
        e.contains("column 3 ('y')") && e.contains("too large"),
        "{e}"
    );
}

#[test]
fn header_problems_are_named() {
    let e = fit_error("dup-header", "a,a,y\n0,0,1\n1,0,2\n0,1,3\n", PRED, &[]);
    assert!(
        e.contains("train.csv:1:") && e.contains("columns 1 and 2") && e.contains("'a'"),
        "{e}"
    );
    let e = fit_error("cr-only", "a,b,y\r0,0,1\r1,0,2\r0,1,3\r", PRED, &[]);
    assert!(e.contains("carriage return"), "{e}");
    // A byte-order mark is not part of the first column's name, in either file.
    let bom = format!("\u{feff}{GOOD}");
    let (out, _) = fit_ok("bom", &bom, &format!("\u{feff}{PRED}"), &[]);
    assert!(out.starts_with("a,b,y,mse,std\n"), "{out}");
    fit_ok("bom-train", &bom, PRED, &[]);
}

#[test]
fn non_utf8_file_names_the_line() {
    let e = fit_error("latin1", b"a,b,y\n0,0,1\n1,0,2\n0,1,3 \xe9\n", PRED, &[]);
    assert!(e.contains("train.csv:4:") && e.contains("UTF-8"), "{e}");
}

#[test]
fn flag_combinations_and_negative_values_are_usage_errors() {
    let e = fit_error(
        "nugget-theta",
        GOOD,
        PRED,
        &["--nugget", "fit", "--theta", "1"],
    );
    assert!(e.contains("--nugget fit") && e.contains("--theta"), "{e}");
    // A negative value after a space is the flag's value, not an unknown flag.
    let e = fit_error("negative", GOOD, PRED, &["--lower", "-1"]);
    assert!(e.contains("--lower value 1 is -1"), "{e}");
    // Too few rows: the regression's own minimum, not the two sites every fit needs.
    let e = fit_error(
        "one-row",
        "a,b,y\n0,0,1\n",
        PRED,
        &["--regression", "linear"],
    );
    assert!(
        e.contains("1 data row(s)") && e.contains("at least 3"),
        "{e}"
    );
}

#[test]
fn constant_column_under_a_linear_trend_is_named() {
    let e = fit_error(
        "const-col",
        "a,b,y\n0,5,1\n1,5,2\n0.3,5,3\n0.7,5,5\n",
        "a,b\n0.3,5\n",
        &["--regression", "linear"],
    );
    assert!(e.contains("'b'") && e.contains("constant"), "{e}");
}

#[test]
fn unwritable_out_fails_before_the_fit_and_failures_leave_no_file() {
    let dir = scratch_dir("out-missing");
    let missing = dir.join("no-such-folder").join("o.csv");
    let e = fit_error("out-bad", GOOD, PRED, &["--out", missing.to_str().unwrap()]);
    assert!(e.contains("--out") && e.contains("cannot create"), "{e}");
    let out = dir.join("o.csv");
    fit_error(
        "out-removed",
        "a,b,y\n0,0,1\n1,nan,2\n0,1,3\n",
        PRED,
        &["--out", out.to_str().unwrap()],
    );
    assert!(!out.exists(), "a failed fit left {}", out.display());
}

#[test]
fn nearly_coincident_sites_give_a_warning() {
    // Two sites 1e-9 apart with different y: R is numerically singular, the GLS explodes.
    let train = "a,b,y\n0,0,1\n1,0,2\n0,1,3\n1,1,5\n0.5,0.2,2\n0.5,0.200000001,-2\n";
    let (_, err) = fit_ok("near-dup", train, PRED, &["--theta", "1"]);
    assert!(
        err.contains("warning") && err.contains("nearly singular"),
        "{err}"
    );
    let (_, err) = fit_ok("healthy", GOOD, PRED, &["--theta", "1"]);
    assert!(!err.contains("warning"), "{err}");
}

/// `--nugget replicates`: the variance column is read (default name `y_var`, or
/// `--y-var-column`), is not an input, and makes the predictions at the sites smooth the data;
/// a missing column and a variance column without the mode are usage errors naming them.
#[test]
fn replicate_variances_are_read_and_smooth_the_data() {
    // A smooth function of two inputs on a grid, with alternating errors of ±0.3 and the
    // variance 0.09 that such errors have.
    let mut train = String::from("a,b,y,y_var\n");
    let mut truth = Vec::new();
    for i in 0..6 {
        for j in 0..6 {
            let (a, b) = (i as f64 / 5.0, j as f64 / 5.0);
            let t = (2.0 * a).sin() + b;
            let e = if (i + j) % 2 == 0 { 0.3 } else { -0.3 };
            train.push_str(&format!("{a},{b},{},0.09\n", t + e));
            truth.push((a, b, t, t + e));
        }
    }
    let predict: String = std::iter::once("a,b\n".to_string())
        .chain(truth.iter().map(|(a, b, _, _)| format!("{a},{b}\n")))
        .collect();
    let (stdout, stderr) = fit_ok(
        "fit-replicates",
        &train,
        &predict,
        &["--nugget", "replicates"],
    );
    assert!(stderr.contains("2 inputs"), "{stderr}");
    let (_, rows) = parse_prediction(&stdout);
    let err = |k: usize| {
        (rows
            .iter()
            .zip(&truth)
            .map(|(r, t)| (r[2] - if k == 0 { t.2 } else { t.3 }).powi(2))
            .sum::<f64>()
            / rows.len() as f64)
            .sqrt()
    };
    // Nearer the truth than the noisy data are: not an interpolation.
    assert!(err(0) < 0.5 * 0.3, "rmse to the truth {}", err(0));
    assert!(err(1) > 0.15, "rmse to the data {}", err(1));
    let renamed = train.replacen("y_var", "v", 1);
    let e = fit_error(
        "fit-replicates-missing",
        &renamed,
        &predict,
        &["--nugget", "replicates"],
    );
    assert!(e.contains("'y_var'") && e.contains("--y-var-column"), "{e}");
    let (stdout, _) = fit_ok(
        "fit-replicates-named",
        &renamed,
        &predict,
        &["--nugget", "replicates", "--y-var-column", "v"],
    );
    assert_eq!(parse_prediction(&stdout).1.len(), 36);
    let e = fit_error(
        "fit-var-without-mode",
        &renamed,
        &predict,
        &["--y-var-column", "v"],
    );
    assert!(e.contains("--nugget replicates"), "{e}");
}
