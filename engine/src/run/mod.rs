//! `krigopt run` as a library: a run folder, its setup (new or resumed), the driver loop that
//! evaluates and tells, and the files it leaves (docs/cli.md, "run").
//!
//! Dependencies point one way inside: `files`, `state` and `settings` at the bottom, `summary`
//! and `driver` (the loop) on them, `recovery` and `warm_start` on those, `setup` on everything.

pub mod driver;
pub mod files;
pub mod front;
pub mod recommend;
pub mod recovery;
pub mod reevaluate;
pub mod settings;
pub mod setup;
pub mod state;
pub mod summary;
pub mod trial;
pub mod trials_csv;
pub mod warm_start;

pub use driver::{result_records, run, RunError, RunOptions};
pub use files::*;
pub use front::{front, front_hypervolume, FrontPoint, Hypervolume};
pub use recovery::{journal_warm_start, recover_from_journal, Recovery};
pub use setup::{prepare, PreparedRun, RunRequest, SetupError};
pub use state::{Dispatch, RunState};
pub use summary::{best_so_far, summary, write_summary, BestPoint, Summary};
pub use trials_csv::{TrialsCsv, TRIALS_FILE};
