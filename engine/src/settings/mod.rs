//! Settings: what a user chose, typed. The command line builds them from flags, a
//! configuration file and an evaluator's run defaults; the library runs from them, so every
//! caller (the command line, `serve`, the paper's reproduction, a program embedding the
//! library) resolves them the same way (docs/cli.md).

pub mod evaluator;
pub mod file;
pub mod fit;
pub mod names;
pub mod nugget;
pub mod outputs;
pub mod problem;
pub mod search;
pub mod stop;

/// A setting that cannot be used. The message names the flag or key (and the file and line
/// where one is known) and says what was expected and what was found.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct SettingsError(pub String);
