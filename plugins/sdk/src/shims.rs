//! The `extern "C"` shims behind [`export_plugin!`](crate::export_plugin). Not a stable API.
//!
//! Every shim checks its pointers and sizes against the description, catches panics, and maps
//! results to status codes. Negotiation picks one of two static tables: the 1.1 table (with
//! `evaluate_batch` and `trace`, and a description with `traces`) for a host that understands
//! minor 1, the 1.0 table (1.0 entries only, no `traces` key, which a 1.0 host would reject)
//! for an older one.

use crate::ffi::*;
use crate::plugin::{EvalFailure, Job, Plugin};
use crate::sink::TraceSink;
use crate::text::{panic_message, write_c_str};
use std::ffi::{c_char, c_void, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};

/// The static table; a wrapper because raw pointers are not `Sync`.
#[repr(transparent)]
pub struct Table(pub KrigoptPluginV1);

// SAFETY: the table is immutable and its pointers point to immutable `'static` strings and
// to functions, so sharing it between threads is sound.
unsafe impl Sync for Table {}

impl Table {
    /// The ABI 1.1 table: the 1.1 entries the plugin switches on (`BATCH`, `TRACE`), `traces` in
    /// the description.
    pub const fn new<P: Plugin>() -> Self {
        Table(KrigoptPluginV1 {
            struct_size: KRIGOPT_PLUGIN_V1_1_SIZE as u32,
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
            evaluate_batch: if P::BATCH {
                Some(evaluate_batch::<P>)
            } else {
                None
            },
            trace: if P::TRACE { Some(trace::<P>) } else { None },
        })
    }

    /// The table for a 1.0 host: the 1.0 size and minor, and a description without `traces`.
    pub const fn new_v1_0<P: Plugin>() -> Self {
        Table(KrigoptPluginV1 {
            struct_size: KRIGOPT_PLUGIN_V1_0_SIZE as u32,
            abi_major: KRIGOPT_ABI_MAJOR,
            abi_minor: 0,
            flags: P::FLAGS,
            name: P::NAME.as_ptr(),
            version: P::VERSION.as_ptr(),
            description: P::DESCRIPTION.as_ptr(),
            describe: Some(describe_v1_0::<P>),
            create: Some(create::<P>),
            destroy: Some(destroy::<P>),
            evaluate: Some(evaluate::<P>),
            // Beyond struct_size: a 1.0 host never reads them.
            evaluate_batch: None,
            trace: None,
        })
    }
}

/// The two tables of one plugin; [`entry`] hands out the one the host understands.
pub struct Tables {
    pub v1_1: Table,
    pub v1_0: Table,
}

impl Tables {
    pub const fn new<P: Plugin>() -> Self {
        Tables {
            v1_1: Table::new::<P>(),
            v1_0: Table::new_v1_0::<P>(),
        }
    }
}

/// What an instance pointer really points to.
struct Instance<P> {
    plugin: P,
    n_in: usize,
    n_out: usize,
    /// Number of declared traces (the width of a trace row).
    n_traces: usize,
    /// Set when a call panicked or returned Fatal: the plugin's state may be inconsistent,
    /// so every later call is refused with KRIGOPT_FATAL until the host recreates it.
    poisoned: Option<String>,
}

/// # Safety
/// `host`, `out`: NULL or valid.
pub unsafe fn entry(
    tables: &'static Tables,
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
        // The minor is the third field: read it only when the host's struct has it.
        let minor = if (size as usize) >= std::mem::size_of::<KrigoptHost>() {
            // SAFETY: non-NULL, and the host says its struct is this large.
            unsafe { (*host).abi_minor }
        } else {
            0
        };
        let table = if minor >= 1 {
            &tables.v1_1
        } else {
            &tables.v1_0
        };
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
    // SAFETY: forwarded.
    unsafe { describe_for::<P>(KRIGOPT_ABI_MINOR, config, buf, cap) }
}

/// `describe` of the 1.0 table: the same document without `traces`.
///
/// # Safety
/// ABI contract of `describe`.
pub unsafe extern "C" fn describe_v1_0<P: Plugin>(
    config: *const c_char,
    buf: *mut c_char,
    cap: i64,
) -> i64 {
    // SAFETY: forwarded.
    unsafe { describe_for::<P>(0, config, buf, cap) }
}

/// # Safety
/// ABI contract of `describe`.
unsafe fn describe_for<P: Plugin>(
    minor: u32,
    config: *const c_char,
    buf: *mut c_char,
    cap: i64,
) -> i64 {
    let result = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: ABI contract.
        let config = unsafe { arg_str(config, "config") }?;
        P::describe(config).map(|d| d.value_for_minor(minor).to_string())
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
        let config = unsafe { arg_str(config, "config") }.map_err(|e| (KRIGOPT_BAD_ARGUMENT, e))?;
        let desc = P::describe(config).map_err(|e| (KRIGOPT_BAD_ARGUMENT, e))?;
        let too_many = [desc.inputs.len(), desc.outputs.len(), desc.traces.len()]
            .iter()
            .any(|&n| i32::try_from(n).is_err());
        if too_many {
            return Err((
                KRIGOPT_BAD_ARGUMENT,
                "the description has more inputs, outputs or traces than an int32 counts".into(),
            ));
        }
        let plugin = P::create(config, seed).map_err(|e| (KRIGOPT_BAD_ARGUMENT, e))?;
        let instance = Box::new(Instance {
            plugin,
            n_in: desc.inputs.len(),
            n_out: desc.outputs.len(),
            n_traces: desc.traces.len(),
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

/// Error slot `j` of a batch's per-job error buffer (NULL when there is none).
///
/// # Safety
/// `err` is NULL or valid for `n_jobs * err_cap` bytes, and `j < n_jobs`.
unsafe fn err_slot(err: *mut c_char, err_cap: i64, j: usize) -> *mut c_char {
    if err.is_null() || err_cap <= 0 {
        return std::ptr::null_mut();
    }
    // SAFETY: in bounds per the caller (j * err_cap < n_jobs * err_cap).
    unsafe { err.add(j * err_cap as usize) }
}

/// The status code and message of one result.
fn code_of(r: &Result<(), EvalFailure>) -> (i32, Option<&str>) {
    match r {
        Ok(()) => (KRIGOPT_OK, None),
        Err(EvalFailure::Failed(m)) => (KRIGOPT_EVAL_FAILED, Some(m)),
        Err(EvalFailure::Fatal(m)) => (KRIGOPT_FATAL, Some(m)),
    }
}

/// # Safety
/// ABI contract of `evaluate_batch` (ABI 1.1).
pub unsafe extern "C" fn evaluate_batch<P: Plugin>(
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
) -> i32 {
    let whole = |code: i32, msg: &str| {
        // SAFETY: job 0's slot exists whenever err is non-NULL (the host sizes err for n_jobs
        // >= 1 jobs; for n_jobs <= 0 it may be any valid buffer of err_cap bytes).
        unsafe { write_c_str(err, err_cap, msg) };
        code
    };
    let Ok(n) = usize::try_from(n_jobs) else {
        return whole(KRIGOPT_BAD_ARGUMENT, "evaluate_batch: n_jobs is negative");
    };
    if n == 0 {
        return KRIGOPT_OK;
    }
    if instance.is_null() || x.is_null() || seeds.is_null() || y.is_null() || status.is_null() {
        return whole(
            KRIGOPT_BAD_ARGUMENT,
            "evaluate_batch: instance, x, seeds, y or status is NULL",
        );
    }
    // SAFETY: from Box::into_raw in `create::<P>`; one thread at a time per the ABI.
    let inst = unsafe { &mut *instance.cast::<Instance<P>>() };
    if let Some(why) = &inst.poisoned {
        let msg = format!("instance unusable after an earlier error: {why}");
        return whole(KRIGOPT_FATAL, &msg);
    }
    if usize::try_from(n_in).ok() != Some(inst.n_in)
        || usize::try_from(n_out).ok() != Some(inst.n_out)
    {
        let msg = format!(
            "expected n_in = {} and n_out = {} (the description), got n_in = {n_in} and n_out = {n_out}",
            inst.n_in, inst.n_out
        );
        return whole(KRIGOPT_BAD_ARGUMENT, &msg);
    }
    let (Some(nx), Some(ny)) = (n.checked_mul(inst.n_in), n.checked_mul(inst.n_out)) else {
        return whole(KRIGOPT_BAD_ARGUMENT, "evaluate_batch: n_jobs is too large");
    };
    // SAFETY: non-NULL; the host guarantees n_jobs·n_in, n_jobs, n_jobs·n_out and n_jobs
    // valid, non-overlapping elements (it owns them all) for the duration of the call.
    let (xs, seeds, ys, status) = unsafe {
        (
            std::slice::from_raw_parts(x, nx),
            std::slice::from_raw_parts(seeds, n),
            std::slice::from_raw_parts_mut(y, ny),
            std::slice::from_raw_parts_mut(status, n),
        )
    };
    let mut jobs: Vec<Job<'_>> = xs
        .chunks_exact(inst.n_in)
        .zip(seeds)
        .zip(ys.chunks_exact_mut(inst.n_out))
        .map(|((x, &seed), y)| Job { x, seed, y })
        .collect();
    let plugin = &mut inst.plugin;
    let results = match catch_unwind(AssertUnwindSafe(|| plugin.evaluate_batch(&mut jobs))) {
        Ok(r) => r,
        Err(payload) => {
            let m = format!("panic in evaluate_batch: {}", panic_message(&*payload));
            inst.poisoned = Some(m.clone());
            return whole(KRIGOPT_FATAL, &m);
        }
    };
    if results.len() != n {
        let m = format!(
            "evaluate_batch returned {} results for {n} jobs",
            results.len()
        );
        inst.poisoned = Some(m.clone());
        return whole(KRIGOPT_FATAL, &m);
    }
    for (j, r) in results.iter().enumerate() {
        let (code, msg) = code_of(r);
        status[j] = code;
        if let Some(m) = msg {
            // SAFETY: j < n_jobs; err is NULL or n_jobs·err_cap bytes per the ABI.
            unsafe { write_c_str(err_slot(err, err_cap, j), err_cap, m) };
            if code == KRIGOPT_FATAL && inst.poisoned.is_none() {
                inst.poisoned = Some(m.to_owned());
            }
        }
    }
    KRIGOPT_OK
}

/// # Safety
/// ABI contract of `trace` (ABI 1.1).
pub unsafe extern "C" fn trace<P: Plugin>(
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
) -> i32 {
    let fail = |code: i32, msg: &str| {
        // SAFETY: err valid for err_cap bytes per the ABI.
        unsafe { write_c_str(err, err_cap, msg) };
        code
    };
    let Some(sink) = sink else {
        return fail(KRIGOPT_BAD_ARGUMENT, "trace: sink is NULL");
    };
    if instance.is_null() || x.is_null() || y.is_null() {
        return fail(KRIGOPT_BAD_ARGUMENT, "trace: instance, x or y is NULL");
    }
    // SAFETY: from Box::into_raw in `create::<P>`; one thread at a time per the ABI.
    let inst = unsafe { &mut *instance.cast::<Instance<P>>() };
    if let Some(why) = &inst.poisoned {
        let msg = format!("instance unusable after an earlier error: {why}");
        return fail(KRIGOPT_FATAL, &msg);
    }
    if usize::try_from(n_in).ok() != Some(inst.n_in)
        || usize::try_from(n_out).ok() != Some(inst.n_out)
        || usize::try_from(n_traces).ok() != Some(inst.n_traces)
    {
        let msg = format!(
            "expected n_in = {}, n_out = {} and n_traces = {} (the description), got n_in = \
             {n_in}, n_out = {n_out} and n_traces = {n_traces}",
            inst.n_in, inst.n_out, inst.n_traces
        );
        return fail(KRIGOPT_BAD_ARGUMENT, &msg);
    }
    if every < 1 {
        return fail(
            KRIGOPT_BAD_ARGUMENT,
            &format!("trace: every must be at least 1, got {every}"),
        );
    }
    let every = usize::try_from(every).unwrap_or(usize::MAX);
    // SAFETY: non-NULL; the host guarantees n_in and n_out valid, non-overlapping elements.
    let (xs, ys) = unsafe {
        (
            std::slice::from_raw_parts(x, inst.n_in),
            std::slice::from_raw_parts_mut(y, inst.n_out),
        )
    };
    // SAFETY: the host's callback and context are valid for this call (ABI contract).
    let mut rows = unsafe { TraceSink::from_c(sink, sink_ctx, inst.n_traces) };
    let plugin = &mut inst.plugin;
    let result = catch_unwind(AssertUnwindSafe(|| {
        plugin.trace(xs, seed, every, &mut rows, ys)
    }));
    if let Some(code) = rows.stopped() {
        return fail(code, "the host stopped the trace");
    }
    match result {
        Ok(Ok(())) => KRIGOPT_OK,
        Ok(Err(EvalFailure::Failed(m))) => fail(KRIGOPT_EVAL_FAILED, &m),
        Ok(Err(EvalFailure::Fatal(m))) => {
            inst.poisoned = Some(m.clone());
            fail(KRIGOPT_FATAL, &m)
        }
        Err(payload) => {
            let m = format!("panic in trace: {}", panic_message(&*payload));
            inst.poisoned = Some(m.clone());
            fail(KRIGOPT_FATAL, &m)
        }
    }
}
