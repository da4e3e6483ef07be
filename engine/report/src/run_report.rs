//! The report of a run or a serve session: `convergence.svg`, `importance.svg`, `slices.svg`
//! and `report.html`, which holds all three and the tables a user looks for (the best point by
//! name with its outputs, the run's facts and warnings, the best trials), self-contained (no
//! script or style from elsewhere), so it opens from a mail attachment as well as from disk.

use crate::pareto_plot::{pareto_svg, ParetoPlot};
use crate::svg::{esc, tick_label, Axis, Chart, Mark, Scale, Shape, PALETTE};
use crate::trace_plot::trace_svg;
use krigopt::journal::ResultRecord;
use krigopt::kriging::{Correlation, KrigingModel};
use krigopt::optimizer::{Direction, Optimizer, Origin, Status};
use krigopt::run::Summary;
use krigopt::space::{Dimension, Scale as SpaceScale};
use krigopt::strategy::surrogate::{SurrogateSettings, YTransform};
use krigopt::trace::{to_csv, BEST_TRACE_CSV, BEST_TRACE_SVG};
use krigopt_evaluators::Trace;
use std::fmt::Write;
use std::path::{Path, PathBuf};

pub const REPORT_FILE: &str = "report.html";
pub const CONVERGENCE_FILE: &str = "convergence.svg";
pub const IMPORTANCE_FILE: &str = "importance.svg";
pub const SLICES_FILE: &str = "slices.svg";
pub const PARETO_FILE: &str = "pareto.svg";

/// What a report is made of.
pub struct RunReport<'a> {
    /// The problem's name (the plugin, the built-in, the command).
    pub problem: &'a str,
    /// The objective's name (the first output).
    pub objective: &'a str,
    pub optimizer: &'a Optimizer,
    pub summary: &'a Summary,
    /// The journal's result records (outputs and spreads of each trial).
    pub records: &'a [ResultRecord],
    /// `config.toml`, shown at the end of the page.
    pub config: Option<&'a str>,
    /// The best trial's time series, when the evaluator records traces.
    pub trace: Option<BestTrace<'a>>,
}

/// The trace of the best trial's replicate, with what identifies it.
pub struct BestTrace<'a> {
    pub trace: &'a Trace,
    pub trial: u64,
    pub replicate: u64,
    pub seed: u64,
}

impl BestTrace<'_> {
    fn svg(&self, title: &str) -> Option<String> {
        let note = format!(
            "trial {}, replicate {} (seed {}): {} samples",
            self.trial,
            self.replicate,
            self.seed,
            self.trace.len()
        );
        trace_svg(self.trace, title, &note)
    }
}

/// The robust top of the y axis: values beyond Q3 + 3·IQR (in the axis's own scale) are drawn
/// as triangles at the edge, so one diverged trial does not squash the rest into a line.
fn clip_top(values: &[f64], scale: Scale) -> f64 {
    let mut t: Vec<f64> = values.iter().map(|v| scale.forward(*v)).collect();
    t.sort_by(f64::total_cmp);
    let max = t.last().copied().unwrap_or(1.0);
    if t.len() < 8 {
        return f64::INFINITY;
    }
    let q = |p: f64| t[((t.len() - 1) as f64 * p).round() as usize];
    let (q1, q3) = (q(0.25), q(0.75));
    let fence = q3 + 3.0 * (q3 - q1).max(1e-12 * q3.abs().max(1.0));
    match fence >= max {
        // Nothing to clip (and no round trip through the scale to move the largest value).
        true => f64::INFINITY,
        false => scale.inverse(fence),
    }
}

/// Contiguous runs of design trials (initial design, restarts, warm start) as (first, last,
/// caption), in trial numbers.
fn design_spans(opt: &Optimizer) -> Vec<(u64, u64, String)> {
    let mut spans: Vec<(u64, u64, String)> = Vec::new();
    let mut restarts = 0;
    let mut prev: Option<Origin> = None;
    for t in opt.trials() {
        let caption = match t.origin {
            Origin::Design => Some("initial design".to_string()),
            Origin::Restart => Some(format!("restart {}", restarts + 1)),
            Origin::WarmStart => Some("warm start".to_string()),
            Origin::Strategy => None,
        };
        match (caption, prev == Some(t.origin)) {
            (Some(_), true) => {
                if let Some(last) = spans.last_mut() {
                    last.1 = t.id;
                }
            }
            (Some(c), false) => {
                if t.origin == Origin::Restart {
                    restarts += 1;
                }
                spans.push((t.id, t.id, c));
            }
            (None, _) => {}
        }
        prev = Some(t.origin);
    }
    spans
}

impl RunReport<'_> {
    fn direction(&self) -> Direction {
        self.optimizer.config().direction
    }

    fn title(&self, what: &str) -> String {
        format!(
            "{what}: {} ({}, {})",
            self.problem,
            self.objective,
            self.sense()
        )
    }

    fn sense(&self) -> &'static str {
        match self.direction() {
            Direction::Minimize => "minimised",
            Direction::Maximize => "maximised",
        }
    }

    /// [`clip_top`] when lower is better. When higher is better the outliers worth clipping
    /// (diverged, failed-like values) are the low ones and the best values are at the top, so
    /// nothing is clipped: capping would cut off the very values the run looks for.
    fn clip(&self, values: &[f64], scale: Scale) -> f64 {
        match self.direction() {
            Direction::Minimize => clip_top(values, scale),
            Direction::Maximize => f64::INFINITY,
        }
    }

    /// Best so far as a staircase over every evaluation as a dot, failures as crosses at the
    /// top, the designs shaded, outliers clipped at the top edge.
    pub fn convergence_svg(&self) -> String {
        let opt = self.optimizer;
        let ok: Vec<(f64, f64)> = opt
            .trials()
            .iter()
            .filter_map(|t| match t.status {
                Status::Ok { y } => Some(((t.id + 1) as f64, y)),
                _ => None,
            })
            .collect();
        let ys: Vec<f64> = ok.iter().map(|p| p.1).collect();
        let scale = Scale::for_values(&ys);
        let drawable: Vec<f64> = ys
            .iter()
            .copied()
            .filter(|y| scale != Scale::Log || *y > 0.0)
            .collect();
        let top = self.clip(&drawable, scale);
        let shown: Vec<f64> = drawable.iter().copied().filter(|y| *y <= top).collect();
        let n = opt.trials().len().max(1) as f64;
        let mut y_axis = Axis::covering(
            &format!(
                "{} ({} is better)",
                self.objective,
                match self.direction() {
                    Direction::Minimize => "lower",
                    Direction::Maximize => "higher",
                }
            ),
            scale,
            &shown,
        );
        let x_axis = Axis {
            label: "trial".into(),
            scale: Scale::Linear,
            lo: 0.5,
            hi: n + 0.5,
        };
        // Room at the top for the edge markers.
        let edge = y_axis.hi;
        y_axis.hi = scale
            .inverse(scale.forward(edge) + 0.02 * (scale.forward(edge) - scale.forward(y_axis.lo)));
        let mut c = Chart::new(&self.title("Convergence"), x_axis, y_axis);
        for (i, (a, b, caption)) in design_spans(opt).into_iter().enumerate() {
            c.marks.push(Mark::Span {
                x0: a as f64 + 0.5,
                x1: b as f64 + 1.5,
                color: PALETTE[(i % 3) + 4].into(),
                caption,
            });
        }
        // Infeasible trials (a constrained problem) get their own marker and never set the
        // best so far.
        let infeasible_at = |x: f64| !opt.is_feasible(x as u64 - 1);
        let infeasible: Vec<(f64, f64)> = ok
            .iter()
            .copied()
            .filter(|p| p.1 <= top && infeasible_at(p.0))
            .collect();
        let inside: Vec<(f64, f64)> = ok
            .iter()
            .copied()
            .filter(|p| p.1 <= top && !infeasible_at(p.0))
            .collect();
        let clipped: Vec<(f64, f64)> = ok.iter().copied().filter(|p| p.1 > top).collect();
        c.marks.push(Mark::Points {
            points: inside,
            color: PALETTE[0].into(),
            radius: 3.0,
            shape: Shape::Circle,
            label: Some("evaluation".into()),
        });
        if !infeasible.is_empty() {
            c.marks.push(Mark::Points {
                points: infeasible,
                color: PALETTE[5].into(),
                radius: 3.0,
                shape: Shape::Triangle,
                label: Some("infeasible".into()),
            });
        }
        if !clipped.is_empty() {
            c.note = Some(format!(
                "{} value(s) above {} drawn at the top edge (largest {})",
                clipped.len(),
                tick_label(top),
                tick_label(clipped.iter().map(|p| p.1).fold(f64::MIN, f64::max))
            ));
            c.marks.push(Mark::Points {
                points: clipped.iter().map(|p| (p.0, edge)).collect(),
                color: PALETTE[1].into(),
                radius: 4.0,
                shape: Shape::Triangle,
                label: Some("clipped".into()),
            });
        }
        let failed: Vec<(f64, f64)> = opt
            .trials()
            .iter()
            .filter(|t| matches!(t.status, Status::Failed { .. }))
            .map(|t| ((t.id + 1) as f64, edge))
            .collect();
        if !failed.is_empty() {
            c.marks.push(Mark::Points {
                points: failed,
                color: PALETTE[3].into(),
                radius: 4.0,
                shape: Shape::Cross,
                label: Some("failed".into()),
            });
        }
        let sign = self.direction().sign();
        let mut best = f64::INFINITY;
        let mut stairs = Vec::new();
        for t in opt.trials() {
            if let (Status::Ok { y }, true) = (&t.status, opt.is_feasible(t.id)) {
                best = best.min(sign * y);
            }
            if best.is_finite() {
                stairs.push(((t.id + 1) as f64, (sign * best).min(edge)));
            }
        }
        if let Some(&(_, last)) = stairs.last() {
            stairs.push((n + 0.5, last));
        }
        c.marks.push(Mark::Line {
            points: stairs,
            color: PALETTE[2].into(),
            width: 2.5,
            steps: true,
            label: Some("best so far".into()),
        });
        c.render()
    }

    /// The kriging model of the evaluated trials, in the unit cube, on values capped at the
    /// plot's clipping threshold (so a few diverged trials do not dominate it).
    fn model(&self) -> Option<(KrigingModel, f64)> {
        let opt = self.optimizer;
        let ok: Vec<(&[f64], f64)> = opt
            .trials()
            .iter()
            .filter_map(|t| match t.status {
                Status::Ok { y } => Some((t.u.as_slice(), y)),
                _ => None,
            })
            .collect();
        if ok.len() < 3 {
            return None;
        }
        let ys: Vec<f64> = ok.iter().map(|p| p.1).collect();
        let top = self.clip(&ys, Scale::Linear);
        let x: Vec<Vec<f64>> = ok.iter().map(|p| p.0.to_vec()).collect();
        let y: Vec<f64> = ys.iter().map(|v| v.min(top)).collect();
        let settings = SurrogateSettings {
            y_transform: YTransform::None,
            ..SurrogateSettings::default()
        };
        let s = settings.fit(&x, &y, opt.config().seed).ok()??;
        Some((s.model, top))
    }

    /// Each input's relevance: the inverse length-scale of the fitted correlation, per unit
    /// of the input's range, relative to the largest.
    fn relevance(model: &KrigingModel) -> Vec<f64> {
        let d = model.dim;
        let th = |k: usize| match model.theta.len() {
            1 => model.theta[0],
            _ => model.theta[k.min(model.theta.len() - 1)],
        };
        let inv: Vec<f64> = (0..d)
            .map(|k| {
                let t = th(k).max(0.0);
                let per_normalised = match model.correlation {
                    Correlation::Gauss => t.sqrt(),
                    Correlation::ExpG => {
                        let p = model.theta.last().copied().unwrap_or(1.0).max(1e-9);
                        t.powf(1.0 / p)
                    }
                    _ => t,
                };
                per_normalised / model.std_x.get(k).copied().unwrap_or(1.0).max(1e-300)
            })
            .collect();
        let max = inv.iter().copied().fold(0.0, f64::max);
        inv.iter()
            .map(|v| if max > 0.0 { v / max } else { 0.0 })
            .collect()
    }

    /// A bar per input: how fast the fitted model varies along it.
    pub fn importance_svg(&self, model: &KrigingModel) -> String {
        // One θ per searched input: fixed inputs have none.
        let names: Vec<String> = self
            .optimizer
            .space()
            .free_dims()
            .map(|d| d.name.clone())
            .collect();
        let rel = Self::relevance(model);
        let x = Axis {
            label: "relevance (inverse length-scale of the fitted kriging model, largest = 1)"
                .into(),
            scale: Scale::Linear,
            lo: 0.0,
            hi: 1.05,
        };
        let y = Axis {
            label: String::new(),
            scale: Scale::Linear,
            lo: 0.0,
            hi: 1.0,
        };
        let mut c = Chart::new(&self.title("Input importance"), x, y);
        c.height = (120.0 + 34.0 * names.len() as f64).min(900.0);
        c.note = Some(format!(
            "{} correlation, fitted to every evaluation",
            model.correlation
        ));
        c.marks.push(Mark::Bars {
            labels: names,
            values: rel,
            color: PALETTE[0].into(),
        });
        c.render()
    }

    /// One panel per input: the model's mean through the best point along that input, ±2σ, the
    /// best point marked.
    pub fn slices_svg(&self, model: &KrigingModel, top: f64) -> Option<String> {
        let opt = self.optimizer;
        let best = opt.best()?;
        let space = opt.space();
        // The searched inputs with their index in a user point (fixed inputs have no slice).
        let dims: Vec<(usize, &Dimension)> = space
            .dims()
            .iter()
            .enumerate()
            .filter(|(_, d)| d.fixed.is_none())
            .collect();
        if dims.is_empty() {
            return None;
        }
        let cols = if dims.len() <= 2 { dims.len() } else { 3 };
        let rows = dims.len().div_ceil(cols);
        let (pw, ph) = (420.0, 300.0);
        let mut panels = Vec::new();
        for (k, &(full, d)) in dims.iter().enumerate() {
            let steps = 80;
            let mut xs: Vec<f64> = Vec::new();
            let (mut mu, mut lo, mut hi) = (Vec::new(), Vec::new(), Vec::new());
            for i in 0..=steps {
                let mut u = best.u.clone();
                u[k] = i as f64 / steps as f64;
                // The model is judged where a point would be evaluated: an integer or a level
                // (snapped), in user units on the input's own scale.
                let u = space.snap(&u);
                let x = space.from_unit(&u)[full];
                if xs.last() == Some(&x) {
                    continue;
                }
                let (m, mse) = model.predict_with_mse(&u);
                let s = 2.0 * mse.max(0.0).sqrt();
                xs.push(x);
                mu.push(m);
                lo.push(m - s);
                hi.push(m + s);
            }
            let mut all = mu.clone();
            all.extend(&lo);
            all.extend(&hi);
            let x_axis = Axis {
                label: d.name.clone(),
                scale: match d.scale {
                    SpaceScale::Log => Scale::Log,
                    SpaceScale::Linear => Scale::Linear,
                },
                lo: d.lower,
                hi: d.upper,
            };
            let y_axis = Axis::covering(self.objective, Scale::Linear, &all);
            let mut c = Chart::new(&format!("along {}", d.name), x_axis, y_axis);
            c.width = pw;
            c.height = ph;
            c.marks.push(Mark::Band {
                x: xs.clone(),
                lo,
                hi,
                color: PALETTE[0].into(),
                label: (k == 0).then(|| "±2σ".to_string()),
            });
            c.marks.push(Mark::Line {
                points: xs.iter().copied().zip(mu).collect(),
                color: PALETTE[0].into(),
                width: 2.0,
                steps: false,
                label: (k == 0).then(|| "kriging mean".to_string()),
            });
            c.marks.push(Mark::VLine {
                x: best.x[full],
                color: PALETTE[3].into(),
            });
            panels.push(c.render());
        }
        let (w, h) = (pw * cols as f64, ph * rows as f64 + 50.0);
        let mut o = format!(
            r##"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif"><rect width="100%" height="100%" fill="white"/><text x="{}" y="22" font-size="15" font-weight="bold" text-anchor="middle">{}</text><text x="{}" y="40" font-size="12" fill="#555" text-anchor="middle">{}</text>"##,
            w / 2.0,
            esc(&self.title("The surrogate through the best point")),
            w / 2.0,
            esc(&match top.is_finite() {
                true => format!(
                    "dashed: the best trial ({}); values above {} capped for the fit",
                    best.id,
                    tick_label(top)
                ),
                false => format!("dashed: the best trial ({})", best.id),
            })
        );
        for (i, p) in panels.iter().enumerate() {
            let (cx, cy) = ((i % cols) as f64 * pw, 50.0 + (i / cols) as f64 * ph);
            o.push_str(&p.replacen("<svg ", &format!("<svg x=\"{cx}\" y=\"{cy}\" "), 1));
        }
        o.push_str("</svg>");
        Some(o)
    }

    /// `pareto.svg` of a run with several objectives: every successful trial's objectives,
    /// the front and the hypervolume's reference point (None with one objective).
    pub fn pareto_figure(&self) -> Option<String> {
        let opt = self.optimizer;
        let m = opt.multi_objective()?;
        let roles = &opt.config().roles;
        let names: Vec<String> = m.indices().iter().map(|&k| roles.name(k)).collect();
        let evaluated: Vec<Vec<f64>> = opt
            .trials()
            .iter()
            .filter_map(|t| opt.objective_values(t.id))
            .collect();
        let front: Vec<Vec<f64>> = self
            .summary
            .pareto
            .iter()
            .map(|p| p.objectives.0.iter().map(|(_, v)| *v).collect())
            .collect();
        let hv = self.summary.hypervolume.as_ref();
        let note = match hv {
            Some(h) => format!(
                "hypervolume {} w.r.t. ({}){}; {} evaluations",
                num(h.value),
                h.reference
                    .iter()
                    .map(|v| num(*v))
                    .collect::<Vec<_>>()
                    .join(", "),
                if h.derived { ", derived" } else { "" },
                self.summary.evaluations
            ),
            None => format!("{} evaluations", self.summary.evaluations),
        };
        let signs = vec![opt.config().direction.sign(); names.len()];
        let title = format!("Pareto front: {}", self.problem);
        pareto_svg(&ParetoPlot {
            title: &title,
            names: &names,
            signs: &signs,
            evaluated: &evaluated,
            front: &front,
            reference: hv.map(|h| h.reference.as_slice()),
            note: &note,
            highlights: &[],
        })
    }

    /// Writes the figures and `report.html` into `dir`; returns the files written.
    pub fn write(&self, dir: &Path) -> std::io::Result<Vec<PathBuf>> {
        let mut written = Vec::new();
        let mut put = |name: &str, text: &str| -> std::io::Result<()> {
            let p = dir.join(name);
            std::fs::write(&p, text)?;
            written.push(p);
            Ok(())
        };
        let convergence = self.convergence_svg();
        put(CONVERGENCE_FILE, &convergence)?;
        let model = self.model();
        let importance = model.as_ref().map(|(m, _)| self.importance_svg(m));
        let slices = model.as_ref().and_then(|(m, top)| self.slices_svg(m, *top));
        if let Some(s) = &importance {
            put(IMPORTANCE_FILE, s)?;
        }
        if let Some(s) = &slices {
            put(SLICES_FILE, s)?;
        }
        let trace = self
            .trace
            .as_ref()
            .and_then(|t| t.svg(&self.title("The best trial's trace")));
        if let Some(t) = &self.trace {
            put(BEST_TRACE_CSV, &to_csv(t.trace))?;
        }
        if let Some(svg) = &trace {
            put(BEST_TRACE_SVG, svg)?;
        }
        let pareto = self.pareto_figure();
        if let Some(svg) = &pareto {
            put(PARETO_FILE, svg)?;
        }
        let html = self.html(
            &convergence,
            importance.as_deref(),
            slices.as_deref(),
            trace.as_deref(),
            pareto.as_deref(),
        );
        put(REPORT_FILE, &html)?;
        Ok(written)
    }

    /// The page, holding the figures [`RunReport::write`] drew.
    pub fn html(
        &self,
        convergence: &str,
        importance: Option<&str>,
        slices: Option<&str>,
        trace: Option<&str>,
        pareto: Option<&str>,
    ) -> String {
        let s = self.summary;
        let mut o = String::new();
        let _ = write!(
            o,
            r#"<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>krigopt report: {p}</title><style>
body{{font-family:sans-serif;max-width:1320px;margin:2em auto;padding:0 1em;color:#222}}
table{{border-collapse:collapse;margin:0.5em 0 1.5em}}td,th{{border:1px solid #ccc;padding:3px 8px;text-align:right}}
th{{background:#f3f3f3}}td.l,th.l{{text-align:left}}figure{{margin:1em 0}}svg{{max-width:100%;height:auto}}
.warn{{background:#fff4e5;border-left:4px solid #e69500;padding:6px 10px;margin:4px 0}}pre{{background:#f6f6f6;padding:8px;overflow:auto}}
</style></head><body><h1>{p}: {obj}, {sense}</h1>"#,
            p = esc(self.problem),
            obj = esc(self.objective),
            sense = self.sense()
        );
        for w in &s.warnings {
            let _ = write!(o, r#"<p class="warn">{}</p>"#, esc(w));
        }
        o.push_str(r#"<h2>Best trial</h2><table id="best">"#);
        match &s.best {
            Some(b) => {
                let _ = write!(
                    o,
                    r#"<tr><th class="l">trial</th><td>{}</td></tr><tr><th class="l">{}</th><td>{}{}</td></tr>"#,
                    b.trial,
                    esc(self.objective),
                    num(b.y),
                    b.y_std
                        .map_or(String::new(), |s| format!(" ± {} (replicate std)", num(s)))
                );
                for (name, v) in &b.params.0 {
                    let flag = if b.on_bound.contains(name) {
                        " (on a bound)"
                    } else {
                        ""
                    };
                    let _ = write!(
                        o,
                        r#"<tr><th class="l">{}</th><td>{}{flag}</td></tr>"#,
                        esc(name),
                        num(*v)
                    );
                }
                for (name, v) in &b.outputs.0 {
                    let _ = write!(
                        o,
                        r#"<tr><th class="l">{} (output)</th><td>{}</td></tr>"#,
                        esc(name),
                        num(*v)
                    );
                }
            }
            None => o.push_str(r#"<tr><td class="l">no successful evaluation</td></tr>"#),
        }
        o.push_str("</table>");
        let _ = write!(
            o,
            r#"<h2>Run</h2><table id="facts"><tr><th class="l">evaluations</th><td>{}</td></tr><tr><th class="l">failed</th><td>{}</td></tr><tr><th class="l">budget</th><td>{}</td></tr><tr><th class="l">strategy</th><td>{}</td></tr><tr><th class="l">seed</th><td>{}</td></tr><tr><th class="l">replicates per trial</th><td>{}</td></tr><tr><th class="l">restarts</th><td>{}</td></tr><tr><th class="l">wall time</th><td>{:.1} s</td></tr></table>"#,
            s.evaluations,
            s.failures,
            s.budget.map_or("unbounded".into(), |b| b.to_string()),
            esc(&s.strategy),
            s.seed,
            s.repeats,
            s.restarts,
            s.wall_time
        );
        if let Some(svg) = pareto {
            let _ = write!(
                o,
                r#"<h2>Pareto front</h2><p>{} trials on the front; the best trial above is its member best in the first objective.</p><figure id="fig-pareto">{svg}</figure>"#,
                s.pareto.len()
            );
        }
        let _ = write!(
            o,
            r#"<h2>Convergence</h2><figure id="fig-convergence">{convergence}</figure>"#
        );
        if let Some(svg) = importance {
            let _ = write!(
                o,
                r#"<h2>Input importance</h2><figure id="fig-importance">{svg}</figure>"#
            );
        }
        if let Some(svg) = slices {
            let _ = write!(
                o,
                r#"<h2>Surrogate slices</h2><figure id="fig-slices">{svg}</figure>"#
            );
        }
        if let Some(svg) = trace {
            let _ = write!(
                o,
                r#"<h2>The best trial's trace</h2><p>The time series of the best trial's evaluation, also in <a href="{BEST_TRACE_CSV}">{BEST_TRACE_CSV}</a>.</p><figure id="fig-trace">{svg}</figure>"#
            );
        }
        self.best_trials_table(&mut o);
        if let Some(cfg) = self.config {
            let _ = write!(o, "<h2>Configuration</h2><pre>{}</pre>", esc(cfg));
        }
        // A self-check a browser runs when it lays the page out: every figure's drawn size and
        // every table's row count, on the body (tests read it from the rendered DOM).
        o.push_str(
            "<script>(function(){var r=[];document.querySelectorAll('figure svg').forEach(\
             function(s){var b=s.getBBox();r.push(s.parentNode.id+':'+Math.round(b.width)+'x'+\
             Math.round(b.height));});document.querySelectorAll('table').forEach(function(t){\
             r.push(t.id+':'+t.rows.length);});document.body.setAttribute('data-rendered',\
             r.join(' '));})();</script>",
        );
        o.push_str("</body></html>\n");
        o
    }

    /// The ten best trials, by name.
    fn best_trials_table(&self, o: &mut String) {
        let names: Vec<&str> = self
            .optimizer
            .space()
            .dims()
            .iter()
            .map(|d| d.name.as_str())
            .collect();
        let mut ok: Vec<(u64, f64, &[f64])> = self
            .optimizer
            .trials()
            .iter()
            .filter_map(|t| match t.status {
                // With constraints, only feasible trials can be the best.
                Status::Ok { y } if self.optimizer.is_feasible(t.id) => {
                    Some((t.id, y, t.x.as_slice()))
                }
                _ => None,
            })
            .collect();
        // Best first in the run's direction (the highest first when maximising).
        let direction = self.direction();
        ok.sort_by(|a, b| direction.best_first(a.1, b.1));
        o.push_str(r#"<h2>Best trials</h2>"#);
        if self.optimizer.constrained() {
            let infeasible = self
                .optimizer
                .trials()
                .iter()
                .filter(|t| {
                    matches!(t.status, Status::Ok { .. }) && !self.optimizer.is_feasible(t.id)
                })
                .count();
            let _ = write!(
                o,
                "<p>Feasible trials only; {infeasible} successful trial(s) violate a constraint \
                 (triangles in the convergence plot).</p>"
            );
        }
        o.push_str(r#"<table id="trials"><tr><th>trial</th>"#);
        let _ = write!(o, "<th>{}</th>", esc(self.objective));
        for n in &names {
            let _ = write!(o, "<th>{}</th>", esc(n));
        }
        o.push_str("<th class=\"l\">origin</th></tr>");
        for (id, y, x) in ok.iter().take(10) {
            let origin = self
                .records
                .iter()
                .rev()
                .find(|r| r.trial == *id)
                .map_or("", |r| r.origin.as_str());
            let _ = write!(o, "<tr><td>{id}</td><td>{}</td>", num(*y));
            for v in *x {
                let _ = write!(o, "<td>{}</td>", num(*v));
            }
            let _ = write!(o, "<td class=\"l\">{}</td></tr>", esc(origin));
        }
        o.push_str("</table>");
    }
}

/// A number for a table: six significant digits, without trailing zeros.
fn num(v: f64) -> String {
    if !v.is_finite() {
        return "—".into();
    }
    let a = v.abs();
    if a == 0.0 || (1e-3..1e6).contains(&a) {
        let digits = (5 - a.log10().floor().max(-3.0) as i32).clamp(0, 9) as usize;
        let s = format!("{v:.digits$}");
        match s.contains('.') {
            true => s.trim_end_matches('0').trim_end_matches('.').to_string(),
            false => s,
        }
    } else {
        format!("{v:.5e}")
    }
}
