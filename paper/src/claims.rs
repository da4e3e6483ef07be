//! The paper's claims, checked against the reproduced tables and figures (`claims.md`).

use crate::figures::FigureFacts;
use crate::fmt_sig;
use crate::runs::ROWS;
use crate::tables::{Direction, Table2, Table2Row, Table4};

fn verdict(ok: bool) -> &'static str {
    if ok {
        "**holds**"
    } else {
        "**does not hold**"
    }
}

/// The paper's claims, each as a check on this reproduction's numbers with its result.
pub fn claims(t2: &Table2, t4: Option<&Table4>, figs: Option<&FigureFacts>) -> String {
    let mut md = String::from("| claim (paper) | check | result |\n|---|---|---|\n");
    let get = |row: &str, c: &str| {
        t2.rows
            .iter()
            .find(|r| r.row.id == row && r.controller == c)
    };
    // 1. FOPID ≤ PID under every optimizer.
    let mut detail = Vec::new();
    let mut all_min = true;
    let mut all_mean = true;
    for row in ROWS.iter() {
        if let (Some(p), Some(f)) = (get(row.id, "pid"), get(row.id, "fopid")) {
            let ok_min = f.j_min <= p.j_min;
            let ok_mean = f.mean <= p.mean;
            all_min &= ok_min;
            all_mean &= ok_mean;
            detail.push(format!(
                "{}: J_min {} vs {}, mean {} vs {}",
                row.label,
                fmt_sig(f.j_min),
                fmt_sig(p.j_min),
                fmt_sig(f.mean),
                fmt_sig(p.mean)
            ));
        }
    }
    if !detail.is_empty() {
        md.push_str(&format!(
            "| FOPID outperforms PID with every optimizer | FOPID J_min ≤ PID J_min and FOPID mean ≤ PID mean for every row (FOPID vs PID: {}) | J_min: {}; mean: {} |\n",
            detail.join("; "),
            verdict(all_min),
            verdict(all_mean)
        ));
    }
    // 2. Kriging mean and std below the GA's.
    for c in ["pid", "fopid"] {
        let Some(ga) = get("ga", c) else { continue };
        let mut ok = true;
        let mut worse = Vec::new();
        for id in ["exp", "gauss", "lin", "spherical", "spline"] {
            if let Some(k) = get(id, c) {
                let good = k.mean < ga.mean && k.std < ga.std;
                ok &= good;
                if !good {
                    worse.push(k.row.label);
                }
            }
        }
        md.push_str(&format!(
            "| kriging mean and std are far below the GA's ({}) | mean and std of every kriging row < GA's (GA mean {}, std {}, runs with unstable best {}) | {}{} |\n",
            c.to_uppercase(),
            fmt_sig(ga.mean),
            fmt_sig(ga.std),
            ga.unstable_best,
            verdict(ok),
            if worse.is_empty() { String::new() } else { format!(" (not for {})", worse.join(", ")) }
        ));
    }
    // 3. Spline best, or within noise of the best kriging row.
    for c in ["pid", "fopid"] {
        let kriging: Vec<&Table2Row> = ["exp", "gauss", "lin", "spherical", "spline"]
            .iter()
            .filter_map(|id| get(id, c))
            .collect();
        let (Some(spline), Some(best)) = (
            get("spline", c),
            kriging.iter().min_by(|a, b| a.mean.total_cmp(&b.mean)),
        ) else {
            continue;
        };
        let se = ((spline.std.powi(2) + best.std.powi(2)) / spline.runs.max(1) as f64).sqrt();
        let within = spline.mean - best.mean <= 2.0 * se;
        let best_min = kriging
            .iter()
            .min_by(|a, b| a.j_min.total_cmp(&b.j_min))
            .map_or("", |r| r.row.label);
        md.push_str(&format!(
            "| spline correlation gives the best result ({}) | spline mean best J ≤ lowest kriging mean + 2 standard errors (spline {}, lowest {} by {}, 2 SE = {}); lowest J_min: {} | {} |\n",
            c.to_uppercase(),
            fmt_sig(spline.mean),
            fmt_sig(best.mean),
            best.row.label,
            fmt_sig(2.0 * se),
            best_min,
            verdict(within)
        ));
    }
    // 4. Table 4's directions.
    if let Some(t4) = t4 {
        let (mut same, mut flat, mut total) = (0, 0, 0);
        let mut differs = Vec::new();
        let mut inc_worse = 0;
        for r in &t4.rows {
            let (a, b) = r.directions();
            for (d, word) in [(a, "+"), (b, "−")] {
                total += 1;
                match d {
                    Direction::Same => same += 1,
                    Direction::Flat => flat += 1,
                    Direction::Differs => {
                        differs.push(format!("{}{word} {}", r.label, r.controller.to_uppercase()))
                    }
                }
            }
            if r.increase > r.decrease {
                inc_worse += 1;
            }
        }
        md.push_str(&format!(
            "| Table 4: J moves in the paper's direction under each perturbation | sign of J − J_nominal equals the paper's, per parameter, direction and controller; holds if at least 3 in 4 agree (flat: change below 0.1 % of nominal) | {same} of {total} agree, {flat} flat, {} differ{} ({}) |\n",
            differs.len(),
            if differs.is_empty() { String::new() } else { format!(": {}", differs.join(", ")) },
            verdict(same * 4 >= total * 3)
        ));
        md.push_str(&format!(
            "| an increase of a parameter is more detrimental than an equal decrease in most cases | J increase > J decrease in more than half of the rows | {inc_worse} of {} rows ({}) |\n",
            t4.rows.len(),
            verdict(inc_worse * 2 > t4.rows.len())
        ));
        let worst = |c: &str| {
            t4.rows
                .iter()
                .filter(|r| r.controller == c)
                .map(|r| r.increase.max(r.decrease) / r.nominal)
                .fold(0.0f64, f64::max)
        };
        let (wp, wf) = (worst("pid"), worst("fopid"));
        md.push_str(&format!(
            "| PID is less robust than FOPID | largest J_perturbed / J_nominal: PID {} vs FOPID {} | {} |\n",
            fmt_sig(wp),
            fmt_sig(wf),
            verdict(wp > wf)
        ));
    }
    // 5. Switching transients about every 10 s.
    if let Some(f) = figs {
        for s in &f.switching {
            if s.mode != "min_on" {
                continue;
            }
            let ok = s.median_interval.is_some_and(|m| (9.5..=12.0).contains(&m));
            md.push_str(&format!(
                "| switching transients after almost every 10 s (min_on, {}) | median time between switch-on events in 9.5–12 s ({} switch-ons in 0–220 s, median interval {} s) | {} |\n",
                s.controller.to_uppercase(),
                s.switch_ons,
                s.median_interval.map_or("–".into(), fmt_sig),
                verdict(ok)
            ));
        }
    }
    md
}
