//! The raw `#[repr(C)]` mirror of `plugins/include/krigopt_plugin.h`.
//!
//! Names follow the header with Rust casing (`krigopt_plugin_v1` → [`KrigoptPluginV1`]).
//! `tests/layout.rs` compiles a C program against the header and checks every size, field
//! offset and constant here against it, so the two cannot drift apart silently.
//!
//! Function-pointer fields are `Option<unsafe extern "C" fn ..>`: `Option` of a function
//! pointer has the layout of a nullable C pointer, which lets a host represent (and reject) a
//! table with a NULL entry from a C plugin instead of calling through it.

use std::ffi::{c_char, c_void, CStr};
use std::marker::{PhantomData, PhantomPinned};

/// The ABI major version this crate implements.
pub const KRIGOPT_ABI_MAJOR: u32 = 1;
/// The highest ABI minor version this crate implements.
pub const KRIGOPT_ABI_MINOR: u32 = 1;

/// Success.
pub const KRIGOPT_OK: i32 = 0;
/// The model has no value at this x (divergence, ...); the instance stays usable.
pub const KRIGOPT_EVAL_FAILED: i32 = 1;
/// Wrong sizes, bad config text, NULL pointer.
pub const KRIGOPT_BAD_ARGUMENT: i32 = 2;
/// The instance is unusable (a caught panic or exception): the host recreates it.
pub const KRIGOPT_FATAL: i32 = 3;
/// No common ABI version.
pub const KRIGOPT_INCOMPATIBLE: i32 = 4;

/// An instance may be moved to another thread.
pub const KRIGOPT_FLAG_INSTANCE_SEND: u32 = 1;
/// Distinct instances may evaluate concurrently.
pub const KRIGOPT_FLAG_INSTANCES_PARALLEL: u32 = 2;
/// Outputs depend on the seed.
pub const KRIGOPT_FLAG_STOCHASTIC: u32 = 4;

/// The name of the only exported symbol.
pub const KRIGOPT_ENTRY_SYMBOL: &CStr = c"krigopt_plugin_entry_v1";

/// `krigopt_host`: what the host tells the plugin about itself.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct KrigoptHost {
    /// `sizeof(krigopt_host)` as the host knows it.
    pub struct_size: u32,
    /// Always 1 for this ABI.
    pub abi_major: u32,
    /// The highest minor the host understands.
    pub abi_minor: u32,
}

impl KrigoptHost {
    /// The host struct of a host of this crate's version (ABI 1.1).
    pub const fn current() -> Self {
        Self::with_minor(KRIGOPT_ABI_MINOR)
    }

    /// The host struct of a host that understands minors up to `abi_minor` (a host that wants
    /// the 1.0 behaviour of a plugin asks with 0).
    pub const fn with_minor(abi_minor: u32) -> Self {
        KrigoptHost {
            struct_size: std::mem::size_of::<KrigoptHost>() as u32,
            abi_major: KRIGOPT_ABI_MAJOR,
            abi_minor,
        }
    }
}

/// `krigopt_instance`: opaque, owned by the plugin. Only ever used behind a pointer.
#[repr(C)]
pub struct KrigoptInstance {
    _data: [u8; 0],
    // Not Send, not Sync, not Unpin: the host must not assume anything about it.
    _marker: PhantomData<(*mut u8, PhantomPinned)>,
}

/// `describe`: see [`KrigoptPluginV1::describe`].
pub type DescribeFn =
    unsafe extern "C" fn(config: *const c_char, buf: *mut c_char, cap: i64) -> i64;
/// `create`: see [`KrigoptPluginV1::create`].
pub type CreateFn = unsafe extern "C" fn(
    config: *const c_char,
    seed: u64,
    out: *mut *mut KrigoptInstance,
    err: *mut c_char,
    err_cap: i64,
) -> i32;
/// `destroy`: see [`KrigoptPluginV1::destroy`].
pub type DestroyFn = unsafe extern "C" fn(instance: *mut KrigoptInstance);
/// `evaluate`: see [`KrigoptPluginV1::evaluate`].
pub type EvaluateFn = unsafe extern "C" fn(
    instance: *mut KrigoptInstance,
    x: *const f64,
    n_in: i32,
    seed: u64,
    y: *mut f64,
    n_out: i32,
    err: *mut c_char,
    err_cap: i64,
) -> i32;
/// `krigopt_trace_sink` (ABI 1.1): receives one sample of `n_traces` values; returns
/// `KRIGOPT_OK` to go on, anything else to stop the trace.
pub type TraceSinkFn =
    unsafe extern "C" fn(sink_ctx: *mut c_void, row: *const f64, n_traces: i32) -> i32;
/// `evaluate_batch` (ABI 1.1): see [`KrigoptPluginV1::evaluate_batch`].
pub type EvaluateBatchFn = unsafe extern "C" fn(
    instance: *mut KrigoptInstance,
    n_jobs: i64,
    x: *const f64,
    n_in: i32,
    seeds: *const u64,
    y: *mut f64,
    n_out: i32,
    status: *mut i32,
    err: *mut c_char,
    err_cap: i64,
) -> i32;
/// `trace` (ABI 1.1): see [`KrigoptPluginV1::trace`].
pub type TraceFn = unsafe extern "C" fn(
    instance: *mut KrigoptInstance,
    x: *const f64,
    n_in: i32,
    seed: u64,
    every: i64,
    sink: Option<TraceSinkFn>,
    sink_ctx: *mut c_void,
    n_traces: i32,
    y: *mut f64,
    n_out: i32,
    err: *mut c_char,
    err_cap: i64,
) -> i32;
/// `krigopt_plugin_entry_v1`, the only exported symbol.
pub type EntryFn =
    unsafe extern "C" fn(host: *const KrigoptHost, out: *mut *const KrigoptPluginV1) -> i32;

/// `krigopt_plugin_v1`: the plugin's static function table.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct KrigoptPluginV1 {
    /// `sizeof(krigopt_plugin_v1)` as the plugin knows it; a host reads no field past it.
    pub struct_size: u32,
    /// Always 1 for this ABI.
    pub abi_major: u32,
    /// At most the host's `abi_minor`.
    pub abi_minor: u32,
    /// `KRIGOPT_FLAG_*` bits.
    pub flags: u32,
    /// Static UTF-8, NUL-terminated, e.g. "microgrid".
    pub name: *const c_char,
    /// Static UTF-8, NUL-terminated, e.g. "0.1.0".
    pub version: *const c_char,
    /// Static UTF-8, NUL-terminated, one line.
    pub description: *const c_char,
    /// Writes the problem description JSON for `config` into `buf` (NUL-terminated) if `cap`
    /// is large enough; returns the bytes needed including the NUL, or a negative value if the
    /// config is invalid (the message is then written to `buf` if it fits).
    pub describe: Option<DescribeFn>,
    /// Creates an instance from `config` (JSON object text; "" or "{}" means defaults).
    pub create: Option<CreateFn>,
    /// Frees an instance made by `create`.
    pub destroy: Option<DestroyFn>,
    /// Evaluates one point into `y` (pre-filled with NaN by the host).
    pub evaluate: Option<EvaluateFn>,
    // ---- ABI 1.1: read only when the negotiated minor is >= 1 and `struct_size` covers them.
    /// Evaluates `n_jobs` (x, seed) jobs in one call, with a status and an error slot per job;
    /// each job's result equals `evaluate`'s bit for bit. `None`: not offered.
    pub evaluate_batch: Option<EvaluateBatchFn>,
    /// Evaluates one (x, seed) and streams its declared traces to a host callback, one row per
    /// recorded sample, during that one simulation. `None`: not offered.
    pub trace: Option<TraceFn>,
}

/// `sizeof(krigopt_plugin_v1)` of ABI 1.0 (the offset of the first 1.1 field): the least
/// `struct_size` a host accepts.
pub const KRIGOPT_PLUGIN_V1_0_SIZE: usize = std::mem::offset_of!(KrigoptPluginV1, evaluate_batch);
/// `sizeof(krigopt_plugin_v1)` of ABI 1.1.
pub const KRIGOPT_PLUGIN_V1_1_SIZE: usize = std::mem::size_of::<KrigoptPluginV1>();

impl KrigoptPluginV1 {
    /// Where each field a minor appended ends, in order: a host copies a table up to the last of
    /// these that the plugin's `struct_size` covers (never into the middle of a field).
    pub const FIELD_ENDS: [(u32, usize); 3] = [
        (0, KRIGOPT_PLUGIN_V1_0_SIZE),
        (
            1,
            std::mem::offset_of!(KrigoptPluginV1, evaluate_batch)
                + std::mem::size_of::<Option<EvaluateBatchFn>>(),
        ),
        (
            1,
            std::mem::offset_of!(KrigoptPluginV1, trace) + std::mem::size_of::<Option<TraceFn>>(),
        ),
    ];
}
/// `sizeof(krigopt_host)` of ABI 1.0: the least `struct_size` a plugin accepts.
pub const KRIGOPT_HOST_V1_0_SIZE: usize = std::mem::size_of::<KrigoptHost>();
