//! Write krigopt evaluator plugins in Rust, safely.
//!
//! A krigopt plugin is a shared library exporting the C ABI of `plugins/include/krigopt_plugin.h`
//! (normative text: `docs/plugin-abi.md`). This crate is that ABI's Rust side:
//!
//! - [`ffi`]: the `#[repr(C)]` mirror of every struct and constant of the header (checked against
//!   the header by `tests/layout.rs`). Hosts use it too.
//! - [`Plugin`]: a safe trait with three required functions — describe a problem, create an
//!   instance, evaluate a point — the static metadata, and the two optional functions of ABI
//!   1.1 with defaults: [`Plugin::evaluate_batch`] (many (x, seed) jobs in one call; the default
//!   loops over `evaluate`) and [`Plugin::trace`] (the time series of one evaluation, streamed
//!   row by row into a [`TraceSink`]; the default records none).
//! - [`export_plugin!`]: generates the one exported symbol, `krigopt_plugin_entry_v1`, and the
//!   `extern "C"` shims around your trait impl. The shims do everything the ABI demands of a
//!   plugin so you do not have to: NULL checks, `n_in`/`n_out` checks against your
//!   [`Description`], the `describe` size protocol, error text truncated on a UTF-8 boundary and
//!   always NUL-terminated, and `catch_unwind` around every call (a panic becomes
//!   `KRIGOPT_FATAL` with the panic message; the instance is then refused until the host
//!   recreates it). They also negotiate: a host that asks for ABI 1.0 gets a 1.0 table, whose
//!   description carries no `traces` key.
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
//! # ABI 1.1: batches and traces
//!
//! Both are optional and off by default (a plugin that sets neither is a 1.0 plugin). Switch
//! one on with its constant and implement its method:
//!
//! ```
//! use krigopt_plugin::{export_plugin, Description, EvalFailure, Input, Job, Plugin, TraceSink, TraceSpec};
//! use std::ffi::CStr;
//!
//! /// A decaying oscillation; its trace is the signal itself.
//! pub struct Ring;
//!
//! fn y_of(x: &[f64], seed: u64) -> f64 {
//!     x[0] * x[0] + (seed % 10) as f64 * 1e-3
//! }
//!
//! impl Plugin for Ring {
//!     const NAME: &'static CStr = c"ring";
//!     const VERSION: &'static CStr = krigopt_plugin::pkg_version!();
//!     const DESCRIPTION: &'static CStr = c"batches and traces, a sketch";
//!     const BATCH: bool = true; // the host hands a trial's replicates over in one call
//!     const TRACE: bool = true; // the host may ask for the declared traces
//!
//!     fn describe(_: &str) -> Result<Description, String> {
//!         Ok(Description::new(vec![Input::new("a", -1.0, 1.0)], vec!["y".into()])
//!             .with_traces(vec![TraceSpec::new("t", Some("s")), TraceSpec::new("v", None)]))
//!     }
//!     fn create(_: &str, _: u64) -> Result<Self, String> {
//!         Ok(Ring)
//!     }
//!     fn evaluate(&mut self, x: &[f64], seed: u64, y: &mut [f64]) -> Result<(), EvalFailure> {
//!         y[0] = y_of(x, seed);
//!         Ok(())
//!     }
//!     // Each job's y must equal what evaluate writes, bit for bit.
//!     fn evaluate_batch(&mut self, jobs: &mut [Job<'_>]) -> Vec<Result<(), EvalFailure>> {
//!         jobs.iter_mut().map(|j| { j.y[0] = y_of(j.x, j.seed); Ok(()) }).collect()
//!     }
//!     // One row per kept sample, during this one evaluation; nothing is kept afterwards.
//!     fn trace(&mut self, x: &[f64], seed: u64, every: usize, sink: &mut TraceSink<'_>,
//!              y: &mut [f64]) -> Result<(), EvalFailure> {
//!         for k in (0..100).step_by(every) {
//!             let t = k as f64 * 0.1;
//!             sink.row(&[t, x[0] * (-t).exp() * t.cos()])?;
//!         }
//!         self.evaluate(x, seed, y)
//!     }
//! }
//!
//! export_plugin!(Ring);
//! # fn main() {}
//! ```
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
//! | entry       | NULL host/out; `abi_major == 1`; host minor 0 → 1.0 table | `BAD_ARGUMENT`, `INCOMPATIBLE` |
//! | `describe`  | NULL / non-UTF-8 config; `Err(msg)`; panic          | `-(bytes for msg incl. NUL)`   |
//! | `create`    | NULL out/config; describe `Err`; create `Err`; panic| `BAD_ARGUMENT`; panic `FATAL`  |
//! | `evaluate`  | NULLs; poisoned; `n_in`/`n_out` ≠ description       | `BAD_ARGUMENT` / `FATAL`       |
//! |             | `Failed` / `Fatal` / panic                          | `EVAL_FAILED` / `FATAL`        |
//! | `evaluate_batch` | `n_jobs` < 0; NULLs; poisoned; sizes; panic; wrong result count | call: `BAD_ARGUMENT` / `FATAL` |
//! |             | per job: `Ok` / `Failed` / `Fatal`                  | `status[j]`: `OK` / `EVAL_FAILED` / `FATAL` |
//! | `trace`     | NULL sink/x/y; poisoned; `n_in`/`n_out`/`n_traces` ≠ description; `every` < 1 | `BAD_ARGUMENT` / `FATAL` |
//! |             | host stopped the sink / `Failed` / `Fatal` / panic  | the sink's code / `EVAL_FAILED` / `FATAL` |
//! | `destroy`   | NULL is a no-op; a panicking `Drop` is swallowed    | —                              |
//!
//! A negative `describe` answer is minus the bytes the whole message needs, so a host can
//! retry with a buffer large enough to read it in full.

pub mod config;
mod description;
pub mod ffi;
mod plugin;
mod shims;
mod sink;
mod text;

pub use description::{Description, Input, InputKind, RunDefaults, TraceSpec};
pub use ffi::{
    KRIGOPT_ABI_MAJOR, KRIGOPT_ABI_MINOR, KRIGOPT_BAD_ARGUMENT, KRIGOPT_EVAL_FAILED, KRIGOPT_FATAL,
    KRIGOPT_FLAG_INSTANCES_PARALLEL, KRIGOPT_FLAG_INSTANCE_SEND, KRIGOPT_FLAG_STOCHASTIC,
    KRIGOPT_INCOMPATIBLE, KRIGOPT_OK,
};
pub use plugin::{EvalFailure, Job, Plugin};
pub use sink::TraceSink;
pub use text::write_c_str;

#[doc(hidden)]
pub mod __private {
    //! What [`export_plugin!`](crate::export_plugin) expands to. Not a stable API.
    pub use crate::shims::{entry, Table, Tables};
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
/// `krigopt_plugin_entry_v1` and the static function tables of panic-safe shims (an ABI 1.1
/// table, and a 1.0 table for hosts that ask for minor 0).
///
/// Use it exactly once per cdylib, at module level: `export_plugin!(MyPlugin);`.
#[macro_export]
macro_rules! export_plugin {
    ($plugin:ty) => {
        #[doc(hidden)]
        static __KRIGOPT_PLUGIN_TABLES: $crate::__private::Tables =
            $crate::__private::Tables::new::<$plugin>();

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
            unsafe { $crate::__private::entry(&__KRIGOPT_PLUGIN_TABLES, host, out) }
        }
    };
}
