//! `krigopt plugin list`: every plugin file in the discovery directories, in search order, each
//! loaded to report its info.

use super::discovery::{absolute, search_dirs_tagged, DirKind};
use super::error::PluginError;
use super::info::PluginInfo;
use super::library::load;
use std::collections::HashMap;
use std::path::PathBuf;

/// One file found by [`list_plugins`], with what loading it gave.
#[derive(Debug)]
pub struct PluginListing {
    /// The name `--plugin NAME` would use for this file.
    pub name: String,
    pub path: PathBuf,
    /// `Some(path)` when an earlier directory has a plugin of the same name, which wins.
    pub shadowed_by: Option<PathBuf>,
    pub info: Result<PluginInfo, PluginError>,
}

/// Scans the discovery directories for plugins, in search order, and loads each to report its
/// info. In `KRIGOPT_PLUGIN_PATH` directories and `../lib/krigopt` every `lib*.so` is a
/// candidate; in the executable's own directory only `libkrigopt_*.so`, so that unrelated
/// libraries next to the binary are not opened. Note that every listed file stays loaded.
pub fn list_plugins() -> Vec<PluginListing> {
    let mut seen: HashMap<String, PathBuf> = HashMap::new();
    let mut out = Vec::new();
    for (dir, kind) in search_dirs_tagged() {
        let only_krigopt = kind == DirKind::ExeDir;
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        let mut files: Vec<(String, PathBuf)> = entries
            .filter_map(Result::ok)
            .filter_map(|e| {
                let file = e.file_name().into_string().ok()?;
                let stem = file.strip_prefix("lib")?.strip_suffix(".so")?;
                let name = match stem.strip_prefix("krigopt_") {
                    Some(n) => n,
                    None if only_krigopt => return None,
                    None => stem,
                };
                (!name.is_empty() && e.path().is_file()).then(|| (name.to_owned(), e.path()))
            })
            .collect();
        // `libkrigopt_NAME.so` before `libNAME.so`, as discovery tries them.
        files.sort_by_key(|(name, p)| {
            let plain = !p
                .file_name()
                .is_some_and(|f| f.to_string_lossy().starts_with("libkrigopt_"));
            (name.clone(), plain)
        });
        for (name, path) in files {
            let path = absolute(&path);
            let shadowed_by = seen.get(&name).cloned();
            if shadowed_by.is_none() {
                seen.insert(name.clone(), path.clone());
            }
            let info = load(&path).map(|lib| lib.info().clone());
            out.push(PluginListing {
                name,
                path,
                shadowed_by,
                info,
            });
        }
    }
    out
}
