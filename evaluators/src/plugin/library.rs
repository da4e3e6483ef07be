//! Loading and negotiation: dlopen, the entry point, the version and size checks, the table's
//! strings and function pointers; one [`PluginLibrary`] per file (and host minor) for the life
//! of the process.
//!
//! Negotiation (docs/plugin-abi.md): the host offers its minor (1, or what [`LoadOptions`] asks
//! for); the negotiated minor is the smaller of that and the table's `abi_minor`. The host copies
//! the table only up to the last field that both the negotiated minor and the plugin's
//! `struct_size` cover, so it never reads an appended field a plugin did not promise (nor into
//! the middle of one); an appended entry that is NULL is simply not offered.

use super::discovery::{absolute, resolve};
use super::error::{status_name, PluginError};
use super::info::PluginInfo;
use krigopt_plugin::ffi::*;
use libloading::Library;
use std::collections::HashMap;
use std::ffi::{c_char, CStr, CString};
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

/// A loaded, negotiated plugin library. Lives for the rest of the process (`&'static`).
pub struct PluginLibrary {
    pub(super) info: PluginInfo,
    pub(super) describe_fn: DescribeFn,
    pub(super) create_fn: CreateFn,
    pub(super) destroy_fn: DestroyFn,
    pub(super) evaluate_fn: EvaluateFn,
    /// ABI 1.1 entries, when negotiated and offered.
    pub(super) evaluate_batch_fn: Option<EvaluateBatchFn>,
    pub(super) trace_fn: Option<TraceFn>,
    /// Held around each evaluation when the plugin does not allow parallel instances.
    pub(super) serial: Option<Mutex<()>>,
    /// Keeps the code mapped; never dropped (see the module docs).
    pub(super) _library: &'static Library,
}

impl fmt::Debug for PluginLibrary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("PluginLibrary")
            .field("info", &self.info)
            .finish_non_exhaustive()
    }
}

/// How to load a plugin: the ABI minor the host offers. The default is this host's own (1.1);
/// `abi_minor: 0` makes the host behave as a 1.0 host (no batch entry, no traces), to compare
/// the two paths or to check that a plugin still answers a 1.0 host.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LoadOptions {
    pub abi_minor: u32,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            abi_minor: KRIGOPT_ABI_MINOR,
        }
    }
}

type Registry = Mutex<HashMap<(PathBuf, u32), &'static PluginLibrary>>;

fn registry() -> &'static Registry {
    static REGISTRY: OnceLock<Registry> = OnceLock::new();
    REGISTRY.get_or_init(Default::default)
}

/// The environment variable that sets the ABI minor a host offers to the plugins it opens by
/// `--plugin NAME|PATH` ([`open`]): `0` loads every plugin as ABI 1.0 (no `evaluate_batch`, no
/// traces), to compare the two paths end to end or to check a plugin against a 1.0 host; `1` (or
/// unset) is this host's own minor.
pub const ABI_MINOR_ENV: &str = "KRIGOPT_PLUGIN_ABI_MINOR";

impl LoadOptions {
    /// The options [`open`] uses: [`ABI_MINOR_ENV`] if set, else the default. A value other
    /// than a minor this host speaks is an error naming the variable.
    pub fn from_env() -> Result<LoadOptions, PluginError> {
        let Some(v) = std::env::var_os(ABI_MINOR_ENV) else {
            return Ok(LoadOptions::default());
        };
        let text = v.to_string_lossy();
        match text.trim().parse::<u32>() {
            Ok(m) if m <= KRIGOPT_ABI_MINOR => Ok(LoadOptions { abi_minor: m }),
            _ => Err(PluginError::HostSetting {
                what: format!(
                    "{ABI_MINOR_ENV}={text:?}: expected a plugin ABI minor this host speaks \
                     (0 to {KRIGOPT_ABI_MINOR})"
                ),
            }),
        }
    }
}

/// Resolves `spec` (NAME or PATH) and loads it with the host's options ([`LoadOptions::from_env`]):
/// [`resolve`] then [`load_with`].
pub fn open(spec: &str) -> Result<&'static PluginLibrary, PluginError> {
    let opts = LoadOptions::from_env()?;
    load_with(&resolve(spec)?, opts)
}
/// Loads and negotiates the plugin file at `path`; loading the same file again returns the
/// same library. The path is made absolute first.
pub fn load(path: &Path) -> Result<&'static PluginLibrary, PluginError> {
    load_with(path, LoadOptions::default())
}

/// [`load`] with a host minor of choice (a minor above this host's is lowered to it). The same
/// file loaded with two minors is two negotiated libraries over one mapping of the code.
pub fn load_with(path: &Path, opts: LoadOptions) -> Result<&'static PluginLibrary, PluginError> {
    let minor = opts.abi_minor.min(KRIGOPT_ABI_MINOR);
    let path = absolute(path);
    if path.exists() && !path.is_file() {
        return Err(PluginError::NotAFile { path });
    }
    if !path.is_file() {
        return Err(PluginError::NoSuchFile { path });
    }
    // Holding the lock while loading also serialises dlopen + negotiation of one file.
    let mut reg = registry().lock().unwrap_or_else(|p| p.into_inner());
    if let Some(lib) = reg.get(&(path.clone(), minor)) {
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
    let lib: &'static PluginLibrary = Box::leak(Box::new(negotiate(&path, library, minor)?));
    reg.insert((path, minor), lib);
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

fn negotiate(
    path: &Path,
    library: &'static Library,
    host_minor: u32,
) -> Result<PluginLibrary, PluginError> {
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
    let host = KrigoptHost::with_minor(host_minor);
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
            format!("a plugin accepting ABI {KRIGOPT_ABI_MAJOR}.{host_minor}"),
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
    // Before reading anything else: the first three fields exist in every version of the table.
    // SAFETY: non-NULL and aligned; every table starts with these three u32 fields.
    let (struct_size, abi_major, table_minor) = unsafe {
        let head = table.cast::<u32>();
        (head.read(), head.add(1).read(), head.add(2).read())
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
    // A plugin must answer a minor <= the host's; one claiming more still carries every field
    // of the host's minor (minors only append), so the host uses it at its own minor rather
    // than refusing it.
    let abi_minor = table_minor.min(host_minor);
    let copy = KrigoptPluginV1::FIELD_ENDS
        .iter()
        .filter(|&&(minor, end)| minor <= abi_minor && end <= struct_size as usize)
        .map(|&(_, end)| end)
        .max()
        .unwrap_or(KRIGOPT_PLUGIN_V1_0_SIZE);
    // SAFETY: all-zero is a valid KrigoptPluginV1 (integers, NULL pointers, `None` function
    // pointers); the plugin's table is valid for `struct_size >= copy` bytes and `copy` ends on
    // a field boundary, so the copy yields whole fields and leaves the rest `None`.
    let t: KrigoptPluginV1 = unsafe {
        let mut t = std::mem::MaybeUninit::<KrigoptPluginV1>::zeroed();
        std::ptr::copy_nonoverlapping(table.cast::<u8>(), t.as_mut_ptr().cast::<u8>(), copy);
        t.assume_init()
    };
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
        batch: t.evaluate_batch.is_some(),
        trace: t.trace.is_some(),
    };
    let serial = (t.flags & KRIGOPT_FLAG_INSTANCES_PARALLEL == 0).then(|| Mutex::new(()));
    Ok(PluginLibrary {
        info,
        describe_fn,
        create_fn,
        destroy_fn,
        evaluate_fn,
        evaluate_batch_fn: t.evaluate_batch,
        trace_fn: t.trace,
        serial,
        _library: library,
    })
}

impl PluginLibrary {
    pub fn info(&self) -> &PluginInfo {
        &self.info
    }

    pub fn path(&self) -> &Path {
        &self.info.path
    }

    pub(super) fn config_cstring(&self, config: &str) -> Result<CString, PluginError> {
        CString::new(config).map_err(|_| PluginError::Config {
            path: self.info.path.clone(),
            message: "the config text contains a NUL byte".into(),
        })
    }
}
