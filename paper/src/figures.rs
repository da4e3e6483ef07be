//! Figures 4–13 as SVG, every chart drawn by [`krigopt_report::line_chart_svg`]; multi-panel
//! figures stack its charts in one outer SVG with the figure's title.
//!
//! Traces come from the microgrid plugin's `trace` entry on the first common seed, so the
//! PID and FOPID curves (and every perturbation) see the same noise realization. The controllers
//! are the best spline designs (as in Table 4), the paper's choice for its figures.

use crate::microgrid::{Model, Trace};
use crate::paper::TABLE4;
use crate::runs::{microgrid_model, RunRecord, ROWS};
use crate::tables::{perturbed_model, runs_of, spline_best};
use crate::{common_seeds, fmt_sig, median, ReproduceError, Settings};
use krigopt_report::{line_chart_svg, Series, PALETTE};
use serde_json::Value;

/// Numbers measured while drawing, used by the claims and the limiter table.
pub struct FigureFacts {
    pub switching: Vec<SwitchFact>,
    pub limiters_markdown: String,
    pub limiters_csv: String,
}

/// Switch-on events of one switching run.
pub struct SwitchFact {
    pub controller: &'static str,
    pub mode: &'static str,
    pub switch_ons: usize,
    pub median_interval: Option<f64>,
}

const PANEL_W: u32 = 800;
const PANEL_H: u32 = 500;
const TITLE_H: u32 = 40;

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// One SVG holding the panels in a grid of `cols` columns under the figure's title.
pub fn compose(title: &str, panels: &[String], cols: usize) -> String {
    let cols = cols.max(1).min(panels.len().max(1));
    let rows = panels.len().div_ceil(cols);
    let (w, h) = (cols as u32 * PANEL_W, TITLE_H + rows as u32 * PANEL_H);
    let mut svg = format!(
        "<svg width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" xmlns=\"http://www.w3.org/2000/svg\">\n<title>{t}</title>\n<rect width=\"{w}\" height=\"{h}\" fill=\"white\"/>\n<text x=\"{cx}\" y=\"28\" font-family=\"sans-serif\" font-size=\"24\" text-anchor=\"middle\">{t}</text>\n",
        t = xml_escape(title),
        cx = w / 2
    );
    for (i, p) in panels.iter().enumerate() {
        let (x, y) = (
            (i % cols) as u32 * PANEL_W,
            TITLE_H + (i / cols) as u32 * PANEL_H,
        );
        svg.push_str(&p.replacen("<svg ", &format!("<svg x=\"{x}\" y=\"{y}\" "), 1));
        svg.push('\n');
    }
    svg.push_str("</svg>\n");
    svg
}

fn chart(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: Vec<(String, Vec<(f64, f64)>)>,
    log_y: bool,
) -> Result<String, ReproduceError> {
    let s: Vec<Series<'_>> = series
        .iter()
        .enumerate()
        .map(|(i, (label, points))| Series {
            label,
            points: points.clone(),
            color: PALETTE[i % PALETTE.len()],
        })
        .collect();
    line_chart_svg(title, x_label, y_label, &s, log_y)
        .map_err(|e| ReproduceError::Run(format!("drawing '{title}': {e}")))
}

fn traced(model: &Model, x: &[f64], seed: u64, every: usize) -> Result<Trace, ReproduceError> {
    model.trace(x, seed, every).map_err(ReproduceError::Run)
}

/// The model of `base`'s configuration with `switching` set to `mode`.
fn with_switching(settings: &Settings, base: &Model, mode: &str) -> Result<Model, ReproduceError> {
    let mut doc = base.config().clone();
    doc.insert("switching".into(), Value::String(mode.into()));
    settings.microgrid.model(&doc).map_err(ReproduceError::Run)
}

/// (t, signal) pairs with t0 ≤ t ≤ t1.
fn window(tr: &Trace, signal: &[f64], t0: f64, t1: f64) -> Vec<(f64, f64)> {
    tr.t.iter()
        .zip(signal)
        .filter(|(t, _)| **t >= t0 - 1e-9 && **t <= t1 + 1e-9)
        .map(|(t, v)| (*t, *v))
        .collect()
}

/// dP/dt between consecutive recorded points (the trace must record every step).
fn rate(tr: &Trace, signal: &[f64], t0: f64, t1: f64) -> Vec<(f64, f64)> {
    tr.t.windows(2)
        .zip(signal.windows(2))
        .filter(|(t, _)| t[1] >= t0 && t[1] <= t1)
        .map(|(t, v)| (t[1], (v[1] - v[0]) / (t[1] - t[0])))
        .collect()
}

fn sum(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| x + y).collect()
}

/// Times of OFF→ON switching events.
fn switch_on_times(tr: &Trace) -> Vec<f64> {
    tr.switch_on
        .windows(2)
        .zip(tr.t.iter().skip(1))
        .filter(|(s, _)| s[0] < 0.5 && s[1] >= 0.5)
        .map(|(_, t)| *t)
        .collect()
}

/// Convergence statistics over runs: for each evaluation k, (mean, median, best, worst) of
/// the best J so far.
fn convergence(runs: &[&RunRecord]) -> StatCurves {
    let curves: Vec<Vec<Option<f64>>> = runs.iter().map(|r| r.best_so_far()).collect();
    let len = curves.iter().map(Vec::len).max().unwrap_or(0);
    let mut out: StatCurves = Default::default();
    for k in 0..len {
        let v: Vec<f64> = curves
            .iter()
            .filter_map(|c| c.get(k).copied().flatten())
            .collect();
        if v.is_empty() {
            continue;
        }
        let x = (k + 1) as f64;
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let best = v.iter().copied().fold(f64::INFINITY, f64::min);
        let worst = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        out[0].push((x, mean));
        out[1].push((x, median(&v)));
        out[2].push((x, best));
        out[3].push((x, worst));
    }
    out
}

const STAT_NAMES: [&str; 4] = ["mean", "median", "best", "worst"];

/// One curve per statistic of [`STAT_NAMES`].
type StatCurves = [Vec<(f64, f64)>; 4];

/// Every figure (file name, SVG) and the measured facts.
pub fn all(
    settings: &Settings,
    runs: &[RunRecord],
) -> Result<(Vec<(String, String)>, FigureFacts), ReproduceError> {
    let seed = common_seeds(1)[0];
    let ctrls: Vec<&'static str> = settings.controllers.clone();
    let mut designs = Vec::new();
    for &c in &ctrls {
        designs.push((c, microgrid_model(settings, c)?, spline_best(runs, c)?));
    }
    let name = |c: &str| c.to_uppercase();
    let mut figs = Vec::new();
    let t_end = designs.first().map_or(220.0, |(_, model, _)| {
        model.number("t_end").unwrap_or(220.0)
    });

    // Fig. 4: one realization of the disturbances (independent of the controller).
    let (_, cfg0, x0) = &designs[0];
    let tr = traced(cfg0, x0, seed, 10)?;
    let title = "Fig. 4 — One realization of the generated and demand powers";
    let panel = chart(
        &format!(
            "wind, PV and load powers (each noise draw held {} s)",
            cfg0.number("noise_hold").map_err(ReproduceError::Run)?
        ),
        "time (s)",
        "power (pu)",
        vec![
            ("wind χ_w·Γ_w".into(), window(&tr, &tr.p_w_in, 0.0, t_end)),
            ("WTG output".into(), window(&tr, &tr.p_wtg, 0.0, t_end)),
            ("PV χ_s·Γ_s".into(), window(&tr, &tr.p_pv, 0.0, t_end)),
            ("load P_L".into(), window(&tr, &tr.p_l, 0.0, t_end)),
        ],
        false,
    )?;
    figs.push(("fig04.svg".to_string(), compose(title, &[panel], 1)));

    // Fig. 5 and 6: the best PID vs FOPID.
    let mut traces = Vec::new();
    for (c, cfg, x) in &designs {
        traces.push((*c, traced(cfg, x, seed, 10)?));
    }
    let sig = |f: &dyn Fn(&Trace) -> Vec<f64>| -> Vec<(String, Vec<(f64, f64)>)> {
        traces
            .iter()
            .map(|(c, tr)| (name(c), window(tr, &f(tr), 0.0, t_end)))
            .collect()
    };
    let title = "Fig. 5 — Δf, u and ΔP with the best spline PID and FOPID";
    let panels = vec![
        chart(
            "frequency deviation",
            "time (s)",
            "Δf (Hz)",
            sig(&|t| t.df.clone()),
            false,
        )?,
        chart(
            "control signal",
            "time (s)",
            "u (pu)",
            sig(&|t| t.u.clone()),
            false,
        )?,
        chart(
            "deficit/excess power",
            "time (s)",
            "ΔP (pu)",
            sig(&|t| t.dp.clone()),
            false,
        )?,
    ];
    figs.push(("fig05.svg".into(), compose(title, &panels, 1)));
    let title = "Fig. 6 — Unit powers with the best spline PID and FOPID";
    let panels = vec![
        chart(
            "flywheel P_FESS",
            "time (s)",
            "power (pu)",
            sig(&|t| t.p_fess.clone()),
            false,
        )?,
        chart(
            "battery P_BESS",
            "time (s)",
            "power (pu)",
            sig(&|t| t.p_bess.clone()),
            false,
        )?,
        chart(
            "fuel cell P_FC",
            "time (s)",
            "power (pu)",
            sig(&|t| t.p_fc.clone()),
            false,
        )?,
        chart(
            "diesel P_DEG",
            "time (s)",
            "power (pu)",
            sig(&|t| t.p_deg.clone()),
            false,
        )?,
    ];
    figs.push(("fig06.svg".into(), compose(title, &panels, 2)));

    // Figs. 7–9: convergence over the runs.
    for (file, c) in [("fig07.svg", "pid"), ("fig08.svg", "fopid")] {
        if !ctrls.contains(&c) {
            continue;
        }
        let per_row: Vec<(&str, StatCurves)> = ROWS
            .iter()
            .filter(|r| r.id != "ga")
            .map(|r| (r.label, convergence(&runs_of(runs, r.id, c))))
            .collect();
        let mut panels = Vec::new();
        // Every kriging row starts from the same SLHD (same seed), so the curves coincide over
        // the design; drawing only the adaptive phase keeps the axis on the differences.
        let from = settings.initial.min(settings.budget.saturating_sub(1)) as f64;
        for (s, stat) in STAT_NAMES.iter().enumerate() {
            let series = per_row
                .iter()
                .map(|(label, curves)| {
                    let pts = curves[s].iter().copied().filter(|p| p.0 >= from).collect();
                    (label.to_string(), pts)
                })
                .collect();
            panels.push(chart(
                &format!(
                    "{stat} of {} runs (from the end of the {}-point design)",
                    settings.runs, settings.initial
                ),
                "evaluations",
                "best J so far (Hz²·s)",
                series,
                true,
            )?);
        }
        let title = format!(
            "Fig. {} — Convergence of the kriging optimizers, {}",
            if c == "pid" { 7 } else { 8 },
            name(c)
        );
        figs.push((file.into(), compose(&title, &panels, 2)));
    }
    let mut panels = Vec::new();
    for &c in &ctrls {
        let curves = convergence(&runs_of(runs, "ga", c));
        let series = STAT_NAMES
            .iter()
            .zip(curves)
            .map(|(s, v)| (s.to_string(), v))
            .collect();
        panels.push(chart(
            &format!("GA, {}, {} runs", name(c), settings.runs),
            "evaluations",
            "best J so far (Hz²·s)",
            series,
            true,
        )?);
    }
    figs.push((
        "fig09.svg".into(),
        compose("Fig. 9 — Convergence of the GA", &panels, 2),
    ));

    // Figs. 10–11: Δf under each perturbation.
    for (file, sign, word) in [
        ("fig10.svg", 1.0, "increase"),
        ("fig11.svg", -1.0, "decrease"),
    ] {
        let mut panels = Vec::new();
        for p in TABLE4.iter() {
            let mut series = Vec::new();
            for (c, _, x) in &designs {
                let model = perturbed_model(settings, c, p.key, 1.0 + sign * p.fraction)?;
                let tr = traced(&model, x, seed, 10)?;
                series.push((name(c), window(&tr, &tr.df, 100.0, t_end)));
            }
            panels.push(chart(
                &format!(
                    "{} {}{}%",
                    p.label,
                    if sign > 0.0 { "+" } else { "−" },
                    p.fraction * 100.0
                ),
                "time (s)",
                "Δf (Hz)",
                series,
                false,
            )?);
        }
        let title = format!(
            "Fig. {} — Δf for an {word} of each parameter (best spline PID vs FOPID)",
            if sign > 0.0 { 10 } else { 11 }
        );
        figs.push((file.into(), compose(&title, &panels, 2)));
    }

    // Fig. 12: switching transients; facts from full-resolution traces.
    let mut switching = Vec::new();
    let mut panels = Vec::new();
    for mode in ["min_on", "naive"] {
        let mut df = Vec::new();
        let mut power = Vec::new();
        for (c, base, x) in &designs {
            let model = with_switching(settings, base, mode)?;
            let tr = traced(&model, x, seed, 1)?;
            let ons = switch_on_times(&tr);
            let intervals: Vec<f64> = ons.windows(2).map(|w| w[1] - w[0]).collect();
            switching.push(SwitchFact {
                controller: c,
                mode: if mode == "min_on" { "min_on" } else { "naive" },
                switch_ons: ons.len(),
                median_interval: (!intervals.is_empty()).then(|| median(&intervals)),
            });
            // Chattering switches every few steps: a 1 s window shows it; min_on needs ~60 s.
            let (t0, t1) = if mode == "min_on" {
                (95.0, 160.0)
            } else {
                (100.0, 101.0)
            };
            df.push((name(c), window(&tr, &tr.df, t0, t1)));
            power.push((name(c), window(&tr, &sum(&tr.p_fc, &tr.p_deg), t0, t1)));
        }
        panels.push(chart(
            &format!("Δf, switching = {mode}"),
            "time (s)",
            "Δf (Hz)",
            df,
            false,
        )?);
        panels.push(chart(
            &format!("P_FC + P_DEG, switching = {mode}"),
            "time (s)",
            "power (pu)",
            power,
            false,
        )?);
    }
    figs.push((
        "fig12.svg".into(),
        compose(
            "Fig. 12 — Transients due to on-off switching of FC and DEG",
            &panels,
            2,
        ),
    ));

    // Fig. 13: limiter activity, nominal and with min_on switching. Under switching only the
    // storage units are shown: the FC and DEG traces are gated after their limiters, so their
    // differences there are disconnections, not limiter rates.
    let mut panels = Vec::new();
    let mut md = format!(
        "Share of the steps in (100, {t_end}] s at which a unit's output is rate-limited (|ΔP| = rate·dt) or saturated (at a bound), best spline controllers, one common realization.\n\n| unit | switching | controller | rate-limited | saturated |\n|---|---|---|---|---|\n"
    );
    let mut csv =
        String::from("unit,switching,controller,rate_limited_fraction,saturated_fraction\n");
    let mut full = Vec::new();
    for mode in ["off", "min_on"] {
        for (c, base, x) in &designs {
            let model = with_switching(settings, base, mode)?;
            let tr = traced(&model, x, seed, 1)?;
            full.push((mode, *c, model, tr));
        }
    }
    type Pick = fn(&Trace) -> &Vec<f64>;
    let units: [(&str, Pick, &str, &str); 6] = [
        ("FESS", |t| &t.p_fess, "fess", "off"),
        ("BESS", |t| &t.p_bess, "bess", "off"),
        ("FC", |t| &t.p_fc, "fc", "off"),
        ("DEG", |t| &t.p_deg, "deg", "off"),
        ("FESS", |t| &t.p_fess, "fess", "min_on"),
        ("BESS", |t| &t.p_bess, "bess", "min_on"),
    ];
    for (unit, pick, key, mode) in units {
        let mut series = Vec::new();
        let mut r_max = f64::NAN;
        for (_, c, model, tr) in full.iter().filter(|f| f.0 == mode) {
            let num = |k: String| model.number(&k).unwrap_or(f64::NAN);
            let (r, lo, hi) = (
                num(format!("{key}_rate")),
                num(format!("{key}_min")),
                num(format!("{key}_max")),
            );
            r_max = r;
            let sig = pick(tr);
            series.push((name(c), rate(tr, sig, 100.0, 160.0)));
            let rates = rate(tr, sig, 100.0, t_end);
            let limited = rates
                .iter()
                .filter(|p| p.1.abs() >= r * (1.0 - 1e-6))
                .count();
            let in_window: Vec<f64> = window(tr, sig, 100.0 + 1e-6, t_end)
                .iter()
                .map(|p| p.1)
                .collect();
            let sat = in_window
                .iter()
                .filter(|v| (**v - lo).abs() <= 1e-9 || (**v - hi).abs() <= 1e-9)
                .count();
            let fr = limited as f64 / rates.len().max(1) as f64;
            let fs = sat as f64 / in_window.len().max(1) as f64;
            md.push_str(&format!(
                "| {unit} | {mode} | {} | {:.1}% | {:.1}% |\n",
                name(c),
                fr * 100.0,
                fs * 100.0
            ));
            csv.push_str(&format!("{unit},{mode},{c},{fr},{fs}\n"));
        }
        let span = |v: f64| vec![(100.0, v), (160.0, v)];
        series.push(("+rate limit".into(), span(r_max)));
        series.push(("−rate limit".into(), span(-r_max)));
        panels.push(chart(
            &format!(
                "{unit}: dP/dt, switching = {mode} (limit ±{} pu/s)",
                fmt_sig(r_max)
            ),
            "time (s)",
            "dP/dt (pu/s)",
            series,
            false,
        )?);
    }
    figs.push((
        "fig13.svg".into(),
        compose(
            "Fig. 13 — Rate-limiter activity of the storage and supply units",
            &panels,
            2,
        ),
    ));
    Ok((
        figs,
        FigureFacts {
            switching,
            limiters_markdown: md,
            limiters_csv: csv,
        },
    ))
}
