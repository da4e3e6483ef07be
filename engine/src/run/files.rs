//! The files of a run folder (docs/cli.md, "Files written in DIR").

pub const JOURNAL_FILE: &str = "journal.jsonl";
pub const CHECKPOINT_FILE: &str = "checkpoint.bin";
pub const SUMMARY_FILE: &str = "summary.json";
pub const CONVERGENCE_FILE: &str = "convergence.svg";
pub const CONFIG_FILE: &str = "config.toml";
