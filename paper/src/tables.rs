//! Tables 2–4 (Markdown + CSV, each beside the paper's values) and the checks of the paper's
//! claims, all computed from the stored runs and from re-evaluations on the common seeds.

use crate::microgrid::Model;
use crate::paper::{self, PaperStats};
use crate::runs::{microgrid_model, Row, RunRecord, ROWS};
use crate::{common_seeds, fmt_sig, stats, ReproduceError, Settings};
use serde_json::Value;

/// A rendered table.
pub struct Table {
    pub markdown: String,
    pub csv: String,
}

/// One row of Table 2.
#[derive(Clone, Debug)]
pub struct Table2Row {
    pub row: Row,
    pub controller: &'static str,
    pub runs: usize,
    pub j_min: f64,
    pub mean: f64,
    pub std: f64,
    pub median: f64,
    /// Runs whose best trial had at least one blown-up realization.
    pub unstable_best: usize,
    pub paper: Option<PaperStats>,
}

pub struct Table2 {
    pub rows: Vec<Table2Row>,
    pub markdown: String,
    pub csv: String,
}

fn opt_num(v: Option<f64>) -> String {
    v.map_or(String::new(), fmt_sig)
}

/// The runs of one (row, controller), in run order.
pub fn runs_of<'a>(runs: &'a [RunRecord], row: &str, controller: &str) -> Vec<&'a RunRecord> {
    runs.iter()
        .filter(|r| r.row == row && r.controller == controller)
        .collect()
}

/// The best run (lowest best J) of a (row, controller).
pub fn best_run<'a>(runs: &'a [RunRecord], row: &str, controller: &str) -> Option<&'a RunRecord> {
    runs_of(runs, row, controller)
        .into_iter()
        .filter(|r| r.best_y.is_some())
        .min_by(|a, b| {
            a.best_y
                .unwrap_or(f64::INFINITY)
                .total_cmp(&b.best_y.unwrap_or(f64::INFINITY))
        })
}

/// Table 2: J_min, mean, std (n − 1) and median of the best J found over the runs.
pub fn table2(settings: &Settings, runs: &[RunRecord]) -> Table2 {
    let mut rows = Vec::new();
    for row in ROWS.iter() {
        for &c in &settings.controllers {
            let rs = runs_of(runs, row.id, c);
            if rs.is_empty() {
                continue;
            }
            let best: Vec<f64> = rs.iter().filter_map(|r| r.best_y).collect();
            let (j_min, mean, std, median) = stats(&best);
            rows.push(Table2Row {
                row: *row,
                controller: c,
                runs: rs.len(),
                j_min,
                mean,
                std,
                median,
                unstable_best: rs
                    .iter()
                    .filter(|r| r.best_outputs.get(4).is_some_and(|u| *u > 0.0))
                    .count(),
                paper: paper::table2(row.id, c),
            });
        }
    }
    let mut md = format!(
        "Best J found in each of {} runs ({} evaluations, {} realizations each); paper values from Pan & Das 2015, Table 2 (30 runs).\n\n",
        settings.runs, settings.budget, settings.repeats
    );
    md.push_str("| optimizer | controller | J_min | mean | std | median | runs with unstable best | paper J_min | paper mean | paper std |\n");
    md.push_str("|---|---|---|---|---|---|---|---|---|---|\n");
    let mut csv = String::from(
        "optimizer,controller,runs,J_min,mean,std,median,unstable_best,paper_J_min,paper_mean,paper_std\n",
    );
    for r in &rows {
        let p = r.paper;
        md.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            r.row.label,
            r.controller.to_uppercase(),
            fmt_sig(r.j_min),
            fmt_sig(r.mean),
            fmt_sig(r.std),
            fmt_sig(r.median),
            r.unstable_best,
            opt_num(p.map(|p| p.j_min)),
            opt_num(p.map(|p| p.mean)),
            opt_num(p.map(|p| p.std)),
        ));
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{}\n",
            r.row.label,
            r.controller,
            r.runs,
            r.j_min,
            r.mean,
            r.std,
            r.median,
            r.unstable_best,
            p.map_or(String::new(), |p| p.j_min.to_string()),
            p.map_or(String::new(), |p| p.mean.to_string()),
            p.map_or(String::new(), |p| p.std.to_string()),
        ));
    }
    Table2 {
        rows,
        markdown: md,
        csv,
    }
}

/// Table 3: the best parameters of each row, with the J found (the 10-realization mean of the
/// optimization) and the J re-evaluated on the common seeds (free of the selection bias of
/// taking the minimum of noisy values).
pub fn table3(settings: &Settings, runs: &[RunRecord]) -> Result<Table, ReproduceError> {
    let seeds = common_seeds(settings.realizations);
    let mut md = format!(
        "Best parameters of each row (the best of its runs). J found: the mean over the {} realizations the optimizer saw; J fresh: the mean over {} common realizations no optimization used; unstable fresh: the share of those that blew up (each counts as J = unstable_penalty); paper's J here: the paper's parameters simulated on this model, same {} realizations. Paper values from Pan & Das 2015, Table 3.\n\n",
        settings.repeats, settings.realizations, settings.realizations
    );
    md.push_str("| optimizer | controller | seed | Kp | Ki | Kd | λ | μ | J found | J fresh | unstable fresh | paper Kp | paper Ki | paper Kd | paper λ | paper μ | paper's J here |\n");
    md.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    let mut csv = String::from("optimizer,controller,seed,Kp,Ki,Kd,lambda,mu,J_found,J_fresh,unstable_fresh,paper_Kp,paper_Ki,paper_Kd,paper_lambda,paper_mu,paper_params_J_here\n");
    for row in ROWS.iter() {
        for &c in &settings.controllers {
            let Some(best) = best_run(runs, row.id, c) else {
                continue;
            };
            let mut sim = microgrid_model(settings, c)?
                .simulator()
                .map_err(ReproduceError::Run)?;
            let fresh_out = sim
                .mean_of(&best.best_x, &seeds)
                .map_err(ReproduceError::Run)?;
            let (fresh, unstable) = (fresh_out[0], fresh_out[4]);
            let cell = |v: Option<&f64>| v.map_or("–".to_string(), |v| format!("{v:.3}"));
            let p = paper::table3(row.id, c);
            let xs: Vec<String> = (0..5).map(|i| cell(best.best_x.get(i))).collect();
            let ps: Vec<String> = (0..5).map(|i| cell(p.and_then(|p| p.get(i)))).collect();
            let paper_here = match p {
                Some(px) => Some(sim.mean_of(px, &seeds).map_err(ReproduceError::Run)?[0]),
                None => None,
            };
            md.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {:.0}% | {} | {} |\n",
                row.label,
                c.to_uppercase(),
                best.seed,
                xs.join(" | "),
                opt_num(best.best_y),
                fmt_sig(fresh),
                unstable * 100.0,
                ps.join(" | "),
                paper_here.map_or("–".into(), fmt_sig)
            ));
            let raw = |v: Option<&f64>| v.map_or(String::new(), |v| v.to_string());
            let xr: Vec<String> = (0..5).map(|i| raw(best.best_x.get(i))).collect();
            let pr: Vec<String> = (0..5).map(|i| raw(p.and_then(|p| p.get(i)))).collect();
            csv.push_str(&format!(
                "{},{},{},{},{},{},{},{},{}\n",
                row.label,
                c,
                best.seed,
                xr.join(","),
                best.best_y.map_or(String::new(), |v| v.to_string()),
                fresh,
                unstable,
                pr.join(","),
                paper_here.map_or(String::new(), |v| v.to_string())
            ));
        }
    }
    Ok(Table { markdown: md, csv })
}

/// One controller's row of Table 4.
#[derive(Clone, Debug)]
pub struct Table4Row {
    pub label: &'static str,
    pub fraction: f64,
    pub controller: &'static str,
    pub nominal: f64,
    pub increase: f64,
    pub decrease: f64,
    pub paper: (f64, f64),
    pub paper_nominal: f64,
}

/// How our change of J from nominal compares with the paper's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    Same,
    Differs,
    /// |ΔJ| below 0.1 % of nominal: no direction to compare.
    Flat,
}

impl Direction {
    pub fn name(self) -> &'static str {
        match self {
            Direction::Same => "same",
            Direction::Differs => "differs",
            Direction::Flat => "flat",
        }
    }
}

impl Table4Row {
    /// Our direction of change against the paper's, for the increase and the decrease.
    pub fn directions(&self) -> (Direction, Direction) {
        let cmp = |ours: f64, theirs: f64| {
            if (ours - self.nominal).abs() < 1e-3 * self.nominal.abs() {
                Direction::Flat
            } else if (ours - self.nominal).signum() == (theirs - self.paper_nominal).signum() {
                Direction::Same
            } else {
                Direction::Differs
            }
        };
        (
            cmp(self.increase, self.paper.0),
            cmp(self.decrease, self.paper.1),
        )
    }
}

pub struct Table4 {
    pub rows: Vec<Table4Row>,
    pub markdown: String,
    pub csv: String,
}

/// The microgrid model of a controller with one key scaled by `factor`.
pub fn perturbed_model(
    settings: &Settings,
    controller: &str,
    key: &str,
    factor: f64,
) -> Result<Model, ReproduceError> {
    let base = microgrid_model(settings, controller)?;
    let nominal = base.number(key).map_err(ReproduceError::Run)?;
    let mut doc = base.config().clone();
    doc.insert(key.into(), Value::from(nominal * factor));
    settings
        .microgrid
        .model(&doc)
        .map_err(|e| ReproduceError::Run(format!("{key} × {factor}: {e}")))
}

/// The best spline design of a controller (the controllers of Table 4 and the figures).
pub fn spline_best(runs: &[RunRecord], controller: &str) -> Result<Vec<f64>, ReproduceError> {
    best_run(runs, "spline", controller)
        .map(|r| r.best_x.clone())
        .ok_or_else(|| ReproduceError::Run(format!("no successful spline {controller} run")))
}

/// Table 4: the best spline PID and FOPID under each ± perturbation, expected J over the
/// common seeds (the same seeds for nominal and perturbed, so the differences are the
/// parameter's effect, not sampling noise).
pub fn table4(settings: &Settings, runs: &[RunRecord]) -> Result<Table4, ReproduceError> {
    let seeds = common_seeds(settings.realizations);
    let mut rows = Vec::new();
    for p in paper::TABLE4.iter() {
        for &c in &settings.controllers {
            let x = spline_best(runs, c)?;
            let j = |factor: f64| -> Result<f64, ReproduceError> {
                let model = perturbed_model(settings, c, p.key, factor)?;
                Ok(model.mean_of(&x, &seeds).map_err(ReproduceError::Run)?[0])
            };
            let (paper_pair, paper_nominal) = if c == "pid" {
                (p.paper_pid, paper::NOMINAL_PID)
            } else {
                (p.paper_fopid, paper::NOMINAL_FOPID)
            };
            rows.push(Table4Row {
                label: p.label,
                fraction: p.fraction,
                controller: c,
                nominal: j(1.0)?,
                increase: j(1.0 + p.fraction)?,
                decrease: j(1.0 - p.fraction)?,
                paper: paper_pair,
                paper_nominal,
            });
        }
    }
    let mut md = format!(
        "Best spline controllers (Table 3) under each perturbation; J is the mean over {} common realizations. An unstable realization counts as J = unstable_penalty. Direction: whether J moves away from nominal in the paper's direction (paper nominal: PID {}, FOPID {}). Paper values from Pan & Das 2015, Table 4.\n\n",
        settings.realizations,
        paper::NOMINAL_PID,
        paper::NOMINAL_FOPID
    );
    md.push_str("| parameter | ± | controller | J nominal | J increase | J decrease | paper J increase | paper J decrease | direction (inc / dec) |\n");
    md.push_str("|---|---|---|---|---|---|---|---|---|\n");
    let mut csv = String::from("parameter,perturbation,controller,J_nominal,J_increase,J_decrease,paper_J_increase,paper_J_decrease,direction_increase,direction_decrease\n");
    let mark = |d: Direction| d.name();
    for r in &rows {
        let (di, dd) = r.directions();
        md.push_str(&format!(
            "| {} | {}% | {} | {} | {} | {} | {} | {} | {} / {} |\n",
            r.label,
            r.fraction * 100.0,
            r.controller.to_uppercase(),
            fmt_sig(r.nominal),
            fmt_sig(r.increase),
            fmt_sig(r.decrease),
            fmt_sig(r.paper.0),
            fmt_sig(r.paper.1),
            mark(di),
            mark(dd)
        ));
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{}\n",
            r.label,
            r.fraction,
            r.controller,
            r.nominal,
            r.increase,
            r.decrease,
            r.paper.0,
            r.paper.1,
            mark(di),
            mark(dd)
        ));
    }
    Ok(Table4 {
        rows,
        markdown: md,
        csv,
    })
}
