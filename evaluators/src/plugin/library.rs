//! Loading and negotiation: dlopen, the entry point, the version and size checks, the table's
//! strings and function pointers; one [`PluginLibrary`] per file for the life of the process.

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

fn registry() -> &'static Mutex<HashMap<PathBuf, &'static PluginLibrary>> {
    static REGISTRY: OnceLock<Mutex<HashMap<PathBuf, &'static PluginLibrary>>> = OnceLock::new();
    REGISTRY.get_or_init(Default::default)
}

/// Resolves `spec` (NAME or PATH) and loads it: [`resolve`] then [`load`].
pub fn open(spec: &str) -> Result<&'static PluginLibrary, PluginError> {
    load(&resolve(spec)?)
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
