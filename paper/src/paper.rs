//! The paper's own numbers (Pan & Das 2015, Tables 2–4), typed in from the paper text so every
//! output table can show them beside ours. Nothing here is computed; every value is labelled as
//! the paper's wherever it is printed.

/// One row of the paper's Table 2: statistics of the best J over 30 runs.
#[derive(Clone, Copy, Debug)]
pub struct PaperStats {
    pub j_min: f64,
    pub mean: f64,
    pub std: f64,
}

/// Table 2 of the paper, by row id (see [`super::runs::ROWS`]) and controller.
pub fn table2(row: &str, controller: &str) -> Option<PaperStats> {
    let s = |j_min, mean, std| Some(PaperStats { j_min, mean, std });
    match (row, controller) {
        ("exp", "pid") => s(0.01413, 0.01830, 0.00523),
        ("exp", "fopid") => s(0.00396, 0.01055, 0.00758),
        ("gauss", "pid") => s(0.01407, 0.01655, 0.00251),
        ("gauss", "fopid") => s(0.00391, 0.00977, 0.01473),
        ("lin", "pid") => s(0.01434, 0.01786, 0.00625),
        ("lin", "fopid") => s(0.00404, 0.00994, 0.00773),
        ("spherical", "pid") => s(0.01406, 0.01807, 0.00553),
        ("spherical", "fopid") => s(0.00401, 0.00892, 0.00522),
        ("spline", "pid") => s(0.01392, 0.01639, 0.00272),
        ("spline", "fopid") => s(0.00382, 0.00604, 0.00230),
        ("ga", "pid") => s(0.01419, 6.95936, 27.77352),
        ("ga", "fopid") => s(0.00421, 2.92570, 11.21648),
        _ => None,
    }
}

/// Table 3 of the paper: the best parameters (Kp, Ki, Kd[, λ, μ]).
pub fn table3(row: &str, controller: &str) -> Option<&'static [f64]> {
    let v: &'static [f64] = match (row, controller) {
        ("exp", "pid") => &[3.613, 1.822, 0.344],
        ("exp", "fopid") => &[0.984, 3.359, 1.426, 0.677, 0.623],
        ("gauss", "pid") => &[3.666, 1.903, 0.333],
        ("gauss", "fopid") => &[2.461, 5.000, 0.948, 0.926, 0.744],
        ("lin", "pid") => &[4.150, 1.250, 0.350],
        ("lin", "fopid") => &[2.204, 3.155, 1.233, 0.768, 0.705],
        ("spherical", "pid") => &[3.678, 1.351, 0.342],
        ("spherical", "fopid") => &[2.450, 4.750, 0.950, 0.860, 0.780],
        ("spline", "pid") => &[3.712, 1.391, 0.333],
        ("spline", "fopid") => &[0.950, 4.350, 1.250, 0.660, 0.700],
        ("ga", "pid") => &[3.124, 1.087, 0.324],
        ("ga", "fopid") => &[1.703, 2.166, 1.310, 0.992, 0.654],
        _ => return None,
    };
    Some(v)
}

/// One parameter of Table 4: the config key, its label, the relative perturbation, and the
/// paper's J (PID increase, PID decrease, FOPID increase, FOPID decrease).
#[derive(Clone, Copy, Debug)]
pub struct Perturbation {
    pub key: &'static str,
    pub label: &'static str,
    pub fraction: f64,
    pub paper_pid: (f64, f64),
    pub paper_fopid: (f64, f64),
}

/// Table 4 of the paper, in its row order. T_I/C is perturbed by only ±0.5 %: at dt = 0.01 s a
/// 1 % decrease puts the I/C mode outside ode3's stability region (docs/pitfalls.md).
pub const TABLE4: [Perturbation; 8] = [
    Perturbation {
        key: "D",
        label: "D",
        fraction: 0.70,
        paper_pid: (0.01381, 0.01403),
        paper_fopid: (0.003802, 0.003847),
    },
    Perturbation {
        key: "two_h",
        label: "2H",
        fraction: 0.50,
        paper_pid: (0.007543, 0.04399),
        paper_fopid: (0.002453, 0.0147),
    },
    Perturbation {
        key: "R",
        label: "R",
        fraction: 0.70,
        paper_pid: (0.01397, 0.01378),
        paper_fopid: (0.00381, 0.00397),
    },
    Perturbation {
        key: "T_fc",
        label: "T_FC",
        fraction: 0.20,
        paper_pid: (0.02079, 0.01222),
        paper_fopid: (0.00443, 0.003411),
    },
    Perturbation {
        key: "T_g",
        label: "T_g",
        fraction: 0.70,
        paper_pid: (0.02543, 0.01207),
        paper_fopid: (0.004496, 0.003242),
    },
    Perturbation {
        key: "T_t",
        label: "T_t",
        fraction: 0.70,
        paper_pid: (0.01928, 0.01134),
        paper_fopid: (0.004688, 0.003126),
    },
    Perturbation {
        key: "T_ic",
        label: "T_I/C",
        fraction: 0.005,
        paper_pid: (0.01364, 0.01512),
        paper_fopid: (0.003776, 0.004133),
    },
    Perturbation {
        key: "T_in",
        label: "T_IN",
        fraction: 0.50,
        paper_pid: (0.02675, 0.01424),
        paper_fopid: (0.004816, 0.003722),
    },
];

/// The paper's nominal J of its best spline controllers (Table 2's spline J_min), the
/// reference for the directions of Table 4.
pub const NOMINAL_PID: f64 = 0.01392;
pub const NOMINAL_FOPID: f64 = 0.00382;
