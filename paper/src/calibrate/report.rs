//! The calibration's Markdown files, every number from the search and the held-out checks:
//! `knobs.md` (every knob, its range and bounding sentence), `fit.md` (the fit before and
//! after), `heldout.md` (the held-out numbers), `verdict.md`, `timing.md`, and the preset
//! `calibrated.toml` / `calibrated.sets`.

use super::heldout::{self, Check, Metrics, Reoptimized};
use super::knobs::{FIXED, KNOBS};
use super::objective::{Fit, Target, LOG_CAP};
use super::search::SearchResult;
use super::CalibrationSettings;
use crate::paper;
use crate::tables::{self, Table4Row};
use crate::{fmt_sig, write_atomic, ReproduceError, Settings};
use serde_json::{Map, Value};

/// The held-out results of one model.
pub struct Variant {
    pub name: &'static str,
    pub t4_paper: Vec<Table4Row>,
    pub reopt: Reoptimized,
    pub metrics: Metrics,
}

/// Everything the report is written from.
pub struct Report<'a> {
    pub settings: &'a Settings,
    pub calib: &'a CalibrationSettings,
    pub targets: &'a [Target],
    pub literal_x: &'a [f64],
    pub found: &'a SearchResult,
    /// Literal, calibrated (on the calibration seeds).
    pub fits: &'a [Fit],
    /// The mismatch of literal and calibrated on four disjoint seed sets.
    pub seed_spread: &'a [Vec<f64>],
    /// Literal, then calibrated (absent when the best trial is the literal model).
    pub variants: &'a [Variant],
    /// The calibrated model's keys that differ from the defaults.
    pub preset: &'a Map<String, Value>,
    pub wall: f64,
    pub load_start: String,
}

fn esc(s: &str) -> String {
    s.replace('|', "\\|")
}

fn x_text(x: &[f64]) -> String {
    x.iter()
        .map(|v| format!("{v:.3}"))
        .collect::<Vec<_>>()
        .join(", ")
}

impl Report<'_> {
    fn checks(&self) -> Option<Vec<Check>> {
        match self.variants {
            [lit, cal] => Some(heldout::checks(&lit.metrics, &cal.metrics)),
            _ => None,
        }
    }

    /// Whether the calibrated model is clearly better on the held-out checks.
    pub fn clearly_better(&self) -> bool {
        self.checks().is_some_and(|c| heldout::clearly_better(&c))
    }

    fn knobs_md(&self) -> String {
        let best = &self.found.best_x;
        let mut md = String::from(
            "Every knob of the calibration: the microgrid config keys it sets, the values its documentation allows, the literal reconstruction's value (docs/microgrid.md), the calibrated value, and the sentence that bounds it (paper: Pan & Das 2015; notes: docs/microgrid-notes.md). A structural knob's first level is the literal reading.\n\n",
        );
        md.push_str("| knob | config keys | range | literal | calibrated | bounding sentence (paper) | where | how the range is bounded |\n|---|---|---|---|---|---|---|---|\n");
        for (i, k) in KNOBS.iter().enumerate() {
            md.push_str(&format!(
                "| {} | `{}` | {} | {} | {} | “{}” | {} | {} |\n",
                k.name,
                k.keys.join("`, `"),
                k.range_text(),
                k.value_text(self.literal_x[i]),
                best.get(i).map_or("–".into(), |v| k.value_text(*v)),
                esc(k.quote),
                k.source,
                esc(k.bounded_by)
            ));
        }
        md.push_str("\nNot searched: values the paper prints, with no other reading documented in the notes (the calibration may not move them).\n\n| config keys | value | sentence (paper) | where |\n|---|---|---|---|\n");
        for f in FIXED {
            md.push_str(&format!(
                "| `{}` | {} | “{}” | {} |\n",
                f.keys,
                f.value,
                esc(f.quote),
                f.source
            ));
        }
        md
    }

    fn fit_md(&self) -> String {
        let (lit, cal) = (&self.fits[0], &self.fits[1]);
        let mut md = format!(
            "The objective: for each of Table 3's twelve controllers, r = ln(J_model / J_paper), capped at ±ln 1e3 = ±{:.3} (a limit-cycling or blown-up point, whose unstable realizations count as J = 1e3, is as wrong as a point 1000× off, not infinitely wrong); J_model is the mean over {} calibration seeds (common to every knob vector, disjoint from every other seed of the reproduction); J_paper is the paper's J_min of that row (Table 2). Mismatch = RMS of the twelve r.\n\n",
            LOG_CAP, self.calib.realizations
        );
        md.push_str("| optimizer | controller | paper J | literal J | literal r | calibrated J | calibrated r |\n|---|---|---|---|---|---|---|\n");
        let label = |id: &str| {
            crate::runs::ROWS
                .iter()
                .find(|r| r.id == id)
                .map_or(id.to_string(), |r| r.label.to_string())
        };
        for (i, t) in self.targets.iter().enumerate() {
            let unst = |f: &Fit| {
                if f.unstable[i] > 0.0 {
                    format!(" ({:.0}% unstable)", f.unstable[i] * 100.0)
                } else {
                    String::new()
                }
            };
            md.push_str(&format!(
                "| {} | {} | {} | {}{} | {:+.3} | {}{} | {:+.3} |\n",
                label(t.row),
                t.controller.to_uppercase(),
                fmt_sig(t.j),
                fmt_sig(lit.j[i]),
                unst(lit),
                lit.log_ratios[i],
                fmt_sig(cal.j[i]),
                unst(cal),
                cal.log_ratios[i]
            ));
        }
        md.push_str(&format!(
            "| **mismatch (RMS r)** | | | | **{:.3}** | | **{:.3}** |\n",
            lit.mismatch, cal.mismatch
        ));
        let spread = |v: &[f64]| {
            let (min, _, _, _) = crate::stats(v);
            let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            format!(
                "{} (range {:.3}–{:.3})",
                v.iter()
                    .map(|x| format!("{x:.3}"))
                    .collect::<Vec<_>>()
                    .join(", "),
                min,
                max
            )
        };
        md.push_str(&format!(
            "\nNoise: the mismatch on the calibration seeds and on three more disjoint sets of {} seeds: literal {}; calibrated {}.\n",
            self.calib.realizations,
            spread(&self.seed_spread[0]),
            spread(&self.seed_spread[1])
        ));
        let f = self.found;
        md.push_str(&format!(
            "\nSearch: krigopt's run loop (candidate strategy, engine defaults, seed {}), {} trials ({} initial design points after the literal warm start, trial 0); best at trial {} ({}); the search's own best mismatch {} against the literal's {}. Best mismatch after 10, 25, 50, 100 % of the trials: {}.\n",
            self.calib.seed,
            f.trials,
            self.calib.initial,
            f.best_trial,
            match f.best_trial {
                0 => "the literal model",
                t if (t as usize) <= self.calib.initial => "a design point",
                _ => "a strategy point",
            },
            fmt_sig(f.best),
            fmt_sig(f.literal),
            [0.1, 0.25, 0.5, 1.0]
                .iter()
                .map(|q| {
                    let n = f.best_so_far.len();
                    let i = ((q * n as f64).ceil() as usize).clamp(1, n.max(1)) - 1;
                    f.best_so_far.get(i).map_or("–".into(), |v| fmt_sig(*v))
                })
                .collect::<Vec<_>>()
                .join(", ")
        ));
        md
    }

    fn heldout_md(&self) -> String {
        let p = heldout::paper_metrics();
        let mut md = format!(
            "None of these numbers is in the objective. Table 4 at the paper's controllers: its best spline PID and FOPID (Table 3) under each ± perturbation, J the mean over {} common seeds (the reproduction's re-evaluation seeds). Re-optimised: the paper's six optimizer rows rerun under each model with the Table 2 protocol ({} runs of {} evaluations, {} initial, {} realizations each); Table 4 there uses the best re-optimised spline controllers. Directions: as in `table4.md` (flat: a change below 0.1 % of nominal).\n\n",
            self.settings.realizations,
            self.settings.runs,
            self.settings.budget,
            self.settings.initial,
            self.settings.repeats
        );
        let names: Vec<&str> = self.variants.iter().map(|v| v.name).collect();
        md.push_str(&format!(
            "| check | paper | {} |\n|---|---|{}\n",
            names.join(" | "),
            "---|".repeat(names.len())
        ));
        let row = |md: &mut String, name: &str, paper: String, f: &dyn Fn(&Metrics) -> String| {
            let vals: Vec<String> = self.variants.iter().map(|v| f(&v.metrics)).collect();
            md.push_str(&format!("| {name} | {paper} | {} |\n", vals.join(" | ")));
        };
        let dirs = |t: (usize, usize, usize)| format!("{} of {} ({} flat)", t.0, t.2, t.1);
        row(
            &mut md,
            "Table 4 at the paper's controllers: directions agreeing",
            "32 of 32".into(),
            &|m| dirs(m.t4_paper),
        );
        row(
            &mut md,
            "Table 4 at the paper's controllers: RMS ln(J / paper J), 32 values",
            "0".into(),
            &|m| format!("{:.3}", m.t4_paper_rms),
        );
        row(
            &mut md,
            "Table 4 at the re-optimised controllers: directions agreeing",
            "32 of 32".into(),
            &|m| dirs(m.t4_reopt),
        );
        row(
            &mut md,
            "Table 2: RMS ln(J / paper J) of J_min and mean, 24 values",
            "0".into(),
            &|m| format!("{:.3}", m.t2_level_rms),
        );
        row(
            &mut md,
            "Table 2: RMS ln(std / paper std), 12 values",
            "0".into(),
            &|m| format!("{:.3}", m.t2_std_rms),
        );
        row(
            &mut md,
            "FOPID/PID ratio of J_min, spline row",
            fmt_sig(p.ratio_spline_min),
            &|m| fmt_sig(m.ratio_spline_min),
        );
        row(
            &mut md,
            "FOPID/PID ratio of the mean, spline row",
            fmt_sig(p.ratio_spline_mean),
            &|m| fmt_sig(m.ratio_spline_mean),
        );
        row(
            &mut md,
            "FOPID/PID ratio of J_min: RMS ln(ratio / paper ratio), 6 rows",
            "0".into(),
            &|m| format!("{:.3}", m.ratio_rms),
        );
        row(
            &mut md,
            "best FOPIDs with λ < 1 and μ < 1",
            format!("{} of 6", p.fopid_orders_below_one),
            &|m| format!("{} of 6", m.fopid_orders_below_one),
        );
        row(
            &mut md,
            "mean Kd of the best PIDs",
            format!("{:.3}", p.pid_kd_mean),
            &|m| format!("{:.3}", m.pid_kd_mean),
        );
        row(
            &mut md,
            "RMS normalised distance of the best x to the paper's (gains / 5, orders / 2)",
            "0".into(),
            &|m| format!("{:.3}", m.optima_distance),
        );

        // Table 2 side by side.
        md.push_str(&format!(
            "\nTable 2 after re-optimisation ({} runs), beside the paper:\n\n",
            self.settings.runs
        ));
        let cols = ["J_min", "mean", "std"];
        let mut head = String::from("| optimizer | controller |");
        let mut sep = String::from("|---|---|");
        for c in cols {
            head.push_str(&format!(" paper {c} |"));
            sep.push_str("---|");
            for v in self.variants {
                head.push_str(&format!(" {} {c} |", v.name));
                sep.push_str("---|");
            }
        }
        md.push_str(&format!("{head}\n{sep}\n"));
        for r in heldout::paper_rows() {
            for c in crate::runs::CONTROLLERS {
                let Some(pp) = paper::table2(r.id, c) else {
                    continue;
                };
                let mut line = format!("| {} | {} |", r.label, c.to_uppercase());
                for (k, pv) in [pp.j_min, pp.mean, pp.std].iter().enumerate() {
                    line.push_str(&format!(" {} |", fmt_sig(*pv)));
                    for v in self.variants {
                        let t = v
                            .reopt
                            .table2
                            .rows
                            .iter()
                            .find(|t| t.row.id == r.id && t.controller == c);
                        let val = t.map(|t| [t.j_min, t.mean, t.std][k]);
                        line.push_str(&format!(" {} |", val.map_or("–".into(), fmt_sig)));
                    }
                }
                md.push_str(&line);
                md.push('\n');
            }
        }

        // Where the optima lie.
        md.push_str("\nBest parameters after re-optimisation (Kp, Ki, Kd[, λ, μ]), beside the paper's Table 3:\n\n");
        md.push_str(&format!(
            "| optimizer | controller | paper | {} |\n|---|---|---|{}\n",
            names.join(" | "),
            "---|".repeat(names.len())
        ));
        for r in heldout::paper_rows() {
            for c in crate::runs::CONTROLLERS {
                let px = paper::table3(r.id, c).map_or("–".into(), x_text);
                let vals: Vec<String> = self
                    .variants
                    .iter()
                    .map(|v| {
                        tables::best_run(&v.reopt.runs, r.id, c)
                            .map_or("–".into(), |b| x_text(&b.best_x))
                    })
                    .collect();
                md.push_str(&format!(
                    "| {} | {} | {px} | {} |\n",
                    r.label,
                    c.to_uppercase(),
                    vals.join(" | ")
                ));
            }
        }

        // Table 4 at the paper's controllers.
        md.push_str("\nTable 4 at the paper's spline controllers (J increase / decrease; direction against the paper's):\n\n");
        md.push_str(&format!(
            "| parameter | ± | controller | paper | {} |\n|---|---|---|---|{}\n",
            names
                .iter()
                .map(|n| format!("{n} (nominal; inc / dec; directions)"))
                .collect::<Vec<_>>()
                .join(" | "),
            "---|".repeat(names.len())
        ));
        if let Some(first) = self.variants.first() {
            for (i, r0) in first.t4_paper.iter().enumerate() {
                let vals: Vec<String> = self
                    .variants
                    .iter()
                    .map(|v| {
                        let r = &v.t4_paper[i];
                        let (a, b) = r.directions();
                        format!(
                            "{}; {} / {}; {} / {}",
                            fmt_sig(r.nominal),
                            fmt_sig(r.increase),
                            fmt_sig(r.decrease),
                            a.name(),
                            b.name()
                        )
                    })
                    .collect();
                md.push_str(&format!(
                    "| {} | {}% | {} | {} / {} | {} |\n",
                    r0.label,
                    r0.fraction * 100.0,
                    r0.controller.to_uppercase(),
                    fmt_sig(r0.paper.0),
                    fmt_sig(r0.paper.1),
                    vals.join(" | ")
                ));
            }
        }
        md
    }

    fn verdict_md(&self) -> String {
        let mut md = String::new();
        let lit = &self.fits[0];
        let cal = &self.fits[1];
        md.push_str(&format!(
            "Fit (in the objective): mismatch {:.3} (literal) → {:.3} (calibrated), i.e. a typical factor of {:.2} → {:.2} between the model's J and the paper's at Table 3's controllers.\n\n",
            lit.mismatch,
            cal.mismatch,
            lit.mismatch.exp(),
            cal.mismatch.exp()
        ));
        let Some(checks) = self.checks() else {
            md.push_str("The best trial of the search is the literal model: no variant fits the paper's Table 3 better within the knobs' documented ranges, so there is nothing to ship.\n");
            return md;
        };
        md.push_str("Held out (not in the objective): is the calibrated model better than the literal one?\n\n| check | literal | calibrated | calibrated better |\n|---|---|---|---|\n");
        for c in &checks {
            md.push_str(&format!(
                "| {} | {} | {} | {} |\n",
                c.name,
                c.literal,
                c.calibrated,
                if c.better {
                    "yes"
                } else if c.worse {
                    "no (worse)"
                } else {
                    "no (equal)"
                }
            ));
        }
        let n = checks.iter().filter(|c| c.better).count();
        md.push_str(&format!(
            "\nRule: clearly better = better on at least 4 of the 5 checks, including the Table 2 level and the FOPID/PID ratio, and no fewer Table 4 directions agreeing. Result: better on {n} of 5: **{}**.\n",
            if heldout::clearly_better(&checks) {
                "the calibrated model is clearly better on the held-out checks"
            } else {
                "the calibrated model is not clearly better on the held-out checks"
            }
        ));
        md
    }

    fn timing_md(&self) -> String {
        let mut t = format!(
            "| quantity | value |\n|---|---|\n| command | `{}` |\n| search trials (computed now / total) | {} / {} |\n| search realizations per J | {} |\n| search wall time (this invocation) | {:.1} s |\n| search wall time (all invocations) | {:.1} s |\n",
            std::iter::once("krigopt".to_string())
                .chain(std::env::args().skip(1))
                .collect::<Vec<_>>()
                .join(" "),
            self.found.computed,
            self.found.trials,
            self.calib.realizations,
            self.found.wall,
            self.found.wall_total,
        );
        for v in self.variants {
            // The runs' own times are stored with them, so a refresh that reuses every run
            // still reports what computing them cost.
            let runs_time: f64 = v.reopt.runs.iter().map(|r| r.wall_time).sum();
            t.push_str(&format!(
                "| held-out re-optimisation, {} (this invocation; runs computed / total) | {:.1} s ({} / {}) |\n| held-out re-optimisation, {}: the stored runs' own wall times, summed over threads | {:.1} s |\n",
                v.name,
                v.reopt.wall,
                v.reopt.computed,
                v.reopt.runs.len(),
                v.name,
                runs_time
            ));
        }
        t.push_str(&format!(
            "| total wall time (this invocation) | {:.1} s |\n| threads (cores available) | {} ({}) |\n| CPU | {} |\n| load average at start | {} |\n| load average at end | {} |\n",
            self.wall,
            self.settings.workers,
            std::thread::available_parallelism().map_or(0, |n| n.get()),
            crate::cpu_model(),
            self.load_start,
            crate::load_average()
        ));
        t
    }

    /// The preset: an `[evaluator]` table and the same keys as `--set` flags.
    fn preset_files(&self) -> (String, String) {
        let mut toml = String::from(
            "# The calibrated microgrid model (krigopt reproduce calibrate): the config keys the\n# calibration changed from docs/microgrid.md's defaults. Use with\n#   krigopt run --plugin microgrid --config THIS_FILE ...\n# (or the same keys as --set flags, calibrated.sets, with krigopt reproduce).\n\n[evaluator]\n",
        );
        let mut sets = Vec::new();
        for (k, v) in self.preset {
            // `--set` parses a value as JSON, else takes it as a string: a string goes bare.
            let text = match v {
                Value::String(s) => s.clone(),
                other => other.to_string(),
            };
            let tv = toml_value(v);
            toml.push_str(&format!("{k} = {tv}\n"));
            sets.push(format!("--set {k}={}", shell_word(&text)));
        }
        (toml, sets.join(" ") + "\n")
    }

    /// Writes every file; returns their names.
    pub fn write(&self) -> Result<Vec<String>, ReproduceError> {
        let out = &self.settings.out;
        let (toml, sets) = self.preset_files();
        let files = [
            ("knobs.md", self.knobs_md()),
            ("fit.md", self.fit_md()),
            (
                "heldout.md",
                if self.variants.is_empty() {
                    String::new()
                } else {
                    self.heldout_md()
                },
            ),
            ("verdict.md", self.verdict_md()),
            ("timing.md", self.timing_md()),
            ("calibrated.toml", toml),
            ("calibrated.sets", sets),
        ];
        let mut names = Vec::new();
        for (name, text) in files {
            write_atomic(&out.join(name), text.as_bytes())?;
            names.push(name.to_string());
        }
        Ok(names)
    }
}

/// A JSON value as a TOML value (numbers, booleans, strings, arrays of those).
fn toml_value(v: &Value) -> String {
    match v {
        Value::String(s) => format!("{s:?}"),
        Value::Array(a) => format!(
            "[{}]",
            a.iter().map(toml_value).collect::<Vec<_>>().join(", ")
        ),
        other => other.to_string(),
    }
}

/// A word for a shell command line: quoted when it holds anything but safe characters.
fn shell_word(s: &str) -> String {
    if s.chars()
        .all(|c| c.is_ascii_alphanumeric() || "._-+:=,".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}
