//! The figures a user opens after a run (`convergence.svg`), and the line charts the paper's
//! reproduction draws. SVG text is made here; writing it is the caller's business, except for
//! [`write_convergence`].

use krigopt::optimizer::Optimizer;
use krigopt::run::best_so_far;
use plotters::prelude::*;
use std::path::Path;

/// One line series for [`line_chart_svg`].
pub struct Series<'a> {
    pub label: &'a str,
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
}

pub const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// A titled, labelled line chart as SVG text; `log_y` uses a log10 axis (values ≤ 0 dropped).
pub fn line_chart_svg(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series<'_>],
    log_y: bool,
) -> Result<String, String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (800, 500)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let pts = || {
            series
                .iter()
                .flat_map(|s| s.points.iter())
                .filter(|p| p.1.is_finite() && (!log_y || p.1 > 0.0))
        };
        let (x0, x1) = pts().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.0), b.max(p.0))
        });
        let (y0, y1) = pts().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.1), b.max(p.1))
        });
        let (x0, x1) = if x0.is_finite() && x1 > x0 {
            (x0, x1)
        } else {
            (0.0, 1.0)
        };
        let (y0, y1) = if y0.is_finite() && y1 > y0 {
            (y0, y1)
        } else if y0.is_finite() {
            (
                y0 - 0.5 * y0.abs().max(1e-12),
                y0 + 0.5 * y0.abs().max(1e-12),
            )
        } else {
            (0.0, 1.0)
        };
        let mut chart = ChartBuilder::on(&root);
        chart
            .caption(title, ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(75);
        if log_y {
            let mut c = chart
                .build_cartesian_2d(x0..x1, (y0..y1).log_scale())
                .map_err(|e| e.to_string())?;
            c.configure_mesh()
                .x_desc(x_label)
                .y_desc(y_label)
                .draw()
                .map_err(|e| e.to_string())?;
            for s in series {
                let data: Vec<(f64, f64)> =
                    s.points.iter().copied().filter(|p| p.1 > 0.0).collect();
                c.draw_series(LineSeries::new(data, s.color.stroke_width(2)))
                    .map_err(|e| e.to_string())?
                    .label(s.label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], s.color));
            }
            c.configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| e.to_string())?;
        } else {
            let mut c = chart
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| e.to_string())?;
            c.configure_mesh()
                .x_desc(x_label)
                .y_desc(y_label)
                .draw()
                .map_err(|e| e.to_string())?;
            for s in series {
                c.draw_series(LineSeries::new(s.points.clone(), s.color.stroke_width(2)))
                    .map_err(|e| e.to_string())?
                    .label(s.label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], s.color));
            }
            c.configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}

/// `convergence.svg`: best value so far against the number of evaluations.
pub fn write_convergence(opt: &Optimizer, path: &Path) -> Result<(), String> {
    let points: Vec<(f64, f64)> = best_so_far(opt)
        .into_iter()
        .enumerate()
        .filter_map(|(i, b)| b.map(|y| ((i + 1) as f64, y)))
        .collect();
    let positive = points.iter().all(|p| p.1 > 0.0);
    let span = points.iter().map(|p| p.1).fold(0.0f64, f64::max)
        / points.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let log_y = positive && span > 100.0;
    let svg = line_chart_svg(
        &format!("Convergence ({})", opt.config().strategy.name()),
        "evaluations",
        "best objective so far",
        &[Series {
            label: "best so far",
            points,
            color: PALETTE[0],
        }],
        log_y,
    )?;
    std::fs::write(path, svg).map_err(|e| format!("{}: {e}", path.display()))
}
