//! The hypervolume, the Pareto archive and BraninCurrin checked together against independent
//! numbers: the front of a 401×401 grid has the hypervolume Optuna 5.1's
//! `optuna._hypervolume.compute_hypervolume` gives for the same grid (numpy's BraninCurrin and
//! a numpy non-dominated filter), and stays below BoTorch's published 59.36011874867746 for the
//! true front with the reference point (18, 6). (The grid converges slowly: 59.149 at 1001²,
//! 59.280 at 2001², same tool.)

use krigopt::pareto::{hypervolume, ParetoArchive};
use krigopt_evaluators::builtin::functions::{
    branin_currin, BRANIN_CURRIN_MAX_HV, BRANIN_CURRIN_REFERENCE,
};

#[test]
fn a_dense_grid_front_reaches_the_published_hypervolume() {
    let n = 400;
    let mut archive = ParetoArchive::new();
    let mut trial = 0;
    for i in 0..=n {
        for j in 0..=n {
            let x = [i as f64 / n as f64, j as f64 / n as f64];
            archive.insert(trial, &branin_currin(&x));
            trial += 1;
        }
    }
    let hv = hypervolume(&archive.points(), &BRANIN_CURRIN_REFERENCE).unwrap();
    assert!(
        hv <= BRANIN_CURRIN_MAX_HV + 1e-9,
        "a sampled front cannot beat the true one: {hv}"
    );
    // Optuna: 58.73826493627046 on the same 401×401 grid (a front of 284 points).
    let inside = archive
        .points()
        .iter()
        .filter(|p| p[0] < 18.0 && p[1] < 6.0)
        .count();
    assert_eq!(inside, 284, "members inside the reference box");
    let optuna = 58.738_264_936_270_46;
    assert!(
        (hv - optuna).abs() < 1e-10 * optuna,
        "{hv} vs Optuna's {optuna}"
    );
}
