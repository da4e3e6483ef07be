//! The kriging engine against the DACE 2.5 reference vectors (`tests/data/dace/`, a copy of
//! `shared/reference/dace/`; see its README for how they were produced with Octave).

use krigopt::kriging::boxmin::StepKind;
use krigopt::kriging::{
    fit, fit_with, Correlation, FitOptions, KrigingSpec, Nugget, Regression, ThetaChoice,
    ThetaSearch, TrainingSet,
};
use serde_json::Value;
use std::path::PathBuf;

fn data_dir() -> PathBuf {
    match std::env::var_os("KRIGOPT_DACE_REFERENCE") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/dace"),
    }
}

struct Set {
    json: Value,
    x: Vec<f64>,
    y: Vec<f64>,
    x_test: Vec<f64>,
    dim: usize,
}

fn load(name: &str) -> Set {
    let path = data_dir().join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let json: Value = serde_json::from_str(&text).unwrap();
    let dim = json["dim"].as_u64().unwrap() as usize;
    let flat = |v: &Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .flat_map(|row| row.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()))
            .collect()
    };
    Set {
        x: flat(&json["S"]),
        y: vec_of(&json["Y"]),
        x_test: flat(&json["X_test"]),
        dim,
        json,
    }
}

fn vec_of(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn matrix_of(v: &Value) -> Vec<Vec<f64>> {
    v.as_array().unwrap().iter().map(vec_of).collect()
}

fn spec_of(case: &Value) -> KrigingSpec {
    KrigingSpec {
        regression: case["regr"].as_str().unwrap().parse().unwrap(),
        correlation: case["corr"].as_str().unwrap().parse().unwrap(),
        nugget: Nugget::Dace,
    }
}

fn rel(a: f64, b: f64, scale: f64) -> f64 {
    (a - b).abs() / scale
}

/// Checks a fitted model against one reference block with the given tolerance.
fn check_block(set: &Set, label: &str, block: &Value, theta: ThetaChoice, tol: f64) {
    let spec = spec_of_label(label);
    let data = TrainingSet::new(&set.x, &set.y, set.dim).unwrap();
    let (model, report) = fit(&data, &spec, &theta).unwrap();
    let spread = set.y.iter().cloned().fold(f64::MIN, f64::max)
        - set.y.iter().cloned().fold(f64::MAX, f64::min);

    let beta = vec_of(&block["beta"]);
    let bscale = beta.iter().map(|b| b.abs()).fold(0.0, f64::max).max(1e-300);
    for (k, (a, b)) in model.gls.beta.iter().zip(&beta).enumerate() {
        assert!(rel(*a, *b, bscale) < tol, "{label}: beta[{k}] {a} vs {b}");
    }
    let gamma = vec_of(&block["gamma"]);
    let gscale = gamma.iter().map(|b| b.abs()).fold(0.0, f64::max);
    for (k, (a, b)) in model.gls.gamma.iter().zip(&gamma).enumerate() {
        assert!(rel(*a, *b, gscale) < tol, "{label}: gamma[{k}] {a} vs {b}");
    }
    let s2 = block["sigma2"].as_f64().unwrap();
    assert!(
        rel(model.sigma2(), s2, s2) < tol,
        "{label}: sigma2 {} vs {s2}",
        model.sigma2()
    );
    let s2n = block["sigma2_normalized"].as_f64().unwrap();
    assert!(
        rel(model.gls.sigma2, s2n, s2n) < tol,
        "{label}: sigma2_normalized"
    );
    let psi = block["psi"].as_f64().unwrap();
    assert!(
        rel(report.psi, psi, psi) < tol,
        "{label}: psi {} vs {psi}",
        report.psi
    );
    let ldr = block["log_det_R"].as_f64().unwrap();
    assert!(
        rel(model.gls.log_det_r, ldr, ldr.abs().max(1.0)) < tol,
        "{label}: log_det_R {} vs {ldr}",
        model.gls.log_det_r
    );

    let n_test = set.x_test.len() / set.dim;
    let mut y = vec![0.0; n_test];
    let mut mse = vec![0.0; n_test];
    model.predict_batch(&set.x_test, &mut y, Some(&mut mse), &mut Default::default());
    let y_ref = vec_of(&block["y_pred"]);
    let mse_ref = vec_of(&block["mse"]);
    let mse_scale = mse_ref.iter().map(|m| m.abs()).fold(0.0, f64::max);
    for i in 0..n_test {
        assert!(
            rel(y[i], y_ref[i], spread) < tol,
            "{label}: y[{i}] {} vs {}",
            y[i],
            y_ref[i]
        );
        assert!(
            rel(mse[i], mse_ref[i], mse_scale) < tol,
            "{label}: mse[{i}] {} vs {}",
            mse[i],
            mse_ref[i]
        );
    }
    check_gradients_by_finite_differences(&model, &set.x_test, set.dim, label);
    // Single-site predictor with gradients (DACE's four-output call).
    let dy_ref = matrix_of(&block["dy"]);
    let dmse_ref = matrix_of(&block["dmse"]);
    let dyscale = dy_ref.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
    let dmscale = dmse_ref
        .iter()
        .flatten()
        .map(|v| v.abs())
        .fold(0.0, f64::max);
    for i in 0..n_test {
        let pt = model.predict_with_gradients(&set.x_test[i * set.dim..(i + 1) * set.dim]);
        assert!(rel(pt.y, y_ref[i], spread) < tol, "{label}: single y[{i}]");
        assert!(
            rel(pt.mse, mse_ref[i], mse_scale) < tol,
            "{label}: single mse[{i}]"
        );
        for k in 0..set.dim {
            if label.ends_with("corrlin") {
                // DACE's corrlin differentiates max(0, 1 − θ|d|) as −θ·sign(d) even where the
                // factor is clipped at zero; krigopt returns the true derivative, checked
                // against finite differences below instead.
                continue;
            }
            assert!(
                rel(pt.dy[k], dy_ref[i][k], dyscale) < tol,
                "{label}: dy[{i}][{k}] {} vs {}",
                pt.dy[k],
                dy_ref[i][k]
            );
            assert!(
                rel(pt.dmse[k], dmse_ref[i][k], dmscale) < tol,
                "{label}: dmse[{i}][{k}] {} vs {}",
                pt.dmse[k],
                dmse_ref[i][k]
            );
        }
    }
}

/// dy and dmse against central differences of the model's own prediction and MSE.
fn check_gradients_by_finite_differences(
    model: &krigopt::kriging::KrigingModel,
    x: &[f64],
    dim: usize,
    label: &str,
) {
    for i in 0..x.len() / dim {
        let xi = &x[i * dim..(i + 1) * dim];
        let pt = model.predict_with_gradients(xi);
        for k in 0..dim {
            let h = 1e-6 * model.std_x[k];
            let (mut xp, mut xm) = (xi.to_vec(), xi.to_vec());
            xp[k] += h;
            xm[k] -= h;
            let (yp, mp) = model.predict_with_mse(&xp);
            let (ym, mm) = model.predict_with_mse(&xm);
            let fd_y = (yp - ym) / (2.0 * h);
            let fd_m = (mp - mm) / (2.0 * h);
            let sy = pt.dy.iter().map(|v| v.abs()).fold(1e-12, f64::max);
            let sm = pt.dmse.iter().map(|v| v.abs()).fold(1e-12, f64::max);
            // Kinks of the compact families can sit within h of a test site; allow a looser
            // bound there, but the bulk must agree closely.
            assert!(
                (fd_y - pt.dy[k]).abs() < 1e-4 * sy,
                "{label}: fd dy[{i}][{k}] {fd_y} vs {}",
                pt.dy[k]
            );
            assert!(
                (fd_m - pt.dmse[k]).abs() < 1e-4 * sm,
                "{label}: fd dmse[{i}][{k}] {fd_m} vs {}",
                pt.dmse[k]
            );
        }
    }
}

fn spec_of_label(label: &str) -> KrigingSpec {
    let mut it = label.split('/');
    let _set = it.next();
    let regr: Regression = it.next().unwrap().parse().unwrap();
    let corr: Correlation = it.next().unwrap().parse().unwrap();
    KrigingSpec {
        regression: regr,
        correlation: corr,
        nugget: Nugget::Dace,
    }
}

fn cases(set: &Set) -> Vec<(String, Value)> {
    set.json["cases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            (
                format!(
                    "{}/{}/{}",
                    set.json["set"].as_str().unwrap(),
                    c["regr"].as_str().unwrap(),
                    c["corr"].as_str().unwrap()
                ),
                c.clone(),
            )
        })
        .collect()
}

const FILES: [&str; 2] = ["dace_a_branin_d2_n20.json", "dace_b_sinquad5_d5_n50.json"];

#[test]
fn fixed_theta_matches_dace_to_1e_10() {
    for file in FILES {
        let set = load(file);
        let theta = vec_of(&set.json["theta_fixed"]);
        let all = cases(&set);
        assert_eq!(all.len(), 15, "{file}: 15 cases");
        for (label, case) in &all {
            let _ = spec_of(case);
            check_block(
                &set,
                label,
                &case["fixed"],
                ThetaChoice::Fixed(theta.clone()),
                1e-10,
            );
        }
    }
}

#[test]
fn boxmin_follows_dace_step_for_step() {
    for file in FILES {
        let set = load(file);
        let fs = &set.json["fit_settings"];
        let search = ThetaSearch {
            theta0: vec_of(&fs["theta0"]),
            lower: vec_of(&fs["lob"]),
            upper: vec_of(&fs["upb"]),
            extra_starts: 0,
            seed: 0,
        };
        // Sequentially, and with boxmin's paired evaluations on two threads: same path.
        for (threads, (label, case)) in [1, 2]
            .into_iter()
            .flat_map(|t| cases(&set).into_iter().map(move |c| (t, c)))
        {
            let tag = format!("{label} (threads {threads})");
            let block = &case["fitted"];
            let spec = spec_of(&case);
            let data = TrainingSet::new(&set.x, &set.y, set.dim).unwrap();
            let (_model, report) = fit_with(
                &data,
                &spec,
                &ThetaChoice::Search(search.clone()),
                FitOptions { threads },
            )
            .unwrap();
            assert_eq!(
                report.evaluations,
                block["nv"].as_u64().unwrap() as usize + 1,
                "{tag}: evaluations reported (the search's, plus the final GLS)"
            );
            let perf = matrix_of(&block["perf"]);
            assert_eq!(
                report.history.len(),
                perf.len(),
                "{tag}: number of likelihood evaluations"
            );
            assert_eq!(report.history.len(), block["nv"].as_u64().unwrap() as usize);
            for (step, row) in report.history.iter().zip(&perf) {
                let d = set.dim;
                for k in 0..d {
                    assert!(
                        rel(step.params[k], row[k], row[k]) < 1e-8,
                        "{tag}: theta path {:?} vs {:?}",
                        step.params,
                        &row[..d]
                    );
                }
                assert!(rel(step.value, row[d], row[d]) < 1e-8, "{tag}: psi path");
                assert_eq!(step.dace_code(), row[d + 1] as i32, "{tag}: step type");
            }
            assert_eq!(report.history[0].kind, StepKind::Start);
            let theta_ref = vec_of(&block["theta"]);
            for k in 0..set.dim {
                assert!(
                    rel(report.theta[k], theta_ref[k], theta_ref[k]) < 1e-8,
                    "{tag}: theta {:?} vs {theta_ref:?}",
                    report.theta
                );
            }
            let psi_ref = block["psi"].as_f64().unwrap();
            assert!(report.psi <= psi_ref * (1.0 + 1e-8), "{tag}: psi");
            // And at the fitted theta, the whole model matches DACE too.
            check_block(
                &set,
                &label,
                block,
                ThetaChoice::Fixed(report.theta.clone()),
                1e-9,
            );
        }
    }
}

#[test]
fn multi_start_never_does_worse_than_dace() {
    for file in FILES {
        let set = load(file);
        for (label, case) in cases(&set) {
            let spec = spec_of(&case);
            let n = spec.correlation.n_params(set.dim);
            let search = ThetaSearch {
                extra_starts: 3,
                seed: 7,
                ..ThetaSearch::dace_default(n)
            };
            let data = TrainingSet::new(&set.x, &set.y, set.dim).unwrap();
            let (_m, report) = fit(&data, &spec, &ThetaChoice::Search(search)).unwrap();
            let psi_ref = case["fitted"]["psi"].as_f64().unwrap();
            assert!(
                report.psi <= psi_ref * (1.0 + 1e-8),
                "{label}: multi-start psi {} above DACE {psi_ref}",
                report.psi
            );
        }
    }
}

#[test]
fn test_data_generator_reproduces_the_reference_designs() {
    // The README's LCG recipe, implemented independently in `krigopt::testdata`, must give the
    // stored sites of set b (seed 2 train, 102 test) and the stored Y.
    let set = load("dace_b_sinquad5_d5_n50.json");
    let data = krigopt::testdata::sinquad5_dataset(50, 30, 2);
    assert_eq!(data.x, set.x);
    assert_eq!(data.x_test, set.x_test);
    for (a, b) in data.y.iter().zip(&set.y) {
        assert!((a - b).abs() <= 1e-14 * b.abs().max(1.0), "{a} vs {b}");
    }
}

#[test]
fn parallel_batch_prediction_equals_sequential() {
    let set = load("dace_b_sinquad5_d5_n50.json");
    let data = TrainingSet::new(&set.x, &set.y, set.dim).unwrap();
    let spec = KrigingSpec::default();
    let (model, _) = fit(
        &data,
        &spec,
        &ThetaChoice::Fixed(vec![0.3, 0.5, 0.7, 0.9, 1.1]),
    )
    .unwrap();
    let many = krigopt::testdata::sinquad5_dataset(10, 1000, 9).x_test;
    let (mut y1, mut m1) = (vec![0.0; 1000], vec![0.0; 1000]);
    let (mut y2, mut m2) = (vec![0.0; 1000], vec![0.0; 1000]);
    model.predict_batch(&many, &mut y1, Some(&mut m1), &mut Default::default());
    model.predict_batch_parallel(&many, &mut y2, Some(&mut m2), 3);
    assert_eq!(y1, y2);
    assert_eq!(m1, m2);
}
