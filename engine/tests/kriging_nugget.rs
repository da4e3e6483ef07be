//! The fitted nugget on noisy data: it must find a clearly positive nugget and predict the
//! underlying function better than an interpolating model of the same data.

use krigopt::kriging::{fit, KrigingSpec, Nugget, ThetaChoice, ThetaSearch, TrainingSet};
use krigopt::testdata::{sinquad5_dataset, Lcg};

#[test]
fn fitted_nugget_smooths_noise() {
    let clean = sinquad5_dataset(120, 500, 11);
    let mut rng = Lcg::new(99);
    // Uniform noise of standard deviation 0.3 (the function's spread is about 1.3).
    let noisy: Vec<f64> = clean
        .y
        .iter()
        .map(|y| y + 0.3 * 3f64.sqrt() * (2.0 * rng.uniform() - 1.0))
        .collect();
    let data = TrainingSet::new(&clean.x, &noisy, 5).unwrap();
    let rmse = |nugget: Nugget| {
        let spec = KrigingSpec {
            nugget,
            ..KrigingSpec::default()
        };
        let (model, report) = fit(
            &data,
            &spec,
            &ThetaChoice::Search(ThetaSearch::dace_default(5)),
        )
        .unwrap();
        let mut y = vec![0.0; 500];
        model.predict_batch(&clean.x_test, &mut y, None, &mut Default::default());
        let e = (y
            .iter()
            .zip(&clean.y_test)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            / 500.0)
            .sqrt();
        (e, report.nugget)
    };
    let (interp, _) = rmse(Nugget::Dace);
    let (smooth, nu) = rmse(Nugget::Fitted {
        initial: 1e-6,
        lower: 1e-10,
        upper: 1.0,
        scan: true,
    });
    assert!(
        nu > 1e-3,
        "fitted nugget {nu} should be clearly positive on noisy data"
    );
    assert!(
        smooth < 0.9 * interp,
        "rmse with nugget {smooth} vs interpolating {interp}"
    );
}
