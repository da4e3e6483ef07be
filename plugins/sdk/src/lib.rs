//! Write krigopt evaluator plugins in Rust, safely.
//!
//! A krigopt plugin is a shared library exporting the C ABI of `plugins/include/krigopt_plugin.h`
//! (normative text: `docs/plugin-abi.md`). This crate is that ABI's Rust side:
//!
//! - [`ffi`]: the `#[repr(C)]` mirror of every struct and constant of the header (checked against
//!   the header by `tests/layout.rs`). Hosts use it too.
//! - [`Plugin`]: a safe trait with three functions — describe a problem, create an instance,
//!   evaluate a point — and the static metadata.
//! - [`export_plugin!`]: generates the one exported symbol, `krigopt_plugin_entry_v1`, and the
//!   `extern "C"` shims around your trait impl. The shims do everything the ABI demands of a
//!   plugin so you do not have to: NULL checks, `n_in`/`n_out` checks against your
//!   [`Description`], the `describe` size protocol, error text truncated on a UTF-8 boundary and
//!   always NUL-terminated, and `catch_unwind` around every call (a panic becomes
//!   `KRIGOPT_FATAL` with the panic message; the instance is then refused until the host
//!   recreates it).
//! - [`config`]: helpers to parse the config text and reject unknown keys the way docs/plugin-abi.md
//!   asks (naming the key and listing the known ones).
//!
//! # A complete minimal plugin
//!
//! `Cargo.toml`:
//!
//! ```toml
//! [lib]
//! crate-type = ["cdylib", "rlib"]   # cdylib: the plugin; rlib: lets tests call it directly
//!
//! [dependencies]
//! krigopt-plugin = { path = "../sdk" }
//! serde_json = "1"
//! ```
//!
//! `src/lib.rs`:
//!
//! ```
//! use krigopt_plugin::{config, export_plugin, Description, EvalFailure, Input, Plugin};
//! use std::ffi::CStr;
//!
//! /// A shifted sphere in `dim` dimensions: y = Σ (x_i − shift)².
//! pub struct Sphere {
//!     shift: f64,
//! }
//!
//! /// Parses `{"dim": 3, "shift": 0.5}` ("" or "{}" → defaults), rejecting unknown keys.
//! fn parse(text: &str) -> Result<(usize, f64), String> {
//!     let cfg = config::parse_object(text)?;
//!     config::reject_unknown(&cfg, &["dim", "shift"])?;
//!     let dim = config::get_usize(&cfg, "dim")?.unwrap_or(3);
//!     let shift = config::get_f64(&cfg, "shift")?.unwrap_or(0.0);
//!     Ok((dim, shift))
//! }
//!
//! impl Plugin for Sphere {
//!     const NAME: &'static CStr = c"sphere";
//!     const VERSION: &'static CStr = krigopt_plugin::pkg_version!();
//!     const DESCRIPTION: &'static CStr = c"shifted sphere, a minimal example";
//!     // FLAGS defaults to INSTANCE_SEND | INSTANCES_PARALLEL (sound for safe Rust: see the
//!     // trait docs); add KRIGOPT_FLAG_STOCHASTIC if outputs depend on the seed.
//!
//!     fn describe(config: &str) -> Result<Description, String> {
//!         let (dim, shift) = parse(config)?;
//!         let inputs = (0..dim).map(|i| Input::new(format!("x{}", i + 1), -5.0, 5.0)).collect();
//!         Ok(Description::new(inputs, vec!["y".into()])
//!             .with_config(serde_json::json!({"dim": dim, "shift": shift})))
//!     }
//!
//!     fn create(config: &str, _seed: u64) -> Result<Self, String> {
//!         let (_, shift) = parse(config)?;
//!         Ok(Sphere { shift })
//!     }
//!
//!     // x and y have exactly the lengths of the description (the shim checked them);
//!     // y is pre-filled with NaN.
//!     fn evaluate(&mut self, x: &[f64], _seed: u64, y: &mut [f64]) -> Result<(), EvalFailure> {
//!         if x.iter().any(|v| !v.is_finite()) {
//!             return Err(EvalFailure::Failed("non-finite input".into()));
//!         }
//!         y[0] = x.iter().map(|v| (v - self.shift).powi(2)).sum();
//!         Ok(())
//!     }
//! }
//!
//! // Exactly once per cdylib: emits `krigopt_plugin_entry_v1`.
//! export_plugin!(Sphere);
//! # fn main() {}
//! ```
//!
//! Build it with `cargo build --release`; the host loads `target/release/libNAME.so` by path,
//! or by name when the file is called `libkrigopt_NAME.so` / `libNAME.so` and lies in a
//! directory of `KRIGOPT_PLUGIN_PATH`, next to the `krigopt` executable, or in
//! `../lib/krigopt` relative to it. `krigopt plugin info PATH` shows what the host sees.
//!
//! # Rules your implementation must follow
//!
//! - **Seeds.** Draw every random number of an evaluation from the `seed` argument of
//!   [`Plugin::evaluate`] (e.g. seed a `ChaCha8Rng` from it), never from state carried between
//!   calls, so the same `(x, seed)` gives the same `y` in any call order and on any worker.
//!   The `seed` of [`Plugin::create`] is for one-off randomness of the instance itself.
//! - **Failures.** Return [`EvalFailure::Failed`] when the model has no value at `x`
//!   (divergence, ...): the trial is failed and the instance keeps being used. Return
//!   [`EvalFailure::Fatal`] (or panic) only when the instance itself is broken; the host then
//!   destroys it and creates a new one. Writing NaN into `y` and returning `Ok` is also allowed:
//!   the engine treats a non-finite objective as a failed trial.
//! - **Config.** `""` and `"{}"` mean defaults. Reject unknown keys with [`config::reject_unknown`].
//!   Put the effective configuration (defaults filled in) into [`Description::config`]: it is
//!   written to the run's record.
//! - **Describe is a pure function of the config.** The shim calls it on every `describe` and
//!   `create` to learn `n_in`/`n_out`, so keep it cheap and deterministic.
//! - **Never link two plugin rlibs into one binary.** `export_plugin!` defines the unmangled
//!   symbol `krigopt_plugin_entry_v1` in your crate, and it is there in the rlib too (one rustc
//!   run makes both crate types). A binary that depends on two plugin crates' rlibs fails to
//!   link with "duplicate symbol: krigopt_plugin_entry_v1". Depend on a plugin's rlib only from
//!   tests and benches (a dev-dependency, one plugin per test binary); code that needs a
//!   plugin's model elsewhere should load the cdylib, or put the model in a plain library crate
//!   that the plugin only exports (as `krigopt-functions` is for the `testfns` plugin). No
//!   library crate of the engine or the evaluators may depend on a plugin crate (docs/design.md,
//!   "Dependency rules"; a test in `tests/` checks it with `cargo metadata`).
//! - **Do not build the plugin with `panic = "abort"`.** The shims catch unwinding panics; an
//!   aborting panic cannot be caught and takes the whole optimisation run down with it.
//!
//! # Testing a plugin
//!
//! Keep `rlib` in the crate types and test the trait impl directly (`MyPlugin::describe(..)`,
//! `MyPlugin::create(..)` then `evaluate`): that covers the model without any FFI. To test the
//! exported library as the engine sees it, load the cdylib with
//! `krigopt_evaluators::plugin::load(path)` in an integration test; during `cargo test` the
//! cdylib is only in `target/<profile>/deps`, so build it with
//! `cargo build -p <crate> --lib --message-format=json` and take the path of the artifact whose
//! kinds include `cdylib` (see `evaluators/tests/common/mod.rs`). From the shell,
//! `krigopt plugin info ./libkrigopt_NAME.so` prints the negotiated ABI, flags and description.
//!
//! # What the shims do at the boundary
//!
//! | C call      | checks, in order                                    | maps to                        |
//! |-------------|-----------------------------------------------------|--------------------------------|
//! | entry       | NULL host/out; `abi_major == 1`                     | `BAD_ARGUMENT`, `INCOMPATIBLE` |
//! | `describe`  | NULL / non-UTF-8 config; `Err(msg)`; panic          | `-(bytes for msg incl. NUL)`   |
//! | `create`    | NULL out/config; describe `Err`; create `Err`; panic| `BAD_ARGUMENT`; panic `FATAL`  |
//! | `evaluate`  | NULLs; poisoned; `n_in`/`n_out` ≠ description       | `BAD_ARGUMENT` / `FATAL`       |
//! |             | `Failed` / `Fatal` / panic                          | `EVAL_FAILED` / `FATAL`        |
//! | `destroy`   | NULL is a no-op; a panicking `Drop` is swallowed    | —                              |
//!
//! A negative `describe` answer is minus the bytes the whole message needs, so a host can
//! retry with a buffer large enough to read it in full.

use std::any::Any;
use std::ffi::CStr;

pub mod config;
pub mod ffi;

pub use ffi::{
    KRIGOPT_ABI_MAJOR, KRIGOPT_ABI_MINOR, KRIGOPT_BAD_ARGUMENT, KRIGOPT_EVAL_FAILED, KRIGOPT_FATAL,
    KRIGOPT_FLAG_INSTANCES_PARALLEL, KRIGOPT_FLAG_INSTANCE_SEND, KRIGOPT_FLAG_STOCHASTIC,
    KRIGOPT_INCOMPATIBLE, KRIGOPT_OK,
};

/// Why [`Plugin::evaluate`] produced no value.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum EvalFailure {
    /// The model has no value at this x; becomes `KRIGOPT_EVAL_FAILED`. The instance stays in use.
    Failed(String),
    /// The instance is unusable; becomes `KRIGOPT_FATAL`. The host destroys and recreates it
    /// (the shim refuses further calls on this instance meanwhile).
    Fatal(String),
}

impl EvalFailure {
    /// The message, whichever the kind.
    pub fn message(&self) -> &str {
        match self {
            EvalFailure::Failed(m) | EvalFailure::Fatal(m) => m,
        }
    }
}

/// `?` on a `Result<_, String>` inside `evaluate` gives a [`EvalFailure::Failed`].
impl From<String> for EvalFailure {
    fn from(message: String) -> Self {
        EvalFailure::Failed(message)
    }
}

impl From<&str> for EvalFailure {
    fn from(message: &str) -> Self {
        EvalFailure::Failed(message.to_owned())
    }
}

impl std::fmt::Display for EvalFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EvalFailure::Failed(m) => write!(f, "evaluation failed: {m}"),
            EvalFailure::Fatal(m) => write!(f, "fatal: {m}"),
        }
    }
}

impl std::error::Error for EvalFailure {}

/// One bounded, named input (user units).
#[derive(Clone, Debug, PartialEq)]
pub struct Input {
    pub name: String,
    pub lower: f64,
    pub upper: f64,
}

impl Input {
    pub fn new(name: impl Into<String>, lower: f64, upper: f64) -> Self {
        Input {
            name: name.into(),
            lower,
            upper,
        }
    }
}

/// The `run_defaults` object of the description: settings the plugin's author recommends when
/// the user gives none. Every field is optional.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RunDefaults {
    pub budget: Option<u64>,
    pub initial: Option<u64>,
    pub repeats: Option<u64>,
}

/// The problem description of docs/plugin-abi.md, typed so authors never hand-write its JSON.
///
/// `inputs.len()` is `n_in` and `outputs.len()` is `n_out`; the shim checks every `evaluate`
/// call against them. `outputs[0]` is the objective (minimised), the rest are observations.
#[derive(Clone, Debug, PartialEq)]
pub struct Description {
    pub inputs: Vec<Input>,
    /// Output names; the first is the objective.
    pub outputs: Vec<String>,
    pub stochastic: bool,
    pub run_defaults: Option<RunDefaults>,
    /// The effective configuration, defaults filled in (a JSON object).
    pub config: serde_json::Value,
}

impl Description {
    /// A deterministic description with an empty effective config and no run defaults.
    pub fn new(inputs: Vec<Input>, outputs: Vec<String>) -> Self {
        Description {
            inputs,
            outputs,
            stochastic: false,
            run_defaults: None,
            config: serde_json::Value::Object(Default::default()),
        }
    }

    pub fn with_config(mut self, config: serde_json::Value) -> Self {
        self.config = config;
        self
    }

    pub fn with_stochastic(mut self, stochastic: bool) -> Self {
        self.stochastic = stochastic;
        self
    }

    pub fn with_run_defaults(mut self, run_defaults: RunDefaults) -> Self {
        self.run_defaults = Some(run_defaults);
        self
    }

    /// The JSON value of docs/plugin-abi.md ("The problem description JSON").
    pub fn to_value(&self) -> serde_json::Value {
        use serde_json::{json, Map, Value};
        let inputs: Vec<Value> = self
            .inputs
            .iter()
            .map(|i| json!({"name": i.name, "lower": i.lower, "upper": i.upper}))
            .collect();
        let outputs: Vec<Value> = self.outputs.iter().map(|o| json!({"name": o})).collect();
        let mut doc = Map::new();
        doc.insert("inputs".into(), Value::Array(inputs));
        doc.insert("outputs".into(), Value::Array(outputs));
        doc.insert("stochastic".into(), Value::Bool(self.stochastic));
        if let Some(rd) = &self.run_defaults {
            let mut m = Map::new();
            for (key, v) in [
                ("budget", rd.budget),
                ("initial", rd.initial),
                ("repeats", rd.repeats),
            ] {
                if let Some(v) = v {
                    m.insert(key.into(), Value::from(v));
                }
            }
            doc.insert("run_defaults".into(), Value::Object(m));
        }
        doc.insert("config".into(), self.config.clone());
        Value::Object(doc)
    }

    /// The JSON text written by `describe`.
    pub fn to_json(&self) -> String {
        self.to_value().to_string()
    }
}

/// A krigopt evaluator plugin, implemented safely; [`export_plugin!`] turns it into the C ABI.
///
/// `Send` is required so that `KRIGOPT_FLAG_INSTANCE_SEND` is always sound. The default
/// [`FLAGS`](Plugin::FLAGS) also allow parallel instances: safe Rust cannot share mutable state
/// between instances without synchronisation, so distinct instances may run concurrently unless
/// your plugin uses `unsafe` global state or a non-reentrant C library — then set `FLAGS = 0`
/// (or just `INSTANCE_SEND`) and the host evaluates one instance at a time.
pub trait Plugin: Sized + Send + 'static {
    /// Short name, e.g. `c"microgrid"`; the library file is conventionally `libkrigopt_NAME.so`.
    const NAME: &'static CStr;
    /// Version string; [`pkg_version!`] gives the crate's version.
    const VERSION: &'static CStr;
    /// One line for `krigopt plugin list`.
    const DESCRIPTION: &'static CStr;
    /// `KRIGOPT_FLAG_*` bits.
    const FLAGS: u32 = KRIGOPT_FLAG_INSTANCE_SEND | KRIGOPT_FLAG_INSTANCES_PARALLEL;

    /// The problem for `config` (JSON object text, "" → defaults), or a message saying what is
    /// wrong with the config.
    fn describe(config: &str) -> Result<Description, String>;

    /// A new instance for `config`; `seed` is for randomness of the instance itself, if any.
    fn create(config: &str, seed: u64) -> Result<Self, String>;

    /// Evaluates `x` (`n_in` values, user units) into `y` (`n_out` values, pre-filled with NaN;
    /// `y[0]` is the objective). Every random number must come from `seed`.
    fn evaluate(&mut self, x: &[f64], seed: u64, y: &mut [f64]) -> Result<(), EvalFailure>;
}

/// `&'static CStr` of the calling crate's `CARGO_PKG_VERSION`, for [`Plugin::VERSION`].
#[macro_export]
macro_rules! pkg_version {
    () => {
        match ::core::ffi::CStr::from_bytes_with_nul(
            ::core::concat!(::core::env!("CARGO_PKG_VERSION"), "\0").as_bytes(),
        ) {
            ::core::result::Result::Ok(s) => s,
            ::core::result::Result::Err(_) => ::core::panic!("CARGO_PKG_VERSION contains a NUL"),
        }
    };
}

/// Exports a [`Plugin`] implementation as a krigopt plugin: defines the symbol
/// `krigopt_plugin_entry_v1` and a static function table of panic-safe shims.
///
/// Use it exactly once per cdylib, at module level: `export_plugin!(MyPlugin);`.
#[macro_export]
macro_rules! export_plugin {
    ($plugin:ty) => {
        #[doc(hidden)]
        static __KRIGOPT_PLUGIN_TABLE: $crate::__private::Table =
            $crate::__private::Table::new::<$plugin>();

        /// The krigopt plugin entry point (docs/plugin-abi.md), generated by `export_plugin!`.
        ///
        /// # Safety
        /// `host` and `out` must be NULL or valid pointers, as the ABI says.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn krigopt_plugin_entry_v1(
            host: *const $crate::ffi::KrigoptHost,
            out: *mut *const $crate::ffi::KrigoptPluginV1,
        ) -> i32 {
            // SAFETY: forwarded from the caller's contract.
            unsafe { $crate::__private::entry(&__KRIGOPT_PLUGIN_TABLE, host, out) }
        }
    };
}

/// The panic message of a caught panic payload.
fn panic_message(payload: &(dyn Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_owned()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "panic with a non-string payload".to_owned()
    }
}

/// Copies `msg` into the C buffer `buf` of `cap` bytes: truncated on a UTF-8 character
/// boundary to at most `cap - 1` bytes, always NUL-terminated. Does nothing when `buf` is NULL
/// or `cap <= 0`. Returns the number of bytes needed for the whole message including the NUL.
///
/// # Safety
/// `buf` must be NULL or valid for writes of `cap` bytes.
pub unsafe fn write_c_str(buf: *mut std::ffi::c_char, cap: i64, msg: &str) -> i64 {
    let needed = msg.len() as i64 + 1;
    if buf.is_null() || cap <= 0 {
        return needed;
    }
    let room = usize::try_from(cap - 1).unwrap_or(usize::MAX);
    let mut n = msg.len().min(room);
    while !msg.is_char_boundary(n) {
        n -= 1;
    }
    // SAFETY: n + 1 <= cap bytes, which the caller guarantees are writable; the source is a
    // distinct Rust string, so the ranges do not overlap.
    unsafe {
        std::ptr::copy_nonoverlapping(msg.as_ptr(), buf.cast::<u8>(), n);
        *buf.add(n) = 0;
    }
    needed
}

#[doc(hidden)]
pub mod __private {
    //! The `extern "C"` shims behind [`export_plugin!`](crate::export_plugin). Not a stable API.

    use super::{panic_message, write_c_str, EvalFailure, Plugin};
    use crate::ffi::*;
    use std::ffi::{c_char, CStr};
    use std::panic::{catch_unwind, AssertUnwindSafe};

    /// The static table; a wrapper because raw pointers are not `Sync`.
    #[repr(transparent)]
    pub struct Table(pub KrigoptPluginV1);

    // SAFETY: the table is immutable and its pointers point to immutable `'static` strings and
    // to functions, so sharing it between threads is sound.
    unsafe impl Sync for Table {}

    impl Table {
        pub const fn new<P: Plugin>() -> Self {
            Table(KrigoptPluginV1 {
                struct_size: KRIGOPT_PLUGIN_V1_0_SIZE as u32,
                abi_major: KRIGOPT_ABI_MAJOR,
                abi_minor: KRIGOPT_ABI_MINOR,
                flags: P::FLAGS,
                name: P::NAME.as_ptr(),
                version: P::VERSION.as_ptr(),
                description: P::DESCRIPTION.as_ptr(),
                describe: Some(describe::<P>),
                create: Some(create::<P>),
                destroy: Some(destroy::<P>),
                evaluate: Some(evaluate::<P>),
            })
        }
    }

    /// What an instance pointer really points to.
    struct Instance<P> {
        plugin: P,
        n_in: usize,
        n_out: usize,
        /// Set when a call panicked or returned Fatal: the plugin's state may be inconsistent,
        /// so every later call is refused with KRIGOPT_FATAL until the host recreates it.
        poisoned: Option<String>,
    }

    /// # Safety
    /// `host`, `out`: NULL or valid.
    pub unsafe fn entry(
        table: &'static Table,
        host: *const KrigoptHost,
        out: *mut *const KrigoptPluginV1,
    ) -> i32 {
        // Nothing here can panic, but a guard costs nothing and keeps the promise obvious.
        catch_unwind(|| {
            if host.is_null() || out.is_null() {
                return KRIGOPT_BAD_ARGUMENT;
            }
            // SAFETY: checked non-NULL; the caller guarantees validity. Read the first two
            // fields only: they exist in every version of the host struct.
            let (size, major) = unsafe { ((*host).struct_size, (*host).abi_major) };
            if major != KRIGOPT_ABI_MAJOR || (size as usize) < 2 * std::mem::size_of::<u32>() {
                return KRIGOPT_INCOMPATIBLE;
            }
            // SAFETY: `out` checked non-NULL.
            unsafe { *out = &table.0 };
            KRIGOPT_OK
        })
        .unwrap_or(KRIGOPT_FATAL)
    }

    /// Borrows a C string argument as UTF-8, or says why it cannot.
    ///
    /// # Safety
    /// `s` must be NULL or a valid NUL-terminated string.
    unsafe fn arg_str<'a>(s: *const c_char, what: &str) -> Result<&'a str, String> {
        if s.is_null() {
            return Err(format!("{what} is NULL"));
        }
        // SAFETY: non-NULL and NUL-terminated per the caller.
        unsafe { CStr::from_ptr(s) }
            .to_str()
            .map_err(|e| format!("{what} is not valid UTF-8: {e}"))
    }

    /// Negative "bytes needed" for an error message: `-(len + 1)`, never 0.
    fn negative(needed: i64) -> i64 {
        -needed.max(1)
    }

    /// # Safety
    /// ABI contract of `describe`.
    pub unsafe extern "C" fn describe<P: Plugin>(
        config: *const c_char,
        buf: *mut c_char,
        cap: i64,
    ) -> i64 {
        let result = catch_unwind(AssertUnwindSafe(|| {
            // SAFETY: ABI contract.
            let config = unsafe { arg_str(config, "config") }?;
            P::describe(config).map(|d| d.to_json())
        }));
        let result = match result {
            Ok(r) => r,
            Err(payload) => Err(format!("panic in describe: {}", panic_message(&*payload))),
        };
        match result {
            Ok(json) => {
                let needed = json.len() as i64 + 1;
                if cap >= needed {
                    // SAFETY: buf valid for cap bytes per the ABI.
                    unsafe { write_c_str(buf, cap, &json) }
                } else {
                    needed
                }
            }
            // SAFETY: buf valid for cap bytes per the ABI.
            Err(msg) => negative(unsafe { write_c_str(buf, cap, &msg) }),
        }
    }

    /// # Safety
    /// ABI contract of `create`.
    pub unsafe extern "C" fn create<P: Plugin>(
        config: *const c_char,
        seed: u64,
        out: *mut *mut KrigoptInstance,
        err: *mut c_char,
        err_cap: i64,
    ) -> i32 {
        let result = catch_unwind(AssertUnwindSafe(|| {
            if out.is_null() {
                return Err((KRIGOPT_BAD_ARGUMENT, "out is NULL".to_owned()));
            }
            // SAFETY: checked non-NULL; make sure the host never sees a stale pointer.
            unsafe { *out = std::ptr::null_mut() };
            // SAFETY: ABI contract.
            let config =
                unsafe { arg_str(config, "config") }.map_err(|e| (KRIGOPT_BAD_ARGUMENT, e))?;
            let desc = P::describe(config).map_err(|e| (KRIGOPT_BAD_ARGUMENT, e))?;
            let plugin = P::create(config, seed).map_err(|e| (KRIGOPT_BAD_ARGUMENT, e))?;
            let instance = Box::new(Instance {
                plugin,
                n_in: desc.inputs.len(),
                n_out: desc.outputs.len(),
                poisoned: None,
            });
            // SAFETY: checked non-NULL above.
            unsafe { *out = Box::into_raw(instance).cast::<KrigoptInstance>() };
            Ok(())
        }));
        let (code, msg) = match result {
            Ok(Ok(())) => return KRIGOPT_OK,
            Ok(Err(e)) => e,
            Err(payload) => (
                KRIGOPT_FATAL,
                format!("panic in create: {}", panic_message(&*payload)),
            ),
        };
        // SAFETY: err valid for err_cap bytes per the ABI.
        unsafe { write_c_str(err, err_cap, &msg) };
        code
    }

    /// # Safety
    /// ABI contract of `destroy`: `instance` is NULL or from `create` of this plugin, and is
    /// not used afterwards.
    pub unsafe extern "C" fn destroy<P: Plugin>(instance: *mut KrigoptInstance) {
        if instance.is_null() {
            return;
        }
        // A panicking Drop is swallowed: there is no way to report it, and it must not unwind
        // into C. The allocation may then leak, which is the lesser evil.
        let _ = catch_unwind(AssertUnwindSafe(|| {
            // SAFETY: created by Box::into_raw in `create::<P>`.
            drop(unsafe { Box::from_raw(instance.cast::<Instance<P>>()) });
        }));
    }

    /// # Safety
    /// ABI contract of `evaluate`.
    pub unsafe extern "C" fn evaluate<P: Plugin>(
        instance: *mut KrigoptInstance,
        x: *const f64,
        n_in: i32,
        seed: u64,
        y: *mut f64,
        n_out: i32,
        err: *mut c_char,
        err_cap: i64,
    ) -> i32 {
        if instance.is_null() || x.is_null() || y.is_null() {
            let msg = "evaluate: instance, x or y is NULL";
            // SAFETY: err valid for err_cap bytes per the ABI.
            unsafe { write_c_str(err, err_cap, msg) };
            return KRIGOPT_BAD_ARGUMENT;
        }
        // SAFETY: from Box::into_raw in `create::<P>`; the host calls one instance from one
        // thread at a time, so this is the only reference.
        let inst = unsafe { &mut *instance.cast::<Instance<P>>() };
        let (code, msg) = 'call: {
            if let Some(why) = &inst.poisoned {
                break 'call (
                    KRIGOPT_FATAL,
                    format!("instance unusable after an earlier error: {why}"),
                );
            }
            if usize::try_from(n_in).ok() != Some(inst.n_in)
                || usize::try_from(n_out).ok() != Some(inst.n_out)
            {
                break 'call (
                    KRIGOPT_BAD_ARGUMENT,
                    format!(
                        "expected n_in = {} and n_out = {} (the description), got n_in = {n_in} and n_out = {n_out}",
                        inst.n_in, inst.n_out
                    ),
                );
            }
            // SAFETY: non-NULL, and the host guarantees n_in / n_out valid elements that do
            // not overlap (it owns both) for the duration of the call.
            let xs = unsafe { std::slice::from_raw_parts(x, inst.n_in) };
            let ys = unsafe { std::slice::from_raw_parts_mut(y, inst.n_out) };
            let plugin = &mut inst.plugin;
            match catch_unwind(AssertUnwindSafe(|| plugin.evaluate(xs, seed, ys))) {
                Ok(Ok(())) => return KRIGOPT_OK,
                Ok(Err(EvalFailure::Failed(m))) => (KRIGOPT_EVAL_FAILED, m),
                Ok(Err(EvalFailure::Fatal(m))) => {
                    inst.poisoned = Some(m.clone());
                    (KRIGOPT_FATAL, m)
                }
                Err(payload) => {
                    let m = format!("panic in evaluate: {}", panic_message(&*payload));
                    inst.poisoned = Some(m.clone());
                    (KRIGOPT_FATAL, m)
                }
            }
        };
        // SAFETY: err valid for err_cap bytes per the ABI.
        unsafe { write_c_str(err, err_cap, &msg) };
        code
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn write_c_str_truncates_on_char_boundary_and_terminates() {
        let mut buf = [0x55u8; 6];
        // "aé" is 3 bytes, "aéé" 5; with cap 5 only 4 bytes fit: "aé" + the first byte of é
        // would split a character, so the copy stops at 3.
        let needed = unsafe { write_c_str(buf.as_mut_ptr().cast(), 5, "aééz") };
        assert_eq!(needed, 7);
        assert_eq!(&buf[..4], b"a\xc3\xa9\0");
        assert_eq!(buf[5], 0x55, "wrote past cap");
        let needed = unsafe { write_c_str(buf.as_mut_ptr().cast(), 1, "abc") };
        assert_eq!(needed, 4);
        assert_eq!(buf[0], 0);
        assert_eq!(unsafe { write_c_str(std::ptr::null_mut(), 10, "abc") }, 4);
    }

    #[test]
    fn description_json_has_the_abi_shape() {
        let d = Description::new(
            vec![Input::new("a", -1.0, 2.0)],
            vec!["J".into(), "ise".into()],
        )
        .with_stochastic(true)
        .with_run_defaults(RunDefaults {
            budget: Some(150),
            initial: None,
            repeats: Some(10),
        })
        .with_config(serde_json::json!({"k": 1}));
        let v: serde_json::Value = serde_json::from_str(&d.to_json()).unwrap();
        assert_eq!(
            v,
            serde_json::json!({
                "inputs": [{"name": "a", "lower": -1.0, "upper": 2.0}],
                "outputs": [{"name": "J"}, {"name": "ise"}],
                "stochastic": true,
                "run_defaults": {"budget": 150, "repeats": 10},
                "config": {"k": 1}
            })
        );
    }
}
