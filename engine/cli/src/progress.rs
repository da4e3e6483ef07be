//! Progress on stderr for `krigopt run`: an indicatif bar on a terminal; with
//! [`ProgressMode::Always`] and stderr redirected (a log file, a batch system), one plain line
//! every [`LINE_INTERVAL`] instead, since a bar redraws in place and indicatif draws nothing off
//! a terminal.

use krigopt::progress::{Progress, Snapshot};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// When to show progress (`--progress`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ProgressMode {
    /// A bar when stderr is a terminal, nothing otherwise.
    Auto,
    /// A bar on a terminal; otherwise (a log file) a plain line every 5 s and at the end.
    Always,
    Never,
}

/// Minimum time between two progress lines off a terminal.
const LINE_INTERVAL: Duration = Duration::from_secs(5);

/// The stderr view of a run's [`Progress`].
pub struct StderrProgress {
    bar: Option<indicatif::ProgressBar>,
    lines: Option<Lines>,
}

struct Lines {
    started: Instant,
    /// When the last line was printed, and at how many evaluations.
    last: Mutex<Option<(Instant, usize)>>,
}

impl StderrProgress {
    pub fn new(mode: ProgressMode, budget: Option<usize>) -> Self {
        use std::io::IsTerminal;
        let terminal = std::io::stderr().is_terminal();
        let none = StderrProgress {
            bar: None,
            lines: None,
        };
        match (mode, terminal) {
            (ProgressMode::Never, _) | (ProgressMode::Auto, false) => return none,
            (ProgressMode::Always, false) => {
                return StderrProgress {
                    lines: Some(Lines {
                        started: Instant::now(),
                        last: Mutex::new(None),
                    }),
                    ..none
                }
            }
            (_, true) => {}
        }
        let bar = match budget {
            Some(b) => indicatif::ProgressBar::new(b as u64),
            None => indicatif::ProgressBar::no_length(),
        };
        bar.set_draw_target(indicatif::ProgressDrawTarget::stderr_with_hz(4));
        let style = indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} evaluations, {msg} (eta {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> ");
        bar.set_style(style);
        StderrProgress {
            bar: Some(bar),
            ..none
        }
    }
}

/// "best 1.2e-3, waiting for trial 7 (40 s), 1 restart".
fn status_text(s: &Snapshot) -> String {
    let mut t = match s.best {
        Some(y) => format!("best {y:.6e}"),
        None => "no result yet".into(),
    };
    if let Some(w) = &s.waiting {
        t.push_str(&format!(
            ", waiting for trial {} ({:.0} s, {} in flight)",
            w.trial, w.seconds, s.in_flight
        ));
    }
    match s.restarts {
        0 => {}
        1 => t.push_str(", 1 restart"),
        n => t.push_str(&format!(", {n} restarts")),
    }
    t
}

impl Lines {
    fn print(&self, s: &Snapshot) {
        let of = s.budget.map_or(String::new(), |b| format!("/{b}"));
        eprintln!(
            "progress: {}{of} evaluations, {}, {:.1} s",
            s.evaluations,
            status_text(s),
            self.started.elapsed().as_secs_f64()
        );
    }
}

impl Progress for StderrProgress {
    fn update(&self, s: &Snapshot) {
        if let Some(b) = &self.bar {
            b.set_position(s.evaluations as u64);
            b.set_message(status_text(s));
        } else if let Some(l) = &self.lines {
            let now = Instant::now();
            let Ok(mut last) = l.last.lock() else { return };
            // A line every interval, even while nothing is told (the wait is news too).
            let due = match *last {
                None => true,
                Some((at, _)) => now - at >= LINE_INTERVAL,
            };
            if due {
                *last = Some((now, s.evaluations));
                l.print(s);
            }
        }
    }

    fn finish(&self, s: &Snapshot) {
        if let Some(b) = &self.bar {
            b.finish();
        } else if let Some(l) = &self.lines {
            let printed = l.last.lock().ok().and_then(|g| g.map(|(_, n)| n));
            if printed != Some(s.evaluations) {
                l.print(s);
            }
        }
    }
}
