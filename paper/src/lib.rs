//! `krigopt reproduce`: the experiments of Pan & Das 2015 on the microgrid model
//! (docs/microgrid.md "Experiments"), written as Markdown + CSV tables and SVG figures, each beside
//! the paper's values.
//!
//! - [`runs`]: the Table 2 optimizations (rows × controllers × runs), in parallel, stored one
//!   JSON file per run so an interrupted reproduction resumes where it stopped.
//! - [`tables`]: Tables 2–4, the limiter statistics and the checks of the paper's claims.
//! - [`figures`]: Figures 4–13 from the microgrid plugin's traces.
//! - [`paper`]: the paper's own numbers, typed in and labelled as such.
//! - [`microgrid`]: the one place the microgrid is reached: `libkrigopt_microgrid.so` through
//!   the plugin ABI (configs as its config JSON, replicates as one `evaluate_batch`, traces).
//!
//! Seeds: run r (0-based) of every optimizer uses seed r + 1, and trial/replicate seeds derive
//! from it exactly as in `krigopt run`. Every re-evaluation (Table 3's fresh J, Table 4, the
//! figures) uses one fixed set of common seeds ([`common_seeds`]) that no optimization used, so
//! differences between controllers and perturbations are not Monte-Carlo noise between seed sets.

pub mod calibrate;
pub mod claims;
pub mod figures;
pub mod microgrid;
pub mod paper;
pub mod runs;
pub mod tables;

use krigopt::optimizer::replicate_seed;
pub use microgrid::Microgrid;
use serde_json::{Map, Value};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What to produce.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    Table2,
    Table3,
    Table4,
    Figures,
    All,
    /// The fidelity calibration ([`calibrate`]).
    Calibrate,
}

impl std::str::FromStr for Target {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "table2" => Ok(Target::Table2),
            "table3" => Ok(Target::Table3),
            "table4" => Ok(Target::Table4),
            "figures" => Ok(Target::Figures),
            "all" => Ok(Target::All),
            "calibrate" => Ok(Target::Calibrate),
            other => Err(format!(
                "unknown target '{other}', expected table2, table3, table4, figures, all or calibrate"
            )),
        }
    }
}

/// The settings of a reproduction.
#[derive(Clone, Debug)]
pub struct Settings {
    /// Independent runs per (optimizer, controller); the paper: 30.
    pub runs: usize,
    pub out: PathBuf,
    /// Threads running optimizations (one optimization per thread).
    pub workers: usize,
    /// Microgrid config overrides (`--set`), e.g. `fo_integral = "integer_times_ora"`.
    pub sets: Map<String, Value>,
    /// Evaluations per run (paper: 150).
    pub budget: usize,
    /// Initial SLHD points of the kriging rows (paper: 50).
    pub initial: usize,
    /// Realizations per evaluation (paper: 10).
    pub repeats: usize,
    /// Realizations of every re-evaluation (Table 3's fresh J, Table 4); at least 10.
    pub realizations: usize,
    /// Controllers to run ("pid", "fopid").
    pub controllers: Vec<&'static str>,
    /// The microgrid plugin every simulation goes through ([`Microgrid::open`]).
    pub microgrid: Microgrid,
}

/// A reproduction's failure: bad settings (exit 2) or a failure while working (exit 1).
#[derive(Debug)]
pub enum ReproduceError {
    Usage(String),
    Run(String),
}

impl std::fmt::Display for ReproduceError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ReproduceError::Usage(m) | ReproduceError::Run(m) => f.write_str(m),
        }
    }
}

/// The common seeds of every re-evaluation: replicates of a run seed no optimization uses
/// (optimizations use 1..=runs).
pub fn common_seeds(n: usize) -> Vec<u64> {
    const BASE: u64 = 0x7265_7072_6f64_7563; // "reproduc"
    (0..n as u64).map(|r| replicate_seed(BASE, 0, r)).collect()
}

/// Writes a file through a temporary name and a rename, so an interrupted reproduction never
/// leaves a truncated run file that would later be read as finished.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ReproduceError> {
    let err = |e: std::io::Error| ReproduceError::Run(format!("{}: {e}", path.display()));
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(err)?;
    }
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).map_err(err)?;
    std::fs::rename(&tmp, path).map_err(err)
}

/// The 1-, 5- and 15-minute load averages (Linux), for the timing record.
pub(crate) fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|| "unknown".into())
}

/// The CPU model (Linux), for the timing record.
pub(crate) fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// Runs a reproduction and returns the summary document printed on stdout.
pub fn reproduce(target: Target, settings: &Settings) -> Result<Value, ReproduceError> {
    if target == Target::Calibrate {
        return calibrate::calibrate(settings, &calibrate::CalibrationSettings::default());
    }
    krigopt::kriging::sequential_linear_algebra();
    let started = Instant::now();
    let load_start = load_average();
    // Validate the microgrid config before any work.
    for c in &settings.controllers {
        runs::microgrid_model(settings, c)?;
    }
    let rows: Vec<runs::Row> = match target {
        Target::Table4 => runs::ROWS
            .iter()
            .filter(|r| r.id == "spline")
            .copied()
            .collect(),
        _ => runs::ROWS.to_vec(),
    };
    let (all_runs, computed) = runs::ensure_runs(settings, &rows, &settings.controllers)?;
    let runs_wall = started.elapsed().as_secs_f64();
    let mut files = Vec::new();
    let out = &settings.out;
    let mut write = |name: &str, text: &str| -> Result<(), ReproduceError> {
        write_atomic(&out.join(name), text.as_bytes())?;
        files.push(name.to_string());
        Ok(())
    };
    let want = |t: Target| target == t || target == Target::All;
    let t2 = tables::table2(settings, &all_runs);
    if want(Target::Table2) {
        write("table2.md", &t2.markdown)?;
        write("table2.csv", &t2.csv)?;
    }
    if want(Target::Table3) {
        let t = tables::table3(settings, &all_runs)?;
        write("table3.md", &t.markdown)?;
        write("table3.csv", &t.csv)?;
    }
    let mut t4 = None;
    if want(Target::Table4) {
        let t = tables::table4(settings, &all_runs)?;
        write("table4.md", &t.markdown)?;
        write("table4.csv", &t.csv)?;
        t4 = Some(t);
    }
    let mut fig_facts = None;
    if want(Target::Figures) {
        let (figs, facts) = figures::all(settings, &all_runs)?;
        for (name, svg) in figs {
            write(&name, &svg)?;
        }
        write("limiters.md", &facts.limiters_markdown)?;
        write("limiters.csv", &facts.limiters_csv)?;
        fig_facts = Some(facts);
    }
    if want(Target::Table2) {
        // With `table2` alone only the Table 2 claims can be checked.
        let claims = claims::claims(&t2, t4.as_ref(), fig_facts.as_ref());
        write("claims.md", &claims)?;
    }
    let wall = started.elapsed().as_secs_f64();
    let timing = format!(
        "| quantity | value |\n|---|---|\n| command | `{}` |\n| command target | {target:?} |\n| runs per row | {} |\n| budget / initial / repeats | {} / {} / {} |\n| threads (cores available) | {} ({}) |\n| CPU | {} |\n| runs computed / reused | {} / {} |\n| wall time of the runs | {:.1} s |\n| total wall time | {:.1} s |\n| load average at start | {} |\n| load average at end | {} |\n| microgrid --set | {} |\n",
        std::iter::once("krigopt".to_string())
            .chain(std::env::args().skip(1))
            .collect::<Vec<_>>()
            .join(" "),
        settings.runs,
        settings.budget,
        settings.initial,
        settings.repeats,
        settings.workers,
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        cpu_model(),
        computed,
        all_runs.len() - computed,
        runs_wall,
        wall,
        load_start,
        load_average(),
        if settings.sets.is_empty() {
            "(none)".to_string()
        } else {
            Value::Object(settings.sets.clone()).to_string()
        }
    );
    // `timing.md` records the last invocation that computed runs, so a rerun that only reuses
    // stored runs (e.g. to refresh a document) does not overwrite the real cost.
    write("timing_last.md", &timing)?;
    if computed > 0 || !out.join("timing.md").exists() {
        write("timing.md", &timing)?;
    }
    eprintln!(
        "reproduce: wrote {} files in {} ({wall:.1} s)",
        files.len(),
        out.display()
    );
    Ok(serde_json::json!({
        "out_dir": out.display().to_string(),
        "files": files,
        "runs": all_runs.len(),
        "runs_computed": computed,
        "wall_time": wall,
        "runs_wall_time": runs_wall,
    }))
}

/// Replaces, in a Markdown document, the lines between a line `<!-- include: NAME -->` and the
/// next line `<!-- end include -->` with the file NAME of the output folder, so the document's
/// numbers are the command's output rather than hand copies. Markers count only as whole lines,
/// so prose can mention them. Returns how many blocks were replaced.
pub fn update_document(doc: &Path, out: &Path) -> Result<usize, ReproduceError> {
    update_document_blocks(doc, out, |_| true)
}

/// [`update_document`] for a calibration's output folder: `out` is a subfolder of the
/// reproduction's folder (e.g. `reproduction/calibrate`), and the document includes its files
/// relative to that parent (`<!-- include: calibrate/verdict.md -->`), beside blocks of the
/// reproduction itself. Only the blocks whose file lies in `out` are refreshed; the others are
/// left as they are (they belong to another command's output).
pub fn update_document_subfolder(doc: &Path, out: &Path) -> Result<usize, ReproduceError> {
    let root = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let Some(name) = out.file_name().and_then(|n| n.to_str()) else {
        return Err(ReproduceError::Usage(format!(
            "--update-doc: --out {} has no folder name to include files under",
            out.display()
        )));
    };
    let prefix = format!("{name}/");
    update_document_blocks(doc, root, |file| file.starts_with(&prefix))
}

/// Refreshes the include blocks of `doc` whose file name `refresh` accepts, from `root`.
fn update_document_blocks(
    doc: &Path,
    out: &Path,
    refresh: impl Fn(&str) -> bool,
) -> Result<usize, ReproduceError> {
    const OPEN: &str = "<!-- include: ";
    const END: &str = "<!-- end include -->";
    let err = |p: &Path, e: std::io::Error| ReproduceError::Run(format!("{}: {e}", p.display()));
    let text = std::fs::read_to_string(doc).map_err(|e| err(doc, e))?;
    let mut result = String::with_capacity(text.len());
    let mut lines = text.lines().enumerate();
    let mut count = 0;
    while let Some((n, line)) = lines.next() {
        result.push_str(line);
        result.push('\n');
        let t = line.trim();
        let Some(name) = t.strip_prefix(OPEN).and_then(|r| r.strip_suffix("-->")) else {
            continue;
        };
        if !refresh(name.trim()) {
            continue;
        }
        let path = out.join(name.trim());
        let content = std::fs::read_to_string(&path).map_err(|e| err(&path, e))?;
        result.push_str(content.trim_end());
        result.push('\n');
        if !lines.any(|(_, l)| l.trim() == END) {
            return Err(ReproduceError::Run(format!(
                "{}:{}: include of {} has no '{END}' line",
                doc.display(),
                n + 1,
                name.trim()
            )));
        }
        result.push_str(END);
        result.push('\n');
        count += 1;
    }
    write_atomic(doc, result.as_bytes())?;
    Ok(count)
}

/// A number with 4 significant digits, in fixed notation where that stays readable.
pub fn fmt_sig(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".into();
    }
    let mag = v.abs().log10().floor() as i32;
    if (-4..5).contains(&mag) {
        let decimals = (3 - mag).max(0) as usize;
        format!("{v:.decimals$}")
    } else {
        format!("{v:.3e}")
    }
}

/// Minimum, mean, sample standard deviation (n − 1) and median.
pub fn stats(values: &[f64]) -> (f64, f64, f64, f64) {
    let n = values.len();
    if n == 0 {
        return (f64::NAN, f64::NAN, f64::NAN, f64::NAN);
    }
    let min = values.iter().copied().fold(f64::INFINITY, f64::min);
    let mean = values.iter().sum::<f64>() / n as f64;
    let var = if n > 1 {
        values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64
    } else {
        0.0
    };
    (min, mean, var.sqrt(), median(values))
}

pub fn median(values: &[f64]) -> f64 {
    let mut v: Vec<f64> = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => v[n / 2],
        _ => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

#[cfg(test)]
mod tests {
    use crate::*;

    #[test]
    fn numbers_keep_four_significant_digits() {
        assert_eq!(fmt_sig(0.013916), "0.01392");
        assert_eq!(fmt_sig(6.95936), "6.959");
        assert_eq!(fmt_sig(27.77352), "27.77");
        assert_eq!(fmt_sig(3.5e-6), "3.500e-6");
        assert_eq!(fmt_sig(0.0), "0");
    }

    #[test]
    fn stats_use_the_sample_deviation() {
        let (min, mean, std, med) = stats(&[1.0, 2.0, 3.0, 10.0]);
        assert_eq!((min, mean, med), (1.0, 4.0, 2.5));
        assert!((std - (50.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!(stats(&[]).0.is_nan());
    }

    #[test]
    fn common_seeds_are_not_run_seeds() {
        let s = common_seeds(50);
        assert_eq!(s.len(), 50);
        for r in 0..30 {
            for t in 0..150 {
                assert!(!s.contains(&replicate_seed(r + 1, t, 0)));
            }
        }
    }

    #[test]
    fn documents_get_the_included_files_and_prose_markers_are_left_alone() {
        let dir = std::env::temp_dir().join(format!("krigopt-doc-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("t.md"), "| a |\n|---|\n| 1 |\n").unwrap();
        let doc = dir.join("DOC.md");
        let text = "Intro with `<!-- include: FILE -->` in prose.\n<!-- include: t.md -->\nold\n<!-- end include -->\ntail\n";
        std::fs::write(&doc, text).unwrap();
        assert_eq!(update_document(&doc, &dir).unwrap(), 1);
        let got = std::fs::read_to_string(&doc).unwrap();
        assert_eq!(
            got,
            "Intro with `<!-- include: FILE -->` in prose.\n<!-- include: t.md -->\n| a |\n|---|\n| 1 |\n<!-- end include -->\ntail\n"
        );
        // Idempotent.
        assert_eq!(update_document(&doc, &dir).unwrap(), 1);
        assert_eq!(std::fs::read_to_string(&doc).unwrap(), got);
        std::fs::write(&doc, "<!-- include: t.md -->\nno end\n").unwrap();
        assert!(update_document(&doc, &dir).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A calibration's folder refreshes its own blocks (named from the parent folder) and leaves
    /// the reproduction's blocks untouched, even where a file of the same name exists in it.
    #[test]
    fn a_subfolder_refreshes_only_its_own_blocks() {
        let dir = std::env::temp_dir().join(format!("krigopt-docsub-{}", std::process::id()));
        let sub = dir.join("calibrate");
        std::fs::create_dir_all(&sub).unwrap();
        std::fs::write(sub.join("verdict.md"), "new verdict\n").unwrap();
        std::fs::write(sub.join("timing.md"), "calibration timing\n").unwrap();
        let doc = dir.join("DOC.md");
        let text = "<!-- include: timing.md -->\nreproduction timing\n<!-- end include -->\n<!-- include: calibrate/verdict.md -->\nold\n<!-- end include -->\n";
        std::fs::write(&doc, text).unwrap();
        assert_eq!(update_document_subfolder(&doc, &sub).unwrap(), 1);
        assert_eq!(
            std::fs::read_to_string(&doc).unwrap(),
            "<!-- include: timing.md -->\nreproduction timing\n<!-- end include -->\n<!-- include: calibrate/verdict.md -->\nnew verdict\n<!-- end include -->\n"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn composed_figures_are_one_titled_svg() {
        let panel = krigopt_report::line_chart_svg(
            "p",
            "x",
            "y",
            &[krigopt_report::Series {
                label: "s",
                points: vec![(0.0, 1.0), (1.0, 2.0)],
                color: krigopt_report::PALETTE[0],
            }],
            false,
        )
        .unwrap();
        let svg = figures::compose("Fig. 99 — A & B", &[panel.clone(), panel], 2);
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert_eq!(svg.matches("<svg").count(), 3);
        assert_eq!(svg.matches("</svg>").count(), 3);
        assert!(svg.contains("Fig. 99 — A &amp; B"));
        assert!(svg.contains("<svg x=\"800\" y=\"40\""));
    }
}
