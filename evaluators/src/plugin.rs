//! The in-process host of dynamic-library evaluator plugins (docs/plugin-abi.md).
//!
//! Loading goes: [`resolve`] a `--plugin NAME|PATH` to an absolute file (discovery by name
//! searches `KRIGOPT_PLUGIN_PATH`, the executable's directory and `../lib/krigopt` relative to
//! it) → [`load`] it (dlopen, find `krigopt_plugin_entry_v1`, negotiate, validate the table) →
//! [`PluginLibrary::factory`] for a config (describe, validate the description, create a first
//! instance to surface config errors now rather than at the first evaluation).
//!
//! Nothing a plugin returns is trusted: every string is checked for NULL and UTF-8, the
//! description JSON is parsed and checked, sizes are checked on every call, and every error
//! names the file. Libraries are never unloaded (docs/pitfalls.md: `dlclose` of a Rust cdylib with
//! thread-local destructors can crash, and instances must not outlive their code), so each file
//! is loaded once per process and kept in a global registry.
//!
//! Threads follow the plugin's flags. With `INSTANCE_SEND` an instance lives inside its
//! [`PluginEvaluator`] and moves with it; without it, each instance is confined to a dedicated
//! thread that creates, evaluates and destroys it, and calls are forwarded over a channel.
//! Without `INSTANCES_PARALLEL`, [`EvaluatorFactory::max_parallel`] is 1 and, as a second line
//! of defence, evaluations of that library are serialised by a mutex.

use crate::{EvalError, Evaluator, EvaluatorFactory, Input, Problem, RunDefaults};
use krigopt_plugin::ffi::*;
use libloading::Library;
use serde_json::Value;
use std::collections::HashMap;
use std::ffi::{c_char, CStr, CString};
use std::fmt;
use std::path::{Path, PathBuf};
use std::ptr::NonNull;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex, OnceLock};

/// The environment variable holding extra plugin directories (colon-separated).
pub const PLUGIN_PATH_ENV: &str = "KRIGOPT_PLUGIN_PATH";

/// Capacity of the error buffer passed to `create` and `evaluate`; longer messages are
/// truncated by the plugin.
const ERR_CAP: usize = 1024;

/// A description larger than this is refused rather than allocated (a corrupt size answer).
const MAX_DESCRIPTION_BYTES: i64 = 64 << 20;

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

// ---------------------------------------------------------------------------------------------
// Discovery
// ---------------------------------------------------------------------------------------------

/// Where a search directory comes from; decides what [`list_plugins`] opens there.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum DirKind {
    /// An entry of `KRIGOPT_PLUGIN_PATH`, or `../lib/krigopt`: plugin directories.
    PluginDir,
    /// The executable's own directory, which may hold unrelated libraries too.
    ExeDir,
}

fn search_dirs_tagged() -> Vec<(PathBuf, DirKind)> {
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
fn absolute(p: &Path) -> PathBuf {
    p.canonicalize()
        .or_else(|_| std::path::absolute(p))
        .unwrap_or_else(|_| p.to_path_buf())
}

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

// ---------------------------------------------------------------------------------------------
// Loading and negotiation
// ---------------------------------------------------------------------------------------------

/// What negotiation found: for `krigopt plugin info` and `list`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PluginInfo {
    pub path: PathBuf,
    /// The negotiated ABI version (major is always 1).
    pub abi_major: u32,
    pub abi_minor: u32,
    /// The plugin's `struct_size` for its table.
    pub struct_size: u32,
    pub flags: u32,
    pub name: String,
    pub version: String,
    pub description: String,
}

impl PluginInfo {
    /// The flag names set, e.g. `["INSTANCE_SEND", "INSTANCES_PARALLEL"]`; unknown bits as hex.
    pub fn flag_names(&self) -> Vec<String> {
        let mut names = Vec::new();
        let known = [
            (KRIGOPT_FLAG_INSTANCE_SEND, "INSTANCE_SEND"),
            (KRIGOPT_FLAG_INSTANCES_PARALLEL, "INSTANCES_PARALLEL"),
            (KRIGOPT_FLAG_STOCHASTIC, "STOCHASTIC"),
        ];
        let mut rest = self.flags;
        for (bit, name) in known {
            if self.flags & bit != 0 {
                names.push(name.to_owned());
                rest &= !bit;
            }
        }
        if rest != 0 {
            names.push(format!("{rest:#x}"));
        }
        names
    }

    /// Both `INSTANCE_SEND` and `INSTANCES_PARALLEL`: one instance per worker thread.
    pub fn parallel(&self) -> bool {
        let both = KRIGOPT_FLAG_INSTANCE_SEND | KRIGOPT_FLAG_INSTANCES_PARALLEL;
        self.flags & both == both
    }

    pub fn instance_send(&self) -> bool {
        self.flags & KRIGOPT_FLAG_INSTANCE_SEND != 0
    }
}

impl fmt::Display for PluginInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "name:        {}", self.name)?;
        writeln!(f, "version:     {}", self.version)?;
        writeln!(f, "description: {}", self.description)?;
        writeln!(f, "file:        {}", self.path.display())?;
        writeln!(f, "abi:         {}.{}", self.abi_major, self.abi_minor)?;
        let flags = self.flag_names();
        write!(
            f,
            "flags:       {}",
            if flags.is_empty() {
                "none".into()
            } else {
                flags.join(" | ")
            }
        )
    }
}

/// A loaded, negotiated plugin library. Lives for the rest of the process (`&'static`).
pub struct PluginLibrary {
    info: PluginInfo,
    describe_fn: DescribeFn,
    create_fn: CreateFn,
    destroy_fn: DestroyFn,
    evaluate_fn: EvaluateFn,
    /// Held around each evaluation when the plugin does not allow parallel instances.
    serial: Option<Mutex<()>>,
    /// Keeps the code mapped; never dropped (see the module docs).
    _library: &'static Library,
}

impl fmt::Debug for PluginLibrary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("PluginLibrary")
            .field("info", &self.info)
            .finish_non_exhaustive()
    }
}

fn registry() -> &'static Mutex<HashMap<PathBuf, &'static PluginLibrary>> {
    static REGISTRY: OnceLock<Mutex<HashMap<PathBuf, &'static PluginLibrary>>> = OnceLock::new();
    REGISTRY.get_or_init(Default::default)
}

/// Resolves `spec` (NAME or PATH) and loads it: [`resolve`] then [`load`].
pub fn open(spec: &str) -> Result<&'static PluginLibrary, PluginError> {
    load(&resolve(spec)?)
}

/// Opens `spec` (NAME or PATH) and makes a factory for `config` (JSON object text, "" →
/// defaults): what `--plugin SPEC` with an `[evaluator]` config needs.
pub fn factory(spec: &str, config: &str) -> Result<PluginFactory, PluginError> {
    open(spec)?.factory(config)
}

/// Loads and negotiates the plugin file at `path`; loading the same file again returns the
/// same library. The path is made absolute first.
pub fn load(path: &Path) -> Result<&'static PluginLibrary, PluginError> {
    let path = absolute(path);
    if path.exists() && !path.is_file() {
        return Err(PluginError::NotAFile { path });
    }
    if !path.is_file() {
        return Err(PluginError::NoSuchFile { path });
    }
    // Holding the lock while loading also serialises dlopen + negotiation of one file.
    let mut reg = registry().lock().unwrap_or_else(|p| p.into_inner());
    if let Some(lib) = reg.get(&path) {
        return Ok(lib);
    }
    // SAFETY: loading a library runs its initialisers; that is the point of a plugin, and the
    // user chose the file. The library is leaked so it is never unloaded.
    let library: &'static Library = match unsafe { Library::new(&path) } {
        Ok(l) => Box::leak(Box::new(l)),
        Err(e) => {
            return Err(PluginError::Load {
                path,
                reason: loader_reason(&e),
            })
        }
    };
    let lib: &'static PluginLibrary = Box::leak(Box::new(negotiate(&path, library)?));
    reg.insert(path, lib);
    Ok(lib)
}

/// libloading's error with the system's reason (`dlerror`), which its `Display` leaves out
/// ("dlopen failed") and keeps as the error's source.
fn loader_reason(e: &libloading::Error) -> String {
    match std::error::Error::source(e) {
        Some(cause) => format!("{e}: {cause}"),
        None => e.to_string(),
    }
}

/// Reads a static string field of the table.
///
/// # Safety
/// `p` is NULL or points to a NUL-terminated string that lives as long as the library.
unsafe fn table_str(path: &Path, p: *const c_char, field: &str) -> Result<String, PluginError> {
    let bad = |what: String| PluginError::InvalidTable {
        path: path.to_path_buf(),
        what,
    };
    if p.is_null() {
        return Err(bad(format!(
            "`{field}` is NULL, expected a static UTF-8 string"
        )));
    }
    // SAFETY: non-NULL; NUL-terminated per the ABI.
    let s = unsafe { CStr::from_ptr(p) };
    s.to_str()
        .map(str::to_owned)
        .map_err(|e| bad(format!("`{field}` is not valid UTF-8 ({e})")))
}

fn negotiate(path: &Path, library: &'static Library) -> Result<PluginLibrary, PluginError> {
    // SAFETY: the symbol's type is fixed by the ABI; a library lying about it is beyond any
    // check a host can make.
    let entry: EntryFn = match unsafe { library.get::<EntryFn>(KRIGOPT_ENTRY_SYMBOL) } {
        Ok(sym) => *sym,
        Err(e) => {
            return Err(PluginError::NoEntry {
                path: path.to_path_buf(),
                reason: loader_reason(&e),
            })
        }
    };
    let host = KrigoptHost::current();
    let mut table: *const KrigoptPluginV1 = std::ptr::null();
    // SAFETY: both pointers are valid for the call.
    let code = unsafe { entry(&host, &mut table) };
    let incompatible = |expected: String, found: String| PluginError::Incompatible {
        path: path.to_path_buf(),
        expected,
        found,
    };
    if code == KRIGOPT_INCOMPATIBLE {
        return Err(incompatible(
            format!("a plugin accepting ABI {KRIGOPT_ABI_MAJOR}.{KRIGOPT_ABI_MINOR}"),
            "krigopt_plugin_entry_v1 answered KRIGOPT_INCOMPATIBLE".into(),
        ));
    }
    let invalid = |what: String| PluginError::InvalidTable {
        path: path.to_path_buf(),
        what,
    };
    if code != KRIGOPT_OK {
        return Err(invalid(format!(
            "krigopt_plugin_entry_v1 returned {}, expected KRIGOPT_OK (0)",
            status_name(code)
        )));
    }
    if table.is_null() {
        return Err(invalid(
            "krigopt_plugin_entry_v1 returned KRIGOPT_OK but a NULL table".into(),
        ));
    }
    if !table.is_aligned() {
        return Err(invalid(format!("the table at {table:p} is misaligned")));
    }
    // Before reading anything else: the first two fields exist in every version of the table.
    // SAFETY: non-NULL and aligned; every table starts with these two u32 fields.
    let (struct_size, abi_major) = unsafe {
        let head = table.cast::<u32>();
        (head.read(), head.add(1).read())
    };
    if abi_major != KRIGOPT_ABI_MAJOR {
        return Err(incompatible(
            format!("ABI major {KRIGOPT_ABI_MAJOR}"),
            format!("a table with ABI major {abi_major}"),
        ));
    }
    if (struct_size as usize) < KRIGOPT_PLUGIN_V1_0_SIZE {
        return Err(invalid(format!(
            "struct_size is {struct_size} bytes, expected at least {KRIGOPT_PLUGIN_V1_0_SIZE} \
             (sizeof(krigopt_plugin_v1) of ABI 1.0)"
        )));
    }
    // SAFETY: the plugin declares at least the 1.0 size; copy the 1.0 fields only.
    let t: KrigoptPluginV1 = unsafe { table.read() };
    // A plugin must answer a minor <= the host's; one claiming more still carries every 1.0
    // field (minors only append), so the host uses it as 1.0 rather than refusing it.
    // (`min` is a no-op while the host's minor is 0; it stops being one when the host grows.)
    #[allow(clippy::unnecessary_min_or_max)]
    let abi_minor = t.abi_minor.min(KRIGOPT_ABI_MINOR);
    // SAFETY: static strings of the library, per the ABI.
    let (name, version, description) = unsafe {
        (
            table_str(path, t.name, "name")?,
            table_str(path, t.version, "version")?,
            table_str(path, t.description, "description")?,
        )
    };
    let missing = |f: &str| invalid(format!("function pointer `{f}` is NULL"));
    let describe_fn = t.describe.ok_or_else(|| missing("describe"))?;
    let create_fn = t.create.ok_or_else(|| missing("create"))?;
    let destroy_fn = t.destroy.ok_or_else(|| missing("destroy"))?;
    let evaluate_fn = t.evaluate.ok_or_else(|| missing("evaluate"))?;
    let info = PluginInfo {
        path: path.to_path_buf(),
        abi_major,
        abi_minor,
        struct_size,
        flags: t.flags,
        name,
        version,
        description,
    };
    let serial = (t.flags & KRIGOPT_FLAG_INSTANCES_PARALLEL == 0).then(|| Mutex::new(()));
    Ok(PluginLibrary {
        info,
        describe_fn,
        create_fn,
        destroy_fn,
        evaluate_fn,
        serial,
        _library: library,
    })
}

// ---------------------------------------------------------------------------------------------
// Description
// ---------------------------------------------------------------------------------------------

/// The answer of `describe`: the raw JSON document and the [`Problem`] parsed from it.
#[derive(Clone, Debug, PartialEq)]
pub struct Described {
    pub json: Value,
    pub problem: Problem,
}

impl PluginLibrary {
    pub fn info(&self) -> &PluginInfo {
        &self.info
    }

    pub fn path(&self) -> &Path {
        &self.info.path
    }

    fn config_cstring(&self, config: &str) -> Result<CString, PluginError> {
        CString::new(config).map_err(|_| PluginError::Config {
            path: self.info.path.clone(),
            message: "the config text contains a NUL byte".into(),
        })
    }

    /// Calls `describe` for `config` (JSON object text; "" → defaults) and validates the answer.
    pub fn describe(&self, config: &str) -> Result<Described, PluginError> {
        let c_config = self.config_cstring(config)?;
        let path = &self.info.path;
        let invalid = |what: String| PluginError::InvalidDescription {
            path: path.clone(),
            what,
        };
        let mut buf = vec![0u8; 4096];
        // Ask, and ask again once with the size the plugin said it needs.
        for attempt in 0..2 {
            buf.fill(0);
            let cap = buf.len() as i64;
            // SAFETY: c_config is NUL-terminated; buf is valid for cap bytes.
            let n = unsafe { (self.describe_fn)(c_config.as_ptr(), buf.as_mut_ptr().cast(), cap) };
            if n < 0 {
                let needed = n.checked_neg().unwrap_or(i64::MAX);
                if needed > cap && needed <= MAX_DESCRIPTION_BYTES && attempt == 0 {
                    // The SDK answers -(bytes needed) so the full message can be fetched.
                    buf = vec![0u8; needed as usize];
                    continue;
                }
                let message = c_buf_message(&buf);
                let message = if message.is_empty() {
                    format!("describe returned {n} without a message")
                } else {
                    message
                };
                return Err(PluginError::Config {
                    path: path.clone(),
                    message,
                });
            }
            if n == 0 {
                return Err(invalid(
                    "describe returned 0, expected the number of bytes needed including the NUL"
                        .into(),
                ));
            }
            if n > MAX_DESCRIPTION_BYTES {
                return Err(invalid(format!(
                    "describe says it needs {n} bytes, more than the {MAX_DESCRIPTION_BYTES} accepted"
                )));
            }
            if n > cap {
                buf = vec![0u8; n as usize];
                continue;
            }
            let text = &buf[..n as usize - 1];
            if buf[n as usize - 1] != 0 || text.contains(&0) {
                return Err(invalid(format!(
                    "describe returned {n} but the text is not {} bytes followed by a NUL",
                    n - 1
                )));
            }
            let text = std::str::from_utf8(text)
                .map_err(|e| invalid(format!("describe wrote text that is not UTF-8 ({e})")))?;
            return parse_description(text).map_err(invalid);
        }
        Err(invalid(format!(
            "describe asked for a larger buffer again after being given the {} bytes it asked for",
            buf.len()
        )))
    }

    /// Everything `krigopt plugin info` shows, as one JSON document: `path`, `abi`
    /// ("1.0"), `flags` (names), `name`, `version`, `description` and `problem` (the
    /// description JSON for `config`, as the plugin wrote it).
    pub fn info_document(&self, config: &str) -> Result<Value, PluginError> {
        let described = self.describe(config)?;
        let i = &self.info;
        Ok(serde_json::json!({
            "path": i.path.display().to_string(),
            "abi": format!("{}.{}", i.abi_major, i.abi_minor),
            "flags": i.flag_names(),
            "name": i.name,
            "version": i.version,
            "description": i.description,
            "problem": described.json,
        }))
    }

    /// A factory of evaluator instances for `config`. Describes the problem and creates a first
    /// instance right away, so config errors surface here with the plugin's message.
    pub fn factory(&'static self, config: &str) -> Result<PluginFactory, PluginError> {
        let described = self.describe(config)?;
        let c_config = Arc::new(self.config_cstring(config)?);
        let problem = Arc::new(described.problem);
        let factory = PluginFactory {
            lib: self,
            config: c_config,
            json: described.json,
            problem,
            next_seed: AtomicU64::new(0),
            spare: Mutex::new(None),
        };
        let first = factory.new_evaluator()?;
        *factory.spare.lock().unwrap_or_else(|p| p.into_inner()) = Some(first);
        Ok(factory)
    }
}

/// The message a plugin wrote into an error buffer: up to the first NUL, lossy UTF-8 (an error
/// message is for humans; a garbled character is better than losing it).
fn c_buf_message(buf: &[u8]) -> String {
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    String::from_utf8_lossy(&buf[..end]).trim().to_owned()
}

/// Parses and checks a description JSON document (docs/plugin-abi.md), returning the message to put
/// after "invalid problem description:" on failure.
pub fn parse_description(text: &str) -> Result<Described, String> {
    let json: Value = serde_json::from_str(text).map_err(|e| {
        let start: String = text.chars().take(60).collect();
        format!("describe returned text that is not JSON ({e}); it starts with {start:?}")
    })?;
    let doc = json
        .as_object()
        .ok_or_else(|| format!("expected a JSON object, found {}", kind(&json)))?;
    for key in doc.keys() {
        if !["inputs", "outputs", "stochastic", "run_defaults", "config"].contains(&key.as_str()) {
            return Err(format!(
                "unknown key `{key}`; known keys: inputs, outputs, stochastic, run_defaults, config"
            ));
        }
    }
    let inputs_v = doc
        .get("inputs")
        .and_then(Value::as_array)
        .ok_or("expected an array `inputs`")?;
    if inputs_v.is_empty() {
        return Err("`inputs` is empty, expected at least one input".into());
    }
    let mut inputs = Vec::with_capacity(inputs_v.len());
    for (i, v) in inputs_v.iter().enumerate() {
        let name = v
            .get("name")
            .and_then(Value::as_str)
            .ok_or_else(|| format!("inputs[{i}]: expected a string `name`"))?;
        let bound = |key: &str| {
            v.get(key)
                .and_then(Value::as_f64)
                .filter(|b| b.is_finite())
                .ok_or_else(|| format!("inputs[{i}] ({name}): expected a finite number `{key}`"))
        };
        let (lower, upper) = (bound("lower")?, bound("upper")?);
        if lower >= upper {
            return Err(format!(
                "inputs[{i}] ({name}): expected lower < upper, found lower = {lower}, upper = {upper}"
            ));
        }
        if inputs.iter().any(|p: &Input| p.name == name) {
            return Err(format!("inputs[{i}]: duplicate input name `{name}`"));
        }
        inputs.push(Input {
            name: name.to_owned(),
            lower,
            upper,
        });
    }
    let outputs_v = doc
        .get("outputs")
        .and_then(Value::as_array)
        .ok_or("expected an array `outputs`")?;
    if outputs_v.is_empty() {
        return Err("`outputs` is empty, expected at least the objective".into());
    }
    let mut outputs = Vec::with_capacity(outputs_v.len());
    for (i, v) in outputs_v.iter().enumerate() {
        let name = v
            .get("name")
            .and_then(Value::as_str)
            .ok_or_else(|| format!("outputs[{i}]: expected an object with a string `name`"))?;
        outputs.push(name.to_owned());
    }
    if inputs.len() > i32::MAX as usize || outputs.len() > i32::MAX as usize {
        return Err("too many inputs or outputs for the ABI's int32 sizes".into());
    }
    let stochastic = match doc.get("stochastic") {
        None => false,
        Some(v) => v
            .as_bool()
            .ok_or_else(|| format!("`stochastic`: expected true or false, found {}", kind(v)))?,
    };
    let run_defaults = match doc.get("run_defaults") {
        None | Some(Value::Null) => RunDefaults::default(),
        Some(v) => {
            let m = v
                .as_object()
                .ok_or_else(|| format!("`run_defaults`: expected an object, found {}", kind(v)))?;
            let get = |key: &str| -> Result<Option<usize>, String> {
                match m.get(key) {
                    None => Ok(None),
                    Some(v) => v
                        .as_u64()
                        .and_then(|n| usize::try_from(n).ok())
                        .map(Some)
                        .ok_or_else(|| {
                            format!(
                                "`run_defaults.{key}`: expected a non-negative integer, found {v}"
                            )
                        }),
                }
            };
            RunDefaults {
                budget: get("budget")?,
                initial: get("initial")?,
                repeats: get("repeats")?,
            }
        }
    };
    let config = doc
        .get("config")
        .cloned()
        .unwrap_or_else(|| Value::Object(Default::default()));
    let problem = Problem {
        inputs,
        outputs,
        stochastic,
        run_defaults,
        config,
    };
    Ok(Described { json, problem })
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

// ---------------------------------------------------------------------------------------------
// Instances
// ---------------------------------------------------------------------------------------------

/// One plugin instance; destroyed on drop. Not `Send` by itself: see [`SendInstance`].
struct RawInstance {
    lib: &'static PluginLibrary,
    ptr: NonNull<KrigoptInstance>,
    n_in: i32,
    n_out: i32,
    err: Vec<u8>,
}

impl RawInstance {
    fn create(
        lib: &'static PluginLibrary,
        config: &CStr,
        seed: u64,
        problem: &Problem,
    ) -> Result<Self, PluginError> {
        let mut err = vec![0u8; ERR_CAP];
        let mut out: *mut KrigoptInstance = std::ptr::null_mut();
        // SAFETY: config NUL-terminated, out and err valid for the call.
        let code = unsafe {
            (lib.create_fn)(
                config.as_ptr(),
                seed,
                &mut out,
                err.as_mut_ptr().cast(),
                ERR_CAP as i64,
            )
        };
        let path = lib.info.path.clone();
        if code != KRIGOPT_OK {
            if !out.is_null() {
                // A plugin that fails and still hands out an instance: destroy it rather than leak.
                // SAFETY: the plugin produced it.
                unsafe { (lib.destroy_fn)(out) };
            }
            let message = c_buf_message(&err);
            return Err(if code == KRIGOPT_BAD_ARGUMENT {
                PluginError::Config { path, message }
            } else {
                PluginError::Create {
                    path,
                    code,
                    message,
                }
            });
        }
        let ptr = NonNull::new(out).ok_or_else(|| PluginError::Create {
            path,
            code,
            message: "create returned KRIGOPT_OK but a NULL instance".into(),
        })?;
        Ok(RawInstance {
            lib,
            ptr,
            // Checked to fit in parse_description.
            n_in: problem.inputs.len() as i32,
            n_out: problem.outputs.len() as i32,
            err,
        })
    }

    /// One `evaluate` call, with the status mapped to [`EvalError`]. `Fatal` means the caller
    /// must drop this instance.
    fn evaluate(&mut self, x: &[f64], seed: u64) -> Result<Vec<f64>, EvalError> {
        if x.len() != self.n_in as usize {
            return Err(EvalError::Failed(format!(
                "plugin {} expects {} inputs, got {}",
                self.lib.info.name,
                self.n_in,
                x.len()
            )));
        }
        let mut y = vec![f64::NAN; self.n_out as usize];
        self.err[0] = 0;
        let _guard = self
            .lib
            .serial
            .as_ref()
            .map(|m| m.lock().unwrap_or_else(|p| p.into_inner()));
        // SAFETY: the instance is live and used by one thread; x has n_in and y n_out elements;
        // err is valid for ERR_CAP bytes.
        let code = unsafe {
            (self.lib.evaluate_fn)(
                self.ptr.as_ptr(),
                x.as_ptr(),
                self.n_in,
                seed,
                y.as_mut_ptr(),
                self.n_out,
                self.err.as_mut_ptr().cast(),
                ERR_CAP as i64,
            )
        };
        drop(_guard);
        if code == KRIGOPT_OK {
            // Non-finite values pass through: whether that fails the trial is the engine's call.
            return Ok(y);
        }
        let msg = c_buf_message(&self.err);
        let msg = if msg.is_empty() {
            format!("no message ({})", status_name(code))
        } else {
            msg
        };
        let name = &self.lib.info.name;
        Err(match code {
            KRIGOPT_EVAL_FAILED => EvalError::Failed(msg),
            KRIGOPT_BAD_ARGUMENT => {
                EvalError::Failed(format!("plugin {name} rejected the arguments: {msg}"))
            }
            KRIGOPT_FATAL => EvalError::Fatal(format!("plugin {name}: {msg}")),
            other => EvalError::Fatal(format!(
                "plugin {name} returned {}, expected a KRIGOPT_* status: {msg}",
                status_name(other)
            )),
        })
    }
}

impl Drop for RawInstance {
    fn drop(&mut self) {
        // SAFETY: created by this library's create and not used after this.
        unsafe { (self.lib.destroy_fn)(self.ptr.as_ptr()) };
    }
}

/// A [`RawInstance`] of a plugin with `KRIGOPT_FLAG_INSTANCE_SEND`.
struct SendInstance(RawInstance);

// SAFETY: only constructed for plugins that declare INSTANCE_SEND, i.e. allow an instance to
// be moved to another thread; the owning evaluator still uses it from one thread at a time.
unsafe impl Send for SendInstance {}

enum Request {
    Evaluate { x: Vec<f64>, seed: u64 },
}

/// An instance of a plugin without `INSTANCE_SEND`, confined to its own thread.
struct ThreadInstance {
    tx: Option<mpsc::Sender<Request>>,
    rx: mpsc::Receiver<Result<Vec<f64>, EvalError>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl ThreadInstance {
    fn spawn(
        lib: &'static PluginLibrary,
        config: Arc<CString>,
        seed: u64,
        problem: Arc<Problem>,
    ) -> Result<Self, PluginError> {
        let (req_tx, req_rx) = mpsc::channel::<Request>();
        let (rep_tx, rep_rx) = mpsc::channel::<Result<Vec<f64>, EvalError>>();
        let (created_tx, created_rx) = mpsc::channel::<Result<(), PluginError>>();
        let thread = std::thread::Builder::new()
            .name(format!("plugin-{}", lib.info.name))
            .spawn(move || {
                let mut inst = match RawInstance::create(lib, &config, seed, &problem) {
                    Ok(i) => {
                        let _ = created_tx.send(Ok(()));
                        i
                    }
                    Err(e) => {
                        let _ = created_tx.send(Err(e));
                        return;
                    }
                };
                while let Ok(Request::Evaluate { x, seed }) = req_rx.recv() {
                    let r = inst.evaluate(&x, seed);
                    let fatal = matches!(r, Err(EvalError::Fatal(_)));
                    if rep_tx.send(r).is_err() || fatal {
                        break;
                    }
                }
            })
            .map_err(|e| PluginError::Create {
                path: lib.info.path.clone(),
                code: KRIGOPT_FATAL,
                message: format!("cannot start the instance thread: {e}"),
            })?;
        let lost = || PluginError::Create {
            path: lib.info.path.clone(),
            code: KRIGOPT_FATAL,
            message: "the instance thread ended during create".into(),
        };
        created_rx.recv().map_err(|_| lost())??;
        Ok(ThreadInstance {
            tx: Some(req_tx),
            rx: rep_rx,
            thread: Some(thread),
        })
    }

    fn evaluate(&mut self, x: &[f64], seed: u64) -> Result<Vec<f64>, EvalError> {
        let gone = || EvalError::Fatal("the plugin instance thread is gone".into());
        let tx = self.tx.as_ref().ok_or_else(gone)?;
        tx.send(Request::Evaluate {
            x: x.to_vec(),
            seed,
        })
        .map_err(|_| gone())?;
        self.rx.recv().map_err(|_| gone())?
    }
}

impl Drop for ThreadInstance {
    fn drop(&mut self) {
        // Closing the channel ends the loop; the thread destroys the instance, then we join so
        // the instance is gone before the evaluator is.
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

enum Backend {
    Direct(SendInstance),
    Thread(ThreadInstance),
}

impl Backend {
    fn evaluate(&mut self, x: &[f64], seed: u64) -> Result<Vec<f64>, EvalError> {
        match self {
            Backend::Direct(i) => i.0.evaluate(x, seed),
            Backend::Thread(t) => t.evaluate(x, seed),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Factory and evaluator
// ---------------------------------------------------------------------------------------------

/// Builds [`PluginEvaluator`]s for one library and config.
pub struct PluginFactory {
    lib: &'static PluginLibrary,
    config: Arc<CString>,
    json: Value,
    problem: Arc<Problem>,
    /// Seeds passed to `create`: 0, 1, 2, ... in creation order (instances draw evaluation
    /// randomness from evaluate's seed, so this only matters for per-instance set-up).
    next_seed: AtomicU64,
    /// The instance made by [`PluginLibrary::factory`] to check the config, handed out first.
    spare: Mutex<Option<PluginEvaluator>>,
}

impl fmt::Debug for PluginFactory {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("PluginFactory")
            .field("plugin", &self.lib.info)
            .finish_non_exhaustive()
    }
}

impl PluginFactory {
    pub fn library(&self) -> &'static PluginLibrary {
        self.lib
    }

    pub fn info(&self) -> &PluginInfo {
        &self.lib.info
    }

    /// The description JSON as the plugin wrote it (for the run record and `plugin info`).
    pub fn description_json(&self) -> &Value {
        &self.json
    }

    /// A new concrete evaluator (the spare one first).
    pub fn new_evaluator(&self) -> Result<PluginEvaluator, PluginError> {
        if let Some(e) = self.spare.lock().unwrap_or_else(|p| p.into_inner()).take() {
            return Ok(e);
        }
        let mut e = PluginEvaluator {
            lib: self.lib,
            config: Arc::clone(&self.config),
            problem: Arc::clone(&self.problem),
            seed: self.next_seed.fetch_add(1, Ordering::Relaxed),
            backend: None,
            recreations: 0,
        };
        e.backend = Some(e.make_backend()?);
        Ok(e)
    }
}

impl EvaluatorFactory for PluginFactory {
    fn problem(&self) -> &Problem {
        &self.problem
    }

    fn create(&self) -> Result<Box<dyn Evaluator>, EvalError> {
        self.new_evaluator()
            .map(|e| Box::new(e) as Box<dyn Evaluator>)
            .map_err(|e| EvalError::Fatal(e.to_string()))
    }

    fn max_parallel(&self) -> usize {
        if self.lib.info.parallel() {
            usize::MAX
        } else {
            1
        }
    }
}

/// One plugin instance behind the [`Evaluator`] trait. After a `KRIGOPT_FATAL` (a caught panic
/// or exception in the plugin) it destroys the instance and creates a new one on the next call,
/// so the caller sees [`EvalError::Fatal`] once and can keep evaluating.
pub struct PluginEvaluator {
    lib: &'static PluginLibrary,
    config: Arc<CString>,
    problem: Arc<Problem>,
    seed: u64,
    backend: Option<Backend>,
    recreations: u64,
}

impl PluginEvaluator {
    fn make_backend(&self) -> Result<Backend, PluginError> {
        if self.lib.info.instance_send() {
            let raw = RawInstance::create(self.lib, &self.config, self.seed, &self.problem)?;
            Ok(Backend::Direct(SendInstance(raw)))
        } else {
            let t = ThreadInstance::spawn(
                self.lib,
                Arc::clone(&self.config),
                self.seed,
                Arc::clone(&self.problem),
            )?;
            Ok(Backend::Thread(t))
        }
    }

    /// How many times the instance was recreated after a fatal error.
    pub fn recreations(&self) -> u64 {
        self.recreations
    }
}

impl Evaluator for PluginEvaluator {
    fn problem(&self) -> &Problem {
        &self.problem
    }

    fn evaluate(&mut self, x: &[f64], seed: u64) -> Result<Vec<f64>, EvalError> {
        if self.backend.is_none() {
            let b = self.make_backend().map_err(|e| {
                EvalError::Fatal(format!(
                    "cannot recreate the instance after a fatal error: {e}"
                ))
            })?;
            self.recreations += 1;
            self.backend = Some(b);
        }
        let backend = self
            .backend
            .as_mut()
            .ok_or_else(|| EvalError::Fatal("no instance".into()))?;
        let r = backend.evaluate(x, seed);
        if matches!(r, Err(EvalError::Fatal(_))) {
            // Destroy now (the plugin said the instance is unusable); recreate lazily so the
            // cost falls on the next call and a failing create is reported there.
            self.backend = None;
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn description_parsing_checks_everything() {
        let ok = r#"{"inputs":[{"name":"a","lower":0,"upper":1}],"outputs":[{"name":"J"},{"name":"ise"}],
                    "stochastic":true,"run_defaults":{"budget":150,"initial":50,"repeats":10},"config":{"k":1}}"#;
        let d = parse_description(ok).unwrap();
        assert_eq!(d.problem.outputs, vec!["J", "ise"]);
        assert!(d.problem.stochastic);
        assert_eq!(d.problem.run_defaults.repeats, Some(10));
        for (text, needle) in [
            ("nope", "not JSON"),
            ("[]", "expected a JSON object"),
            (
                r#"{"inputs":[],"outputs":[{"name":"y"}]}"#,
                "`inputs` is empty",
            ),
            (
                r#"{"inputs":[{"name":"a","lower":1,"upper":0}],"outputs":[{"name":"y"}]}"#,
                "lower < upper",
            ),
            (
                r#"{"inputs":[{"name":"a","lower":0}],"outputs":[{"name":"y"}]}"#,
                "`upper`",
            ),
            (
                r#"{"inputs":[{"name":"a","lower":0,"upper":1}],"outputs":[]}"#,
                "`outputs` is empty",
            ),
            (
                r#"{"inputs":[{"name":"a","lower":0,"upper":1}],"outputs":[{"name":"y"}],"extra":1}"#,
                "unknown key `extra`",
            ),
        ] {
            let e = parse_description(text).unwrap_err();
            assert!(e.contains(needle), "{text}: {e}");
        }
    }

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
