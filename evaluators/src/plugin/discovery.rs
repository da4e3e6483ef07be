//! Finding a plugin by name or path: the search directories (`KRIGOPT_PLUGIN_PATH`, the
//! executable's directory, `../lib/krigopt`), the file names tried, and path resolution.

use super::error::PluginError;
use std::path::{Path, PathBuf};

/// The environment variable holding extra plugin directories (colon-separated).
pub const PLUGIN_PATH_ENV: &str = "KRIGOPT_PLUGIN_PATH";

/// Where a search directory comes from; decides what [`list_plugins`] opens there.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum DirKind {
    /// An entry of `KRIGOPT_PLUGIN_PATH`, or `../lib/krigopt`: plugin directories.
    PluginDir,
    /// The executable's own directory, which may hold unrelated libraries too.
    ExeDir,
}

pub(super) fn search_dirs_tagged() -> Vec<(PathBuf, DirKind)> {
    let mut dirs = Vec::new();
    if let Some(paths) = std::env::var_os(PLUGIN_PATH_ENV) {
        for d in std::env::split_paths(&paths) {
            if !d.as_os_str().is_empty() {
                dirs.push((std::path::absolute(&d).unwrap_or(d), DirKind::PluginDir));
            }
        }
    }
    let exe_dir = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf));
    if let Some(exe_dir) = exe_dir {
        // current_exe is canonical on Linux, so its parent is the real `..`.
        let up = exe_dir
            .parent()
            .map_or_else(|| exe_dir.join(".."), Path::to_path_buf);
        dirs.push((exe_dir, DirKind::ExeDir));
        dirs.push((up.join("lib").join("krigopt"), DirKind::PluginDir));
    }
    dirs
}

/// The directories searched for a plugin given by name, in order: each entry of
/// `KRIGOPT_PLUGIN_PATH` (empty entries skipped), the executable's directory, and
/// `../lib/krigopt` relative to it. Relative entries are made absolute.
pub fn search_dirs() -> Vec<PathBuf> {
    search_dirs_tagged().into_iter().map(|(d, _)| d).collect()
}

/// The file names tried for plugin `name`, in order.
pub fn candidate_file_names(name: &str) -> [String; 2] {
    [format!("libkrigopt_{name}.so"), format!("lib{name}.so")]
}

/// Whether a `--plugin` argument is a path (contains a `/` or ends in `.so`) rather than a name.
pub fn is_path_spec(spec: &str) -> bool {
    spec.contains('/') || spec.ends_with(".so")
}

/// Finds plugin `name` in [`search_dirs`]: in each directory, `libkrigopt_NAME.so` then
/// `libNAME.so`. The error lists every directory searched.
pub fn find_plugin(name: &str) -> Result<PathBuf, PluginError> {
    find_plugin_in(name, &search_dirs())
}

/// [`find_plugin`] over explicit directories.
pub fn find_plugin_in(name: &str, dirs: &[PathBuf]) -> Result<PathBuf, PluginError> {
    let candidates = candidate_file_names(name);
    for dir in dirs {
        for file in &candidates {
            let p = dir.join(file);
            if p.is_file() {
                return Ok(absolute(&p));
            }
        }
    }
    Err(PluginError::NotFound {
        name: name.to_owned(),
        candidates: candidates.to_vec(),
        searched: dirs.to_vec(),
    })
}

/// Resolves a `--plugin NAME|PATH` argument to an absolute path of an existing file.
pub fn resolve(spec: &str) -> Result<PathBuf, PluginError> {
    if is_path_spec(spec) {
        let p = absolute(Path::new(spec));
        if p.is_file() {
            Ok(p)
        } else if p.exists() {
            Err(PluginError::NotAFile { path: p })
        } else {
            Err(PluginError::NoSuchFile { path: p })
        }
    } else {
        find_plugin(spec)
    }
}

/// Canonical if possible (so one file loaded by two spellings is one library), else absolute.
pub(super) fn absolute(p: &Path) -> PathBuf {
    p.canonicalize()
        .or_else(|_| std::path::absolute(p))
        .unwrap_or_else(|_| p.to_path_buf())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn not_found_lists_every_directory() {
        let dirs = vec![
            PathBuf::from("/nonexistent/a"),
            PathBuf::from("/nonexistent/b"),
        ];
        let e = find_plugin_in("zzz", &dirs).unwrap_err().to_string();
        assert!(
            e.contains("libkrigopt_zzz.so") && e.contains("libzzz.so"),
            "{e}"
        );
        assert!(
            e.contains("/nonexistent/a") && e.contains("/nonexistent/b"),
            "{e}"
        );
    }

    #[test]
    fn path_specs() {
        assert!(is_path_spec("./x.so") && is_path_spec("libfoo.so") && is_path_spec("/a/b"));
        assert!(!is_path_spec("microgrid"));
        assert!(matches!(
            resolve("/nonexistent/libx.so"),
            Err(PluginError::NoSuchFile { .. })
        ));
    }
}
