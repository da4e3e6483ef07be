//! `pareto.svg`: the objectives of every evaluated trial, the Pareto front among them as a
//! staircase (the boundary of the region it dominates), the reference point of the
//! hypervolume, and any points worth placing against the front (e.g. a single-objective
//! optimum). With three objectives, one panel per pair.
//!
//! Values are the objectives as the evaluator returned them; `signs` says which way each is
//! better (1 minimised, −1 maximised) so the staircase turns the right way.

use crate::svg::{esc, Axis, Chart, Mark, Scale, Shape, PALETTE};

/// A point to place on the figure with its own label (drawn as a triangle).
pub struct Highlight {
    pub label: String,
    pub values: Vec<f64>,
}

/// What [`pareto_svg`] draws.
pub struct ParetoPlot<'a> {
    pub title: &'a str,
    /// The objectives' names.
    pub names: &'a [String],
    /// +1 for a minimised objective, −1 for a maximised one.
    pub signs: &'a [f64],
    /// Every successful trial's objectives.
    pub evaluated: &'a [Vec<f64>],
    /// The front's objectives.
    pub front: &'a [Vec<f64>],
    /// The hypervolume's reference point, when known.
    pub reference: Option<&'a [f64]>,
    /// A line under the title (the hypervolume, the budget, ...).
    pub note: &'a str,
    pub highlights: &'a [Highlight],
}

/// The axis range for objective `j`: the front and the highlights with a margin of half the
/// front's extent, and the reference point; dominated trials far away would otherwise squash
/// the front into a corner (they are clipped at the frame).
fn axis(plot: &ParetoPlot<'_>, j: usize) -> Axis {
    let mut vals: Vec<f64> = plot.front.iter().map(|p| p[j]).collect();
    vals.extend(plot.highlights.iter().map(|h| h.values[j]));
    let lo = vals.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if lo.is_finite() && hi.is_finite() {
        let pad = 0.5 * (hi - lo).max(1e-9 * hi.abs().max(1.0));
        vals.push(lo - pad * (plot.signs[j] < 0.0) as u8 as f64);
        vals.push(hi + pad * (plot.signs[j] > 0.0) as u8 as f64);
    }
    if let Some(r) = plot.reference {
        vals.push(r[j]);
    }
    if vals.is_empty() {
        vals = plot.evaluated.iter().map(|p| p[j]).collect();
    }
    let scale = match Scale::for_values(&vals) {
        Scale::Log => Scale::Log,
        _ => Scale::Linear,
    };
    Axis::covering(&plot.names[j], scale, &vals)
}

/// One panel: objective `a` across, `b` up.
fn panel(plot: &ParetoPlot<'_>, a: usize, b: usize, title: &str, w: f64, h: f64) -> String {
    let pair = |p: &Vec<f64>| (p[a], p[b]);
    let mut c = Chart::new(title, axis(plot, a), axis(plot, b));
    c.width = w;
    c.height = h;
    if !plot.note.is_empty() {
        c.note = Some(plot.note.to_string());
    }
    c.marks.push(Mark::Points {
        points: plot.evaluated.iter().map(pair).collect(),
        color: "#9aa4ad".into(),
        radius: 2.5,
        shape: Shape::Circle,
        label: Some(format!("evaluated ({})", plot.evaluated.len())),
    });
    // The staircase between front points, in the minimised sense of `a`: sorted so the
    // better value of `a` comes first, each step horizontal then vertical.
    let mut front: Vec<(f64, f64)> = plot.front.iter().map(pair).collect();
    front.sort_by(|p, q| (plot.signs[a] * p.0).total_cmp(&(plot.signs[a] * q.0)));
    // In a 2-of-3 projection the front points need not be mutually non-dominated: draw the
    // staircase through the projection's own non-dominated points.
    let mut stair: Vec<(f64, f64)> = Vec::new();
    for p in &front {
        if stair
            .last()
            .is_none_or(|l| plot.signs[b] * p.1 < plot.signs[b] * l.1)
        {
            stair.push(*p);
        }
    }
    c.marks.push(Mark::Line {
        points: stair,
        color: PALETTE[0].into(),
        width: 1.5,
        steps: true,
        label: None,
    });
    c.marks.push(Mark::Points {
        points: front,
        color: PALETTE[0].into(),
        radius: 4.0,
        shape: Shape::Circle,
        label: Some(format!("Pareto front ({})", plot.front.len())),
    });
    if let Some(r) = plot.reference {
        c.marks.push(Mark::Points {
            points: vec![(r[a], r[b])],
            color: "#333".into(),
            radius: 5.0,
            shape: Shape::Cross,
            label: Some("hypervolume reference".into()),
        });
    }
    for (k, hl) in plot.highlights.iter().enumerate() {
        c.marks.push(Mark::Points {
            points: vec![(hl.values[a], hl.values[b])],
            color: PALETTE[(k + 1) % PALETTE.len()].into(),
            radius: 6.0,
            shape: Shape::Triangle,
            label: Some(hl.label.clone()),
        });
    }
    c.render()
}

/// The figure; `None` with fewer than two objectives or nothing evaluated.
pub fn pareto_svg(plot: &ParetoPlot<'_>) -> Option<String> {
    let k = plot.names.len();
    if !(2..=3).contains(&k) || plot.evaluated.is_empty() || plot.signs.len() != k {
        return None;
    }
    let ok = |p: &Vec<f64>| p.len() == k;
    if !plot.evaluated.iter().all(ok)
        || !plot.front.iter().all(ok)
        || !plot.highlights.iter().all(|h| ok(&h.values))
        || plot.reference.is_some_and(|r| r.len() != k)
    {
        return None;
    }
    if k == 2 {
        return Some(panel(plot, 0, 1, plot.title, 760.0, 520.0));
    }
    let (pw, ph) = (520.0, 440.0);
    let pairs = [(0, 1), (0, 2), (1, 2)];
    let w = pw * 3.0;
    let h = ph + 40.0;
    let mut o = format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif"><rect width="100%" height="100%" fill="white"/><text x="{}" y="24" font-size="15" font-weight="bold" text-anchor="middle">{}</text>"#,
        w / 2.0,
        esc(plot.title)
    );
    for (i, (a, b)) in pairs.into_iter().enumerate() {
        let t = format!("{} against {}", plot.names[b], plot.names[a]);
        let p = panel(plot, a, b, &t, pw, ph);
        o.push_str(&p.replacen(
            "<svg ",
            &format!("<svg x=\"{}\" y=\"40\" ", i as f64 * pw),
            1,
        ));
    }
    o.push_str("</svg>");
    Some(o)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(k: usize) -> Vec<String> {
        ["ise", "isdco", "third"][..k]
            .iter()
            .map(|s| s.to_string())
            .collect()
    }

    #[test]
    fn two_objectives_draw_one_panel_with_the_front_and_the_reference() {
        let evaluated = vec![
            vec![1.0, 4.0],
            vec![2.0, 2.0],
            vec![3.0, 1.0],
            vec![3.0, 3.0],
            vec![500.0, 500.0],
        ];
        let front = vec![vec![1.0, 4.0], vec![2.0, 2.0], vec![3.0, 1.0]];
        let hl = [Highlight {
            label: "w = 0.7 <optimum>".into(),
            values: vec![2.5, 2.5],
        }];
        let n = names(2);
        let svg = pareto_svg(&ParetoPlot {
            title: "front",
            names: &n,
            signs: &[1.0, 1.0],
            evaluated: &evaluated,
            front: &front,
            reference: Some(&[4.0, 5.0]),
            note: "hypervolume 7.5",
            highlights: &hl,
        })
        .unwrap();
        assert_eq!(svg.matches("<svg ").count(), 1);
        assert!(svg.contains("Pareto front (3)") && svg.contains("evaluated (5)"));
        assert!(svg.contains("hypervolume reference") && svg.contains("hypervolume 7.5"));
        assert!(
            svg.contains("w = 0.7 &lt;optimum&gt;"),
            "labels are escaped"
        );
        // The staircase: a path with horizontal and vertical steps only (three points, two
        // steps of H then V).
        let path = svg
            .split("<path")
            .find(|p| p.contains('H'))
            .expect("a staircase path");
        assert_eq!(path.matches('H').count(), 2, "{path}");
        assert_eq!(path.matches('V').count(), 2, "{path}");
    }

    #[test]
    fn three_objectives_draw_three_pairs_and_bad_shapes_draw_nothing() {
        let evaluated = vec![
            vec![0.0, 1.0, 1.0],
            vec![1.0, 0.0, 1.0],
            vec![1.0, 1.0, 0.0],
        ];
        let n = names(3);
        let plot = ParetoPlot {
            title: "three",
            names: &n,
            signs: &[1.0, 1.0, 1.0],
            evaluated: &evaluated,
            front: &evaluated,
            reference: None,
            note: "",
            highlights: &[],
        };
        let svg = pareto_svg(&plot).unwrap();
        assert_eq!(svg.matches("<svg ").count(), 4);
        assert!(svg.contains("isdco against ise") && svg.contains("third against isdco"));
        let one = names(1);
        assert!(pareto_svg(&ParetoPlot {
            names: &one,
            signs: &[1.0],
            ..plot
        })
        .is_none());
        let short = vec![vec![1.0, 2.0]];
        assert!(pareto_svg(&ParetoPlot {
            evaluated: &short,
            ..plot
        })
        .is_none());
    }
}
