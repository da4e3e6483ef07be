//! krigopt's figures: the report of a run or a serve session ([`run_report`]: convergence,
//! input importance, surrogate slices, `report.html`) and the line charts the paper's
//! reproduction draws ([`line_chart_svg`]), all written with the small SVG writer of [`svg`].
//! Figures are strings; only [`run_report::RunReport::write`] touches files.

pub mod pareto_plot;
pub mod run_report;
pub mod svg;
pub mod trace_plot;

pub use pareto_plot::{pareto_svg, Highlight, ParetoPlot};
pub use run_report::{BestTrace, RunReport, PARETO_FILE, REPORT_FILE};
pub use svg::PALETTE;
use svg::{Axis, Chart, Mark, Scale};
pub use trace_plot::trace_svg;

/// One line series for [`line_chart_svg`].
pub struct Series<'a> {
    pub label: &'a str,
    pub points: Vec<(f64, f64)>,
    pub color: &'static str,
}

/// A titled, labelled line chart as SVG text; `log_y` uses a log10 axis (values ≤ 0 dropped).
pub fn line_chart_svg(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series<'_>],
    log_y: bool,
) -> Result<String, String> {
    let keep = |p: &&(f64, f64)| p.0.is_finite() && p.1.is_finite() && (!log_y || p.1 > 0.0);
    let xs: Vec<f64> = series
        .iter()
        .flat_map(|s| s.points.iter().filter(keep).map(|p| p.0))
        .collect();
    let ys: Vec<f64> = series
        .iter()
        .flat_map(|s| s.points.iter().filter(keep).map(|p| p.1))
        .collect();
    let scale = if log_y { Scale::Log } else { Scale::Linear };
    let mut x = Axis::covering(x_label, Scale::Linear, &xs);
    // The x axis starts and ends at the data (time, evaluations): no margin.
    if let (Some(lo), Some(hi)) = (
        xs.iter().copied().reduce(f64::min),
        xs.iter().copied().reduce(f64::max),
    ) {
        if hi > lo {
            (x.lo, x.hi) = (lo, hi);
        }
    }
    let mut c = Chart::new(title, x, Axis::covering(y_label, scale, &ys));
    c.width = 800.0;
    c.height = 500.0;
    for s in series {
        c.marks.push(Mark::Line {
            points: s.points.iter().filter(keep).copied().collect(),
            color: s.color.to_string(),
            width: 2.0,
            steps: false,
            label: Some(s.label.to_string()),
        });
    }
    Ok(c.render())
}
