//! The plot of one evaluation's time series ([`Trace`]): one panel per series against the
//! first (by convention time), stacked two to a row, each titled with the series' name and
//! unit. What a controls engineer looks at first for a tuned controller: the frequency
//! deviation and the control effort over the disturbance.

use crate::svg::{esc, Axis, Chart, Mark, Scale, PALETTE};
use krigopt_evaluators::{Trace, TraceSpec};

/// At most this many buckets per panel; see [`envelope`].
const BUCKETS: usize = 1000;

/// Min-max decimation: the points in `BUCKETS` equal runs, each run reduced to its lowest and
/// highest point in time order. A line through them has the same envelope as the full series
/// at any width a screen shows (every spike stays), in a file a browser opens at once: a
/// 220 s microgrid trace has 22 000 samples per series.
fn envelope(points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    if points.len() <= 2 * BUCKETS {
        return points;
    }
    let size = points.len().div_ceil(BUCKETS);
    let mut out = Vec::with_capacity(2 * BUCKETS);
    for chunk in points.chunks(size) {
        let lo = chunk
            .iter()
            .enumerate()
            .min_by(|a, b| a.1 .1.total_cmp(&b.1 .1));
        let hi = chunk
            .iter()
            .enumerate()
            .max_by(|a, b| a.1 .1.total_cmp(&b.1 .1));
        if let (Some((i, a)), Some((j, b))) = (lo, hi) {
            match i.cmp(&j) {
                std::cmp::Ordering::Less => out.extend([*a, *b]),
                std::cmp::Ordering::Greater => out.extend([*b, *a]),
                std::cmp::Ordering::Equal => out.push(*a),
            }
        }
    }
    out
}

fn label(spec: &TraceSpec) -> String {
    match &spec.unit {
        Some(u) if !u.is_empty() => format!("{} [{u}]", spec.name),
        _ => spec.name.clone(),
    }
}

/// The trace as one SVG document titled `title`, with `note` under it (which trial, which
/// seed); `None` when there is nothing to draw (fewer than two columns or no samples).
pub fn trace_svg(trace: &Trace, title: &str, note: &str) -> Option<String> {
    let (time, series) = trace.columns.split_first()?;
    if series.is_empty() || trace.len() < 2 {
        return None;
    }
    let t = &time.values;
    let cols = if series.len() == 1 { 1 } else { 2 };
    let rows = series.len().div_ceil(cols);
    let (pw, ph) = (560.0, 260.0);
    let mut panels = Vec::new();
    for (k, s) in series.iter().enumerate() {
        let points: Vec<(f64, f64)> = t
            .iter()
            .zip(&s.values)
            .filter(|(a, b)| a.is_finite() && b.is_finite())
            .map(|(a, b)| (*a, *b))
            .collect();
        let mut x_axis = Axis::covering(&label(&time.spec), Scale::Linear, t);
        // Time runs from the first sample to the last: no margin.
        if let (Some(a), Some(b)) = (points.first(), points.last()) {
            if b.0 > a.0 {
                (x_axis.lo, x_axis.hi) = (a.0, b.0);
            }
        }
        let ys: Vec<f64> = points.iter().map(|p| p.1).collect();
        let y_axis = Axis::covering(&label(&s.spec), Scale::Linear, &ys);
        let mut c = Chart::new(&s.spec.name, x_axis, y_axis);
        c.width = pw;
        c.height = ph;
        c.marks.push(Mark::Line {
            points: envelope(points),
            color: PALETTE[k % PALETTE.len()].into(),
            width: 1.5,
            steps: false,
            label: None,
        });
        panels.push(c.render());
    }
    let (w, h) = (pw * cols as f64, ph * rows as f64 + 50.0);
    let mut o = format!(
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif"><rect width="100%" height="100%" fill="white"/><text x="{}" y="22" font-size="15" font-weight="bold" text-anchor="middle">{}</text><text x="{}" y="40" font-size="12" fill="#555" text-anchor="middle">{}</text>"##,
        w / 2.0,
        esc(title),
        w / 2.0,
        esc(note)
    );
    for (i, p) in panels.iter().enumerate() {
        let (cx, cy) = ((i % cols) as f64 * pw, 50.0 + (i / cols) as f64 * ph);
        o.push_str(&p.replacen("<svg ", &format!("<svg x=\"{cx}\" y=\"{cy}\" "), 1));
    }
    o.push_str("</svg>");
    Some(o)
}

#[cfg(test)]
mod tests {
    use super::*;
    use krigopt_evaluators::TraceColumn;

    fn col(name: &str, unit: Option<&str>, values: Vec<f64>) -> TraceColumn {
        TraceColumn {
            spec: TraceSpec {
                name: name.into(),
                unit: unit.map(str::to_string),
            },
            values,
        }
    }

    #[test]
    fn one_panel_per_series_with_units_in_the_labels() {
        let t: Vec<f64> = (0..50).map(|i| i as f64 * 0.1).collect();
        let trace = Trace {
            columns: vec![
                col("t", Some("s"), t.clone()),
                col(
                    "df",
                    Some("Hz"),
                    t.iter().map(|v| (-v).exp() * v.sin()).collect(),
                ),
                col("u", None, t.iter().map(|v| v * 0.5).collect()),
                col(
                    "switch",
                    None,
                    t.iter().map(|v| f64::from(*v > 2.0)).collect(),
                ),
            ],
            outputs: None,
        };
        let svg = trace_svg(&trace, "best <trial>", "trial 3, seed 9").unwrap();
        // Three nested panels plus the document.
        assert_eq!(svg.matches("<svg ").count(), 4, "{svg}");
        assert!(svg.contains("df [Hz]") && svg.contains("t [s]") && svg.contains(">u<"));
        assert!(svg.contains("best &lt;trial&gt;"));
        // Two to a row: 2 rows of 260 plus the title band.
        assert!(svg.contains(r#"height="570""#), "{}", &svg[..200]);
        // A trace with only time has nothing to draw.
        let only_time = Trace {
            columns: vec![col("t", None, t)],
            outputs: None,
        };
        assert!(trace_svg(&only_time, "x", "y").is_none());
    }

    #[test]
    fn the_envelope_keeps_every_extreme_in_time_order() {
        let n = 22_001;
        let mut points: Vec<(f64, f64)> = (0..n)
            .map(|i| (i as f64 * 0.01, (i as f64 * 0.37).sin()))
            .collect();
        points[12_345].1 = 9.0;
        points[777].1 = -9.0;
        let e = envelope(points.clone());
        assert!(e.len() <= 2 * BUCKETS, "{}", e.len());
        assert!(e.windows(2).all(|w| w[0].0 < w[1].0), "time order");
        assert!(e.contains(&points[12_345]) && e.contains(&points[777]));
        let max = |v: &[(f64, f64)]| v.iter().map(|p| p.1).fold(f64::MIN, f64::max);
        let min = |v: &[(f64, f64)]| v.iter().map(|p| p.1).fold(f64::MAX, f64::min);
        assert_eq!((max(&e), min(&e)), (max(&points), min(&points)));
        // Every kept point is a sample of the series.
        assert!(e.iter().all(|p| points.contains(p)));
        // Short series are drawn as they are.
        assert_eq!(envelope(points[..100].to_vec()), points[..100].to_vec());
    }
}
