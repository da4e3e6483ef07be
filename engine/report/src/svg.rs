//! A small SVG chart writer: axes with readable ticks (linear, log10 and symmetric-log
//! scales), lines (plain or as a staircase), markers, bands, shaded spans and a legend. Charts
//! are strings; nothing here touches a file.
//!
//! Why not a plotting crate: the figures a run needs are few and specific (a best-so-far
//! staircase over dots, clipped outliers drawn at the edge, shaded design phases, a symmetric
//! log axis for signed objectives), and each is a few dozen SVG elements; writing them directly
//! keeps the output small, deterministic and readable in any browser.

use std::fmt::Write;

/// The tableau-10 colours (colour-blind friendly, and what most plotting tools default to).
pub const PALETTE: [&str; 8] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
];

/// How data values map to an axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Scale {
    Linear,
    /// log10; values ≤ 0 cannot be drawn.
    Log,
    /// sign(v)·log10(1 + |v|/c): linear within ±c, logarithmic beyond, so a signed objective
    /// that spans decades stays readable (matplotlib's "symlog").
    SymLog {
        c: f64,
    },
}

impl Scale {
    pub fn forward(self, v: f64) -> f64 {
        match self {
            Scale::Linear => v,
            Scale::Log => v.log10(),
            Scale::SymLog { c } => v.signum() * (1.0 + v.abs() / c).log10(),
        }
    }

    pub fn inverse(self, t: f64) -> f64 {
        match self {
            Scale::Linear => t,
            Scale::Log => 10f64.powf(t),
            Scale::SymLog { c } => t.signum() * c * (10f64.powf(t.abs()) - 1.0),
        }
    }

    /// The scale that shows `values` best: log when all are positive and span more than two
    /// decades, symmetric log when they have both signs and span decades, else linear.
    pub fn for_values(values: &[f64]) -> Scale {
        let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
        if finite.is_empty() {
            return Scale::Linear;
        }
        let lo = finite.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if lo > 0.0 && hi / lo > 100.0 {
            return Scale::Log;
        }
        let big = lo.abs().max(hi.abs());
        let mut mags: Vec<f64> = finite
            .iter()
            .map(|v| v.abs())
            .filter(|v| *v > 0.0)
            .collect();
        mags.sort_by(f64::total_cmp);
        if lo < 0.0 && hi > 0.0 && !mags.is_empty() {
            let small = mags[mags.len() / 10];
            if big / small > 100.0 {
                return Scale::SymLog { c: small };
            }
        }
        Scale::Linear
    }
}

/// A short, readable tick label: `0`, `0.25`, `1500`, `2.5e4`, `1e-6`.
pub fn tick_label(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if (1e-3..1e5).contains(&a) {
        let s = format!("{v:.6}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        return s.to_string();
    }
    let e = a.log10().floor() as i32;
    let m = v / 10f64.powi(e);
    let m = (m * 100.0).round() / 100.0;
    if (m.abs() - 1.0).abs() < 1e-9 {
        format!("{}1e{e}", if v < 0.0 { "-" } else { "" })
    } else {
        let ms = format!("{m:.2}");
        let ms = ms.trim_end_matches('0').trim_end_matches('.');
        format!("{ms}e{e}")
    }
}

/// "Nice" tick positions (1, 2, 5 × 10^k steps) covering [lo, hi] on a linear axis.
fn linear_ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
        return vec![lo];
    }
    let raw = (hi - lo) / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

/// Ticks on any scale, in data units.
pub fn ticks(scale: Scale, lo: f64, hi: f64) -> Vec<f64> {
    match scale {
        Scale::Linear => linear_ticks(lo, hi, 6),
        Scale::Log => {
            let (a, b) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
            let every = ((b - a) / 6).max(1);
            (a..=b)
                .filter(|e| (e - a) % every == 0)
                .map(|e| 10f64.powi(e))
                .filter(|v| *v >= lo * 0.999 && *v <= hi * 1.001)
                .collect()
        }
        Scale::SymLog { c } => {
            let mut out = vec![0.0];
            for sign in [-1.0, 1.0] {
                let top = if sign > 0.0 { hi } else { -lo };
                if top <= 0.0 {
                    continue;
                }
                let mut e = c.log10().ceil() as i32;
                while 10f64.powi(e) <= top * 1.001 {
                    out.push(sign * 10f64.powi(e));
                    e += 1;
                }
            }
            out.retain(|v| *v >= lo && *v <= hi);
            out.sort_by(f64::total_cmp);
            // Keep at most about seven labels.
            let every = out.len().div_ceil(7).max(1);
            out.into_iter().step_by(every).collect()
        }
    }
}

/// An axis: its label, scale and range in data units.
#[derive(Clone, Debug)]
pub struct Axis {
    pub label: String,
    pub scale: Scale,
    pub lo: f64,
    pub hi: f64,
}

impl Axis {
    /// An axis covering `values` (with a margin), on `scale`.
    pub fn covering(label: &str, scale: Scale, values: &[f64]) -> Axis {
        let t: Vec<f64> = values
            .iter()
            .copied()
            .filter(|v| v.is_finite() && (scale != Scale::Log || *v > 0.0))
            .map(|v| scale.forward(v))
            .collect();
        let (mut a, mut b) = match t.is_empty() {
            true => (0.0, 1.0),
            false => (
                t.iter().copied().fold(f64::INFINITY, f64::min),
                t.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            ),
        };
        if b - a < 1e-12 * (1.0 + a.abs()) {
            a -= 0.5;
            b += 0.5;
        }
        let pad = 0.04 * (b - a);
        Axis {
            label: label.to_string(),
            scale,
            lo: scale.inverse(a - pad),
            hi: scale.inverse(b + pad),
        }
    }
}

/// What a chart draws, in data units.
pub enum Mark {
    /// A polyline; `steps` draws it as a staircase (horizontal, then vertical).
    Line {
        points: Vec<(f64, f64)>,
        color: String,
        width: f64,
        steps: bool,
        label: Option<String>,
    },
    /// Markers: `shape` is `circle`, `cross` or `triangle` (pointing up, for values clipped at
    /// the top edge).
    Points {
        points: Vec<(f64, f64)>,
        color: String,
        radius: f64,
        shape: Shape,
        label: Option<String>,
    },
    /// A filled band between two curves over the same x.
    Band {
        x: Vec<f64>,
        lo: Vec<f64>,
        hi: Vec<f64>,
        color: String,
        label: Option<String>,
    },
    /// A shaded x-range over the whole height, with a caption at its top.
    Span {
        x0: f64,
        x1: f64,
        color: String,
        caption: String,
    },
    /// A vertical line.
    VLine { x: f64, color: String },
    /// Horizontal bars from 0 (a bar chart): one per label, top to bottom.
    Bars {
        labels: Vec<String>,
        values: Vec<f64>,
        color: String,
    },
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    Circle,
    Cross,
    Triangle,
}

/// A chart: a title, two axes and its marks.
pub struct Chart {
    pub title: String,
    pub width: f64,
    pub height: f64,
    pub x: Axis,
    pub y: Axis,
    pub marks: Vec<Mark>,
    /// A line under the title (what was clipped, what the model is fitted to, ...).
    pub note: Option<String>,
}

/// Escapes text for SVG and HTML content and attribute values.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Plot-area geometry.
struct Frame {
    left: f64,
    right: f64,
    top: f64,
    bottom: f64,
}

impl Chart {
    pub fn new(title: &str, x: Axis, y: Axis) -> Chart {
        Chart {
            title: title.to_string(),
            width: 760.0,
            height: 420.0,
            x,
            y,
            marks: Vec::new(),
            note: None,
        }
    }

    /// The id of the plot area's clip path: derived from the title, so several charts can sit
    /// in one document (composed panels) and the output stays deterministic.
    fn clip_id(&self) -> String {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in self.title.bytes().chain(self.x.label.bytes()) {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        format!("plot{:012x}", h & 0xffff_ffff_ffff)
    }

    fn frame(&self) -> Frame {
        let bars = self.marks.iter().any(|m| matches!(m, Mark::Bars { .. }));
        let left = if bars { 140.0 } else { 78.0 };
        Frame {
            left,
            right: self.width - 20.0,
            top: if self.note.is_some() { 62.0 } else { 46.0 },
            bottom: self.height - 52.0,
        }
    }

    fn px(&self, f: &Frame, v: f64) -> f64 {
        let s = self.x.scale;
        let (a, b) = (s.forward(self.x.lo), s.forward(self.x.hi));
        f.left + (s.forward(v) - a) / (b - a) * (f.right - f.left)
    }

    fn py(&self, f: &Frame, v: f64) -> f64 {
        let s = self.y.scale;
        let (a, b) = (s.forward(self.y.lo), s.forward(self.y.hi));
        f.bottom - (s.forward(v) - a) / (b - a) * (f.bottom - f.top)
    }

    /// The SVG document.
    pub fn render(&self) -> String {
        let f = self.frame();
        let mut o = String::new();
        let _ = write!(
            o,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">"#,
            w = self.width,
            h = self.height
        );
        let _ = write!(
            o,
            r#"<rect width="100%" height="100%" fill="white"/><text x="{}" y="24" font-size="15" font-weight="bold" text-anchor="middle">{}</text>"#,
            self.width / 2.0,
            esc(&self.title)
        );
        if let Some(n) = &self.note {
            let _ = write!(
                o,
                r##"<text x="{}" y="42" fill="#555" text-anchor="middle">{}</text>"##,
                self.width / 2.0,
                esc(n)
            );
        }
        // Clip marks to the plot area.
        let clip = self.clip_id();
        let _ = write!(
            o,
            r#"<defs><clipPath id="{clip}"><rect x="{}" y="{}" width="{}" height="{}"/></clipPath></defs>"#,
            f.left,
            f.top - 1.0,
            f.right - f.left,
            f.bottom - f.top + 2.0
        );
        let bars = self.marks.iter().find_map(|m| match m {
            Mark::Bars { labels, .. } => Some(labels.as_slice()),
            _ => None,
        });
        self.axes(&mut o, &f, bars);
        let _ = write!(o, r#"<g clip-path="url(#{clip})">"#);
        for m in &self.marks {
            self.mark(&mut o, &f, m);
        }
        o.push_str("</g>");
        self.legend(&mut o, &f);
        o.push_str("</svg>");
        o
    }

    fn axes(&self, o: &mut String, f: &Frame, bars: Option<&[String]>) {
        let _ = write!(
            o,
            r##"<rect x="{}" y="{}" width="{}" height="{}" fill="none" stroke="#333"/>"##,
            f.left,
            f.top,
            f.right - f.left,
            f.bottom - f.top
        );
        for t in ticks(self.x.scale, self.x.lo, self.x.hi) {
            let x = self.px(f, t);
            let _ = write!(
                o,
                r##"<line x1="{x:.1}" y1="{}" x2="{x:.1}" y2="{}" stroke="#ddd"/><text x="{x:.1}" y="{}" text-anchor="middle">{}</text>"##,
                f.top,
                f.bottom,
                f.bottom + 16.0,
                tick_label(t)
            );
        }
        if let Some(labels) = bars {
            let slot = (f.bottom - f.top) / labels.len().max(1) as f64;
            for (i, l) in labels.iter().enumerate() {
                let _ = write!(
                    o,
                    r#"<text x="{}" y="{:.1}" text-anchor="end">{}</text>"#,
                    f.left - 6.0,
                    f.top + slot * (i as f64 + 0.5) + 4.0,
                    esc(l)
                );
            }
        } else {
            for t in ticks(self.y.scale, self.y.lo, self.y.hi) {
                let y = self.py(f, t);
                let _ = write!(
                    o,
                    r##"<line x1="{}" y1="{y:.1}" x2="{}" y2="{y:.1}" stroke="#ddd"/><text x="{}" y="{:.1}" text-anchor="end">{}</text>"##,
                    f.left,
                    f.right,
                    f.left - 6.0,
                    y + 4.0,
                    tick_label(t)
                );
            }
        }
        let _ = write!(
            o,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            (f.left + f.right) / 2.0,
            self.height - 14.0,
            esc(&self.x.label)
        );
        if bars.is_none() {
            let cy = (f.top + f.bottom) / 2.0;
            let _ = write!(
                o,
                r#"<text x="18" y="{cy}" text-anchor="middle" transform="rotate(-90 18 {cy})">{}</text>"#,
                esc(&self.y.label)
            );
        }
    }

    fn mark(&self, o: &mut String, f: &Frame, m: &Mark) {
        match m {
            Mark::Line {
                points,
                color,
                width,
                steps,
                ..
            } => {
                let mut d = String::new();
                let mut last: Option<(f64, f64)> = None;
                for &(x, y) in points {
                    if !(x.is_finite() && y.is_finite()) {
                        continue;
                    }
                    let (px, py) = (self.px(f, x), self.py(f, y));
                    match last {
                        None => {
                            let _ = write!(d, "M{px:.1},{py:.1}");
                        }
                        Some((_, ly)) if *steps => {
                            let _ = write!(d, "H{px:.1}");
                            if (py - ly).abs() > 1e-9 {
                                let _ = write!(d, "V{py:.1}");
                            }
                        }
                        Some(_) => {
                            let _ = write!(d, "L{px:.1},{py:.1}");
                        }
                    }
                    last = Some((px, py));
                }
                if !d.is_empty() {
                    let _ = write!(
                        o,
                        r#"<path d="{d}" fill="none" stroke="{color}" stroke-width="{width}"/>"#
                    );
                }
            }
            Mark::Points {
                points,
                color,
                radius,
                shape,
                ..
            } => {
                for &(x, y) in points {
                    if !(x.is_finite() && y.is_finite()) {
                        continue;
                    }
                    let (px, py) = (self.px(f, x), self.py(f, y));
                    let r = radius;
                    let _ = match shape {
                        Shape::Circle => write!(
                            o,
                            r#"<circle cx="{px:.1}" cy="{py:.1}" r="{r}" fill="{color}" fill-opacity="0.55"/>"#
                        ),
                        Shape::Cross => write!(
                            o,
                            r#"<path d="M{:.1},{:.1}l{d},{d}m0,-{d}l-{d},{d}" stroke="{color}" stroke-width="2"/>"#,
                            px - r,
                            py - r,
                            d = 2.0 * r
                        ),
                        Shape::Triangle => write!(
                            o,
                            r#"<path d="M{px:.1},{:.1}l{r},{d}h-{d}z" fill="{color}" fill-opacity="0.7"/>"#,
                            py - r,
                            d = 2.0 * r
                        ),
                    };
                }
            }
            Mark::Band {
                x, lo, hi, color, ..
            } => {
                let mut d = String::new();
                for (i, (xv, h)) in x.iter().zip(hi).enumerate() {
                    let c = if i == 0 { 'M' } else { 'L' };
                    let _ = write!(d, "{c}{:.1},{:.1}", self.px(f, *xv), self.py(f, *h));
                }
                for (xv, l) in x.iter().zip(lo).rev() {
                    let _ = write!(d, "L{:.1},{:.1}", self.px(f, *xv), self.py(f, *l));
                }
                if !d.is_empty() {
                    let _ = write!(
                        o,
                        r#"<path d="{d}Z" fill="{color}" fill-opacity="0.2" stroke="none"/>"#
                    );
                }
            }
            Mark::Span {
                x0,
                x1,
                color,
                caption,
            } => {
                let (a, b) = (self.px(f, *x0), self.px(f, *x1));
                let _ = write!(
                    o,
                    r#"<rect x="{a:.1}" y="{}" width="{:.1}" height="{}" fill="{color}" fill-opacity="0.12"/><text x="{:.1}" y="{}" fill="{color}" font-size="11">{}</text>"#,
                    f.top,
                    (b - a).max(1.0),
                    f.bottom - f.top,
                    a + 3.0,
                    f.top + 13.0,
                    esc(caption)
                );
            }
            Mark::VLine { x, color } => {
                let px = self.px(f, *x);
                let _ = write!(
                    o,
                    r#"<line x1="{px:.1}" y1="{}" x2="{px:.1}" y2="{}" stroke="{color}" stroke-dasharray="4 3"/>"#,
                    f.top, f.bottom
                );
            }
            Mark::Bars {
                labels,
                values,
                color,
            } => {
                let n = labels.len().max(1) as f64;
                let slot = (f.bottom - f.top) / n;
                for (i, v) in values.iter().enumerate().take(labels.len()) {
                    let y = f.top + slot * i as f64;
                    let x0 = self.px(f, 0.0);
                    let x1 = self.px(f, *v);
                    let _ = write!(
                        o,
                        r#"<rect x="{x0:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="{color}"/>"#,
                        y + slot * 0.15,
                        (x1 - x0).max(0.0),
                        slot * 0.7,
                    );
                }
            }
        }
    }

    fn legend(&self, o: &mut String, f: &Frame) {
        let entries: Vec<(&str, &str, &str)> = self
            .marks
            .iter()
            .filter_map(|m| match m {
                Mark::Line {
                    label: Some(l),
                    color,
                    ..
                } => Some((l.as_str(), color.as_str(), "line")),
                Mark::Points {
                    label: Some(l),
                    color,
                    shape,
                    ..
                } => Some((
                    l.as_str(),
                    color.as_str(),
                    match shape {
                        Shape::Circle => "dot",
                        Shape::Cross => "cross",
                        Shape::Triangle => "tri",
                    },
                )),
                Mark::Band {
                    label: Some(l),
                    color,
                    ..
                } => Some((l.as_str(), color.as_str(), "band")),
                _ => None,
            })
            .collect();
        if entries.is_empty() {
            return;
        }
        let w = 12.0 + entries.iter().map(|e| e.0.len()).max().unwrap_or(0) as f64 * 6.6 + 26.0;
        let x = f.right - w - 8.0;
        let y = f.top + 8.0;
        let _ = write!(
            o,
            r##"<rect x="{x}" y="{y}" width="{w}" height="{}" fill="white" fill-opacity="0.85" stroke="#999"/>"##,
            8.0 + 16.0 * entries.len() as f64
        );
        for (i, (label, color, kind)) in entries.iter().enumerate() {
            let cy = y + 14.0 + 16.0 * i as f64;
            let _ = match *kind {
                "line" => write!(
                    o,
                    r#"<line x1="{}" y1="{cy}" x2="{}" y2="{cy}" stroke="{color}" stroke-width="2"/>"#,
                    x + 6.0,
                    x + 24.0
                ),
                "band" => write!(
                    o,
                    r#"<rect x="{}" y="{}" width="18" height="8" fill="{color}" fill-opacity="0.25"/>"#,
                    x + 6.0,
                    cy - 4.0
                ),
                "cross" => write!(
                    o,
                    r#"<path d="M{},{}l8,8m0,-8l-8,8" stroke="{color}" stroke-width="2"/>"#,
                    x + 11.0,
                    cy - 4.0
                ),
                "tri" => write!(
                    o,
                    r#"<path d="M{},{}l4,8h-8z" fill="{color}"/>"#,
                    x + 15.0,
                    cy - 4.0
                ),
                _ => write!(
                    o,
                    r#"<circle cx="{}" cy="{cy}" r="3.5" fill="{color}" fill-opacity="0.6"/>"#,
                    x + 15.0
                ),
            };
            let _ = write!(
                o,
                r#"<text x="{}" y="{}">{}</text>"#,
                x + 30.0,
                cy + 4.0,
                esc(label)
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(tick_label(10000.0), "10000");
        assert_eq!(tick_label(100000.0), "1e5");
        assert_eq!(tick_label(0.25), "0.25");
        assert_eq!(tick_label(2.5e-5), "2.5e-5");
        assert_eq!(tick_label(-1e-6), "-1e-6");
        assert_eq!(tick_label(0.0), "0");
    }

    #[test]
    fn nice_linear_ticks_cover_the_range() {
        let t = ticks(Scale::Linear, 0.3, 9.7);
        assert_eq!(t, vec![2.0, 4.0, 6.0, 8.0]);
        let t = ticks(Scale::Log, 1e-3, 1e2);
        assert_eq!(t.first().copied(), Some(1e-3));
        assert!(t
            .iter()
            .all(|v| (v.log10() - v.log10().round()).abs() < 1e-12));
    }

    #[test]
    fn symlog_is_invertible_and_odd() {
        let s = Scale::SymLog { c: 0.01 };
        for v in [-1e4, -3.0, -0.005, 0.0, 0.002, 7.0, 1e6] {
            let back = s.inverse(s.forward(v));
            assert!((back - v).abs() <= 1e-9 * v.abs().max(1.0), "{v} -> {back}");
            assert_eq!(s.forward(-v), -s.forward(v));
        }
    }

    #[test]
    fn the_scale_follows_the_values() {
        assert_eq!(Scale::for_values(&[1.0, 2.0, 3.0]), Scale::Linear);
        assert_eq!(Scale::for_values(&[1e-4, 1.0, 50.0]), Scale::Log);
        assert!(matches!(
            Scale::for_values(&[-1e3, -1.0, 0.01, 0.1, 1.0, 2.0, 5.0, 1e3, 3.0, 4.0]),
            Scale::SymLog { .. }
        ));
        assert_eq!(Scale::for_values(&[-2.0, 1.0]), Scale::Linear);
    }

    #[test]
    fn a_chart_is_one_svg_document_with_its_marks() {
        let mut c = Chart::new(
            "T <1>",
            Axis::covering("x", Scale::Linear, &[0.0, 10.0]),
            Axis::covering("y", Scale::Log, &[1e-3, 1.0]),
        );
        c.marks.push(Mark::Line {
            points: vec![(0.0, 1.0), (5.0, 0.1), (10.0, 1e-3)],
            color: PALETTE[0].into(),
            width: 2.0,
            steps: true,
            label: Some("best so far".into()),
        });
        let svg = c.render();
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>"));
        assert!(svg.contains("T &lt;1&gt;"));
        // A staircase: horizontal then vertical segments only.
        let d = svg
            .split("<path d=\"")
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap();
        assert!(d.starts_with('M') && d.contains('H') && d.contains('V') && !d.contains('L'));
        assert!(svg.contains("best so far"));
    }
}
