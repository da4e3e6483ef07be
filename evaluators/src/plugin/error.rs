//! Why a plugin could not be found, loaded or used ([`PluginError`]), the names of the status
//! codes, and reading the messages plugins write into error buffers.

use krigopt_plugin::ffi::*;
use std::path::PathBuf;

/// Why a plugin could not be found, loaded or used. Every message names the file (or, for a
/// name not found, every directory searched) and says what was expected and what was found.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PluginError {
    #[error(
        "plugin `{name}` not found: looked for {} in {}",
        candidates.join(" and "),
        fmt_dirs(searched)
    )]
    NotFound {
        name: String,
        candidates: Vec<String>,
        searched: Vec<PathBuf>,
    },
    #[error("plugin file {} does not exist", path.display())]
    NoSuchFile { path: PathBuf },
    #[error("plugin path {} is not a regular file (expected a shared library, .so)", path.display())]
    NotAFile { path: PathBuf },
    #[error("cannot load plugin {}: {reason}", path.display())]
    Load { path: PathBuf, reason: String },
    #[error(
        "{} is not a krigopt plugin: expected it to export the symbol `krigopt_plugin_entry_v1` \
         (plugin ABI {KRIGOPT_ABI_MAJOR}.x), found no such symbol ({reason})",
        path.display()
    )]
    NoEntry { path: PathBuf, reason: String },
    #[error("plugin {}: incompatible plugin ABI: expected {expected}, found {found}", path.display())]
    Incompatible {
        path: PathBuf,
        expected: String,
        found: String,
    },
    #[error("plugin {}: invalid function table: {what}", path.display())]
    InvalidTable { path: PathBuf, what: String },
    #[error("plugin {}: invalid problem description: {what}", path.display())]
    InvalidDescription { path: PathBuf, what: String },
    #[error("plugin {} rejected the config: {message}", path.display())]
    Config { path: PathBuf, message: String },
    /// A host setting (an environment variable) has a value the host cannot use.
    #[error("{what}")]
    HostSetting { what: String },
    #[error("plugin {}: create failed ({}): {message}", path.display(), status_name(*code))]
    Create {
        path: PathBuf,
        code: i32,
        message: String,
    },
}

fn fmt_dirs(dirs: &[PathBuf]) -> String {
    if dirs.is_empty() {
        return "no directories (KRIGOPT_PLUGIN_PATH unset and the executable's directory unknown)"
            .to_owned();
    }
    dirs.iter()
        .map(|d| d.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The symbolic name of a status code, for messages.
pub fn status_name(code: i32) -> String {
    match code {
        KRIGOPT_OK => "KRIGOPT_OK".into(),
        KRIGOPT_EVAL_FAILED => "KRIGOPT_EVAL_FAILED".into(),
        KRIGOPT_BAD_ARGUMENT => "KRIGOPT_BAD_ARGUMENT".into(),
        KRIGOPT_FATAL => "KRIGOPT_FATAL".into(),
        KRIGOPT_INCOMPATIBLE => "KRIGOPT_INCOMPATIBLE".into(),
        other => format!("unknown status {other}"),
    }
}

/// The message a plugin wrote into an error buffer: up to the first NUL, lossy UTF-8 (an error
/// message is for humans; a garbled character is better than losing it).
pub(super) fn c_buf_message(buf: &[u8]) -> String {
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    String::from_utf8_lossy(&buf[..end]).trim().to_owned()
}
