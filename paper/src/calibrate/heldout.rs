//! The held-out checks of a calibrated model, none of which is in the objective:
//!
//! - **Table 4** (32 values): J of the paper's best spline PID and FOPID (its Table 3) under
//!   each ± perturbation, on the reproduction's common seeds, and the direction of each change
//!   against the paper's; and the same after re-optimisation (the best spline controllers of
//!   the Table 2 protocol, as `reproduce table4` does).
//! - **Table 2** means and spreads: the paper's six optimizer rows re-run under the model with
//!   the Table 2 protocol (`--runs` runs of `--budget` evaluations, `--repeats` realizations
//!   each), through the reproduction's own run machinery ([`crate::runs::ensure_runs`]; every
//!   finished run is stored, so this part resumes too).
//! - **Where the optima lie**: the best parameters of each re-optimised row (Table 3), against
//!   the paper's, and the FOPID/PID ratio of the best J.

use super::objective::{log_ratio, mean_outputs, model_config};
use crate::microgrid::Microgrid;
use crate::paper::{self, TABLE4};
use crate::runs::{self, Row, RunRecord};
use crate::tables::{self, Direction, Table2, Table4Row};
use crate::{common_seeds, write_atomic, ReproduceError, Settings};
use serde_json::{Map, Value};
use std::path::Path;

/// The paper's six optimizer rows (the re-optimisation leaves out the engine's default row).
pub fn paper_rows() -> Vec<Row> {
    runs::ROWS
        .iter()
        .filter(|r| paper::table2(r.id, "pid").is_some())
        .copied()
        .collect()
}

/// The paper's spline controller of Table 3 (the controllers of its Table 4).
fn paper_spline(controller: &str) -> Vec<f64> {
    paper::table3("spline", controller).map_or_else(Vec::new, <[f64]>::to_vec)
}

/// Table 4 at the given controllers: J nominal and under each ± perturbation, mean over
/// `seeds`.
pub fn table4_at(
    microgrid: &Microgrid,
    map: &Map<String, Value>,
    xs: &[(&'static str, Vec<f64>)],
    seeds: &[u64],
    threads: usize,
) -> Result<Vec<Table4Row>, ReproduceError> {
    // (perturbation, controller, factor) jobs, nominal included once per controller.
    let mut jobs: Vec<(Option<usize>, usize, f64)> = Vec::new();
    for c in 0..xs.len() {
        jobs.push((None, c, 1.0));
        for p in 0..TABLE4.len() {
            let f = TABLE4[p].fraction;
            jobs.push((Some(p), c, 1.0 + f));
            jobs.push((Some(p), c, 1.0 - f));
        }
    }
    let values = super::objective::parallel_map(jobs.len(), threads, |i| {
        let (p, c, factor) = jobs[i];
        let (controller, x) = (&xs[c].0, &xs[c].1);
        let mut m = map.clone();
        if let Some(p) = p {
            let key = TABLE4[p].key;
            let nominal = model_config(microgrid, map, controller)?.number(key)?;
            m.insert(key.into(), Value::from(nominal * factor));
        }
        Ok::<f64, String>(mean_outputs(microgrid, &m, controller, x, seeds)?[0])
    });
    let values: Vec<f64> = values
        .into_iter()
        .collect::<Result<_, _>>()
        .map_err(ReproduceError::Run)?;
    let at = |p: Option<usize>, c: usize, up: bool| {
        jobs.iter()
            .position(|&(jp, jc, f)| jp == p && jc == c && (p.is_none() || (f > 1.0) == up))
            .map_or(f64::NAN, |i| values[i])
    };
    let mut rows = Vec::new();
    for p in 0..TABLE4.len() {
        for (c, (controller, _)) in xs.iter().enumerate() {
            let pert = &TABLE4[p];
            let (paper_pair, paper_nominal) = if *controller == "pid" {
                (pert.paper_pid, paper::NOMINAL_PID)
            } else {
                (pert.paper_fopid, paper::NOMINAL_FOPID)
            };
            rows.push(Table4Row {
                label: pert.label,
                fraction: pert.fraction,
                controller,
                nominal: at(None, c, true),
                increase: at(Some(p), c, true),
                decrease: at(Some(p), c, false),
                paper: paper_pair,
                paper_nominal,
            });
        }
    }
    Ok(rows)
}

/// Directions of a Table 4: (agree, flat, total).
pub fn agreement(rows: &[Table4Row]) -> (usize, usize, usize) {
    let (mut same, mut flat, mut total) = (0, 0, 0);
    for r in rows {
        let (a, b) = r.directions();
        for d in [a, b] {
            total += 1;
            match d {
                Direction::Same => same += 1,
                Direction::Flat => flat += 1,
                Direction::Differs => {}
            }
        }
    }
    (same, flat, total)
}

/// RMS of the capped log-ratios of a Table 4's perturbed J values against the paper's.
pub fn table4_rms(rows: &[Table4Row]) -> f64 {
    let r: Vec<f64> = rows
        .iter()
        .flat_map(|r| {
            [
                log_ratio(r.increase, r.paper.0),
                log_ratio(r.decrease, r.paper.1),
            ]
        })
        .collect();
    rms(&r)
}

pub fn rms(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

/// The re-optimisation of one model: its Table 2, best parameters and Table 4.
pub struct Reoptimized {
    pub table2: Table2,
    pub runs: Vec<RunRecord>,
    pub table4: Vec<Table4Row>,
    /// Runs computed by this invocation (the rest were reused from the folder).
    pub computed: usize,
    pub wall: f64,
}

/// Re-runs the paper's six rows under the model `map` with the Table 2 protocol of `settings`,
/// in `dir` (runs stored under `dir/runs`, reused when present), and writes the model's
/// `table2.md`, `table3.md` and `table4.md` there.
pub fn reoptimize(
    settings: &Settings,
    map: &Map<String, Value>,
    dir: &Path,
) -> Result<Reoptimized, ReproduceError> {
    let started = std::time::Instant::now();
    let s = Settings {
        out: dir.to_path_buf(),
        sets: map.clone(),
        controllers: runs::CONTROLLERS.to_vec(),
        ..settings.clone()
    };
    let (all, computed) = runs::ensure_runs(&s, &paper_rows(), &s.controllers)?;
    let t2 = tables::table2(&s, &all);
    let t3 = tables::table3(&s, &all)?;
    let t4 = tables::table4(&s, &all)?;
    for (name, text) in [
        ("table2.md", &t2.markdown),
        ("table2.csv", &t2.csv),
        ("table3.md", &t3.markdown),
        ("table3.csv", &t3.csv),
        ("table4.md", &t4.markdown),
        ("table4.csv", &t4.csv),
    ] {
        write_atomic(&dir.join(name), text.as_bytes())?;
    }
    Ok(Reoptimized {
        table2: t2,
        runs: all,
        table4: t4.rows,
        computed,
        wall: started.elapsed().as_secs_f64(),
    })
}

/// The held-out numbers of one model.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Metrics {
    /// Table 4 at the paper's spline controllers: directions agreeing, flat, of total.
    pub t4_paper: (usize, usize, usize),
    /// RMS log-ratio of those 32 J values against the paper's.
    pub t4_paper_rms: f64,
    /// Table 4 at the re-optimised spline controllers.
    pub t4_reopt: (usize, usize, usize),
    /// RMS log-ratio of Table 2's J_min and mean (24 values) against the paper's.
    pub t2_level_rms: f64,
    /// RMS log-ratio of Table 2's std (12 values).
    pub t2_std_rms: f64,
    /// FOPID/PID ratio of J_min and of the mean, spline row.
    pub ratio_spline_min: f64,
    pub ratio_spline_mean: f64,
    /// RMS over the six rows of ln(ratio / paper's ratio), J_min.
    pub ratio_rms: f64,
    /// FOPID rows whose best λ and μ are both below 1 (the paper: 6 of 6).
    pub fopid_orders_below_one: usize,
    /// Mean Kd of the six best PIDs (the paper: 0.338).
    pub pid_kd_mean: f64,
    /// RMS over the twelve rows of the distance between the best x and the paper's, in
    /// bound-normalised units (gains / 5, orders / 2), per coordinate.
    pub optima_distance: f64,
}

/// The paper's own values of the metrics that have one.
pub fn paper_metrics() -> Metrics {
    let spline = |c| paper::table2("spline", c);
    let (p, f) = (spline("pid"), spline("fopid"));
    let kd: Vec<f64> = paper_rows()
        .iter()
        .filter_map(|r| paper::table3(r.id, "pid").map(|x| x[2]))
        .collect();
    Metrics {
        t4_paper: (32, 0, 32),
        t4_paper_rms: 0.0,
        t4_reopt: (32, 0, 32),
        t2_level_rms: 0.0,
        t2_std_rms: 0.0,
        ratio_spline_min: f.map_or(f64::NAN, |f| f.j_min) / p.map_or(f64::NAN, |p| p.j_min),
        ratio_spline_mean: f.map_or(f64::NAN, |f| f.mean) / p.map_or(f64::NAN, |p| p.mean),
        ratio_rms: 0.0,
        fopid_orders_below_one: paper_rows()
            .iter()
            .filter(|r| paper::table3(r.id, "fopid").is_some_and(|x| x[3] < 1.0 && x[4] < 1.0))
            .count(),
        pid_kd_mean: kd.iter().sum::<f64>() / kd.len().max(1) as f64,
        optima_distance: 0.0,
    }
}

/// The metrics of a model from its Table 4 at the paper's points and its re-optimisation.
pub fn metrics(t4_paper: &[Table4Row], re: &Reoptimized) -> Metrics {
    let get = |row: &str, c: &str| {
        re.table2
            .rows
            .iter()
            .find(|r| r.row.id == row && r.controller == c)
    };
    let mut level = Vec::new();
    let mut spread = Vec::new();
    let mut ratios = Vec::new();
    let mut dist = Vec::new();
    let mut below = 0;
    let mut kd = Vec::new();
    for row in paper_rows() {
        for c in runs::CONTROLLERS {
            if let (Some(t), Some(p)) = (get(row.id, c), paper::table2(row.id, c)) {
                level.push(log_ratio(t.j_min, p.j_min));
                level.push(log_ratio(t.mean, p.mean));
                spread.push(log_ratio(t.std, p.std));
            }
            if let (Some(best), Some(px)) = (
                tables::best_run(&re.runs, row.id, c),
                paper::table3(row.id, c),
            ) {
                let d: Vec<f64> = best
                    .best_x
                    .iter()
                    .zip(px)
                    .enumerate()
                    .map(|(i, (a, b))| (a - b) / if i < 3 { 5.0 } else { 2.0 })
                    .collect();
                dist.push(rms(&d));
                if c == "fopid" && best.best_x.len() == 5 {
                    below += usize::from(best.best_x[3] < 1.0 && best.best_x[4] < 1.0);
                }
                if c == "pid" {
                    kd.push(best.best_x.get(2).copied().unwrap_or(f64::NAN));
                }
            }
        }
        if let (Some(f), Some(p), Some(pf), Some(pp)) = (
            get(row.id, "fopid"),
            get(row.id, "pid"),
            paper::table2(row.id, "fopid"),
            paper::table2(row.id, "pid"),
        ) {
            ratios.push(((f.j_min / p.j_min) / (pf.j_min / pp.j_min)).ln());
        }
    }
    let ratio = |min: bool| {
        let pick = |c| get("spline", c).map(|r| if min { r.j_min } else { r.mean });
        match (pick("fopid"), pick("pid")) {
            (Some(f), Some(p)) => f / p,
            _ => f64::NAN,
        }
    };
    Metrics {
        t4_paper: agreement(t4_paper),
        t4_paper_rms: table4_rms(t4_paper),
        t4_reopt: agreement(&re.table4),
        t2_level_rms: rms(&level),
        t2_std_rms: rms(&spread),
        ratio_spline_min: ratio(true),
        ratio_spline_mean: ratio(false),
        ratio_rms: rms(&ratios),
        fopid_orders_below_one: below,
        pid_kd_mean: kd.iter().sum::<f64>() / kd.len().max(1) as f64,
        optima_distance: rms(&dist),
    }
}

/// The paper's spline PID and FOPID (Table 3), the controllers of its Table 4.
pub fn paper_spline_controllers() -> Vec<(&'static str, Vec<f64>)> {
    runs::CONTROLLERS
        .iter()
        .map(|&c| (c, paper_spline(c)))
        .collect()
}

/// The seeds of the held-out re-evaluations: the reproduction's common seeds.
pub fn heldout_seeds(settings: &Settings) -> Vec<u64> {
    common_seeds(settings.realizations)
}

/// One check of the verdict: is the calibrated model better than the literal one?
#[derive(Clone, Debug, serde::Serialize)]
pub struct Check {
    pub name: &'static str,
    pub literal: String,
    pub calibrated: String,
    pub better: bool,
    pub worse: bool,
}

/// The checks of the verdict, in order: Table 2 level, Table 2 spread, FOPID/PID ratio,
/// Table 4 directions (both tables), optima distance.
pub fn checks(lit: &Metrics, cal: &Metrics) -> Vec<Check> {
    use crate::fmt_sig;
    let lower = |name, a: f64, b: f64| Check {
        name,
        literal: fmt_sig(a),
        calibrated: fmt_sig(b),
        better: b < a,
        worse: b > a,
    };
    let agree = |m: &Metrics| m.t4_paper.0 + m.t4_reopt.0;
    let total = |m: &Metrics| m.t4_paper.2 + m.t4_reopt.2;
    vec![
        lower(
            "Table 2 level: RMS ln(J / paper J) of J_min and mean",
            lit.t2_level_rms,
            cal.t2_level_rms,
        ),
        lower(
            "Table 2 spread: RMS ln(std / paper std)",
            lit.t2_std_rms,
            cal.t2_std_rms,
        ),
        lower(
            "FOPID/PID ratio of J_min: RMS over the rows of ln(ratio / paper ratio)",
            lit.ratio_rms,
            cal.ratio_rms,
        ),
        Check {
            name: "Table 4 directions agreeing (paper's and re-optimised controllers)",
            literal: format!("{} of {}", agree(lit), total(lit)),
            calibrated: format!("{} of {}", agree(cal), total(cal)),
            better: agree(cal) > agree(lit),
            worse: agree(cal) < agree(lit),
        },
        lower(
            "optima: RMS normalised distance of the best x to the paper's",
            lit.optima_distance,
            cal.optima_distance,
        ),
    ]
}

/// "Clearly better": better on at least four of the five checks, including the Table 2 level
/// and the FOPID/PID ratio (the paper's headline), and worse on none by the Table 4 count.
pub fn clearly_better(checks: &[Check]) -> bool {
    let better = checks.iter().filter(|c| c.better).count();
    better >= 4
        && checks.first().is_some_and(|c| c.better)
        && checks.get(2).is_some_and(|c| c.better)
        && !checks.get(3).is_some_and(|c| c.worse)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(better: bool, worse: bool) -> Check {
        Check {
            name: "c",
            literal: String::new(),
            calibrated: String::new(),
            better,
            worse,
        }
    }

    #[test]
    fn clearly_better_needs_the_level_the_ratio_and_four_checks() {
        let all = vec![check(true, false); 5];
        assert!(clearly_better(&all));
        let mut no_ratio = all.clone();
        no_ratio[2] = check(false, true);
        assert!(!clearly_better(&no_ratio));
        let mut three = all.clone();
        three[1] = check(false, true);
        three[4] = check(false, true);
        assert!(!clearly_better(&three));
        let mut fewer_directions = all.clone();
        fewer_directions[3] = check(false, true);
        assert!(!clearly_better(&fewer_directions));
        let mut tie = all.clone();
        tie[3] = check(false, false);
        assert!(clearly_better(&tie));
    }

    #[test]
    fn the_papers_own_metrics() {
        let p = paper_metrics();
        assert_eq!(p.fopid_orders_below_one, 6);
        assert!((p.ratio_spline_min - 0.00382 / 0.01392).abs() < 1e-12);
        let kd = (0.344 + 0.333 + 0.350 + 0.342 + 0.333 + 0.324) / 6.0;
        assert!((p.pid_kd_mean - kd).abs() < 1e-12);
        assert_eq!(paper_rows().len(), 6);
    }

    /// Table 4 at the paper's spline controllers on the literal model: the nominal J equals
    /// the fit's J at the same point and seeds, and every perturbation is a different model.
    #[test]
    fn table4_at_the_papers_controllers() {
        let mg = crate::microgrid::test_plugin();
        let seeds = common_seeds(2);
        let map = super::super::knobs::config_map(
            mg.defaults(),
            &Map::new(),
            &super::super::knobs::literal(),
        )
        .unwrap();
        let xs = paper_spline_controllers();
        let rows = table4_at(&mg, &map, &xs, &seeds, 2).unwrap();
        assert_eq!(rows.len(), 16);
        let (_, _, total) = agreement(&rows);
        assert_eq!(total, 32);
        let pid_nominal = mean_outputs(&mg, &map, "pid", &xs[0].1, &seeds).unwrap()[0];
        for r in rows.iter().filter(|r| r.controller == "pid") {
            assert_eq!(r.nominal, pid_nominal);
        }
        // 2H − 50 % is far worse than nominal for the PID (as in the paper).
        let h = rows
            .iter()
            .find(|r| r.label == "2H" && r.controller == "pid")
            .unwrap();
        assert!(h.decrease > 2.0 * h.nominal, "{h:?}");
    }
}
