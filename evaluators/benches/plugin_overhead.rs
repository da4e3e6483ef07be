//! Per-call overhead of the in-process plugin path, against calling the same Rust function
//! directly, in one run (so both see the same machine state).
//!
//! Run: `cargo bench -p krigopt-evaluators --bench plugin_overhead`
//! (set KRIGOPT_TESTFNS_CDYLIB to use a prebuilt testfns cdylib; otherwise it is built with
//! `cargo build --release`). The objective is trivial (2-D sphere) so the table shows the cost
//! of the boundary, not of the function.

#[path = "../tests/common/mod.rs"]
mod common;

use krigopt_evaluators::builtin::builtin;
use krigopt_evaluators::plugin;
use krigopt_evaluators::Evaluator;
use krigopt_plugin::ffi::*;
use std::hint::black_box;
use std::time::Instant;

const CALLS: u64 = 2_000_000;
const ROUNDS: usize = 5;

/// Best-of-ROUNDS nanoseconds per call of `f(i)`.
fn measure(f: impl FnMut(u64) -> f64) -> f64 {
    measure_n(CALLS, f)
}

fn measure_n(calls: u64, mut f: impl FnMut(u64) -> f64) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..ROUNDS {
        let t = Instant::now();
        let mut acc = 0.0;
        for i in 0..calls {
            acc += f(i);
        }
        black_box(acc);
        best = best.min(t.elapsed().as_nanos() as f64 / calls as f64);
    }
    best
}

/// A 2-D sphere plugin in C with no flags (so the host confines each instance to a thread).
const CONFINED_C: &str = r#"
#include "krigopt_plugin.h"
#include <stdlib.h>
#include <string.h>
struct krigopt_instance { int unused; };
static const char DESC[] = "{\"inputs\":[{\"name\":\"a\",\"lower\":-5,\"upper\":5},"
    "{\"name\":\"b\",\"lower\":-5,\"upper\":5}],\"outputs\":[{\"name\":\"y\"}]}";
static int64_t d(const char *c, char *buf, int64_t cap) {
    (void)c;
    if (buf != NULL && cap >= (int64_t)sizeof DESC) memcpy(buf, DESC, sizeof DESC);
    return (int64_t)sizeof DESC;
}
static int32_t cr(const char *c, uint64_t s, krigopt_instance **out, char *e, int64_t ec) {
    (void)c; (void)s; (void)e; (void)ec;
    *out = (krigopt_instance *)calloc(1, sizeof **out);
    return *out ? KRIGOPT_OK : KRIGOPT_FATAL;
}
static void de(krigopt_instance *i) { free(i); }
static int32_t ev(krigopt_instance *i, const double *x, int32_t n_in, uint64_t s, double *y,
                  int32_t n_out, char *e, int64_t ec) {
    (void)i; (void)n_in; (void)s; (void)n_out; (void)e; (void)ec;
    y[0] = x[0] * x[0] + x[1] * x[1];
    return KRIGOPT_OK;
}
static const krigopt_plugin_v1 T = {sizeof(krigopt_plugin_v1), 1, 0, 0u, "confined", "0", "x",
                                    d, cr, de, ev, NULL, NULL};
int32_t krigopt_plugin_entry_v1(const krigopt_host *h, const krigopt_plugin_v1 **out) {
    if (h == NULL || out == NULL) return KRIGOPT_BAD_ARGUMENT;
    if (h->abi_major != 1) return KRIGOPT_INCOMPATIBLE;
    *out = &T;
    return KRIGOPT_OK;
}
"#;

fn point(i: u64) -> [f64; 2] {
    black_box([i as f64 * 1e-9, 0.5])
}

fn main() {
    let so = common::testfns_cdylib(true);
    let lib = plugin::load(&so).expect("load testfns");
    let config = r#"{"function":"sphere","dim":2}"#;
    let factory = lib.factory(config).expect("testfns factory");
    let mut plugin_eval = factory.new_evaluator().expect("instance");
    let mut builtin_eval = builtin("sphere", Some(2)).expect("builtin").evaluator();

    // The raw C table, to separate the boundary itself from the host's Vec result.
    // SAFETY: the library is loaded for the process lifetime by `plugin::load` above; this
    // second handle refers to the same mapping.
    let raw = Box::leak(Box::new(
        unsafe { libloading::Library::new(&so) }.expect("dlopen"),
    ));
    let entry: EntryFn = *unsafe { raw.get::<EntryFn>(KRIGOPT_ENTRY_SYMBOL) }.expect("entry");
    let mut table: *const KrigoptPluginV1 = std::ptr::null();
    assert_eq!(
        unsafe { entry(&KrigoptHost::current(), &mut table) },
        KRIGOPT_OK
    );
    let t = unsafe { *table };
    let (create, evaluate) = (t.create.expect("create"), t.evaluate.expect("evaluate"));
    let mut inst: *mut KrigoptInstance = std::ptr::null_mut();
    let c_config = std::ffi::CString::new(config).expect("config");
    let mut err = [0u8; 256];
    let code = unsafe {
        create(
            c_config.as_ptr(),
            0,
            &mut inst,
            err.as_mut_ptr().cast(),
            256,
        )
    };
    assert_eq!(code, KRIGOPT_OK);

    let dir = common::scratch_dir("bench");
    let c_lib = common::cquad(&dir).map(|p| plugin::load(&p).expect("load cquad"));
    let mut c_eval = c_lib.map(|l| {
        l.factory(r#"{"dim":2}"#)
            .expect("cquad factory")
            .new_evaluator()
            .expect("cquad")
    });

    // The same objective from a C plugin with no flags: its instance is confined to a thread
    // of its own, so each call is a channel round trip.
    let confined = common::compile_c_plugin(&dir, "libconfined.so", CONFINED_C)
        .map(|p| plugin::load(&p).expect("load confined"));
    let mut confined_eval = confined.map(|l| {
        l.factory("")
            .expect("confined factory")
            .new_evaluator()
            .expect("inst")
    });

    let mut rows: Vec<(&str, f64)> = Vec::new();
    rows.push((
        "direct Rust call  krigopt_functions::sphere(&x)",
        measure(|i| krigopt_functions::sphere(&point(i))),
    ));
    rows.push((
        "built-in Evaluator::evaluate (Vec result)",
        measure(|i| {
            builtin_eval
                .evaluate(&point(i), i)
                .map_or(f64::NAN, |y| y[0])
        }),
    ));
    rows.push((
        "raw C ABI: table->evaluate (Rust plugin, SDK shim)",
        measure(|i| {
            let x = point(i);
            let mut y = [f64::NAN];
            // SAFETY: live instance, sizes as described, buffers valid for the call.
            let code = unsafe {
                evaluate(
                    inst,
                    x.as_ptr(),
                    2,
                    i,
                    y.as_mut_ptr(),
                    1,
                    err.as_mut_ptr().cast(),
                    256,
                )
            };
            if code == KRIGOPT_OK {
                y[0]
            } else {
                f64::NAN
            }
        }),
    ));
    rows.push((
        "plugin host: PluginEvaluator::evaluate (Rust testfns)",
        measure(|i| {
            plugin_eval
                .evaluate(&point(i), i)
                .map_or(f64::NAN, |y| y[0])
        }),
    ));
    if let Some(c) = c_eval.as_mut() {
        rows.push((
            "plugin host: PluginEvaluator::evaluate (C cquad)",
            measure(|i| c.evaluate(&point(i), i).map_or(f64::NAN, |y| y[0])),
        ));
    }

    if let Some(c) = confined_eval.as_mut() {
        rows.push((
            "plugin host, no INSTANCE_SEND (thread-confined, C)",
            measure_n(CALLS / 20, |i| {
                c.evaluate(&point(i), i).map_or(f64::NAN, |y| y[0])
            }),
        ));
    }

    let direct = rows[0].1;
    println!("\nplugin call overhead, 2-D sphere, best of {ROUNDS} x {CALLS} calls\n");
    println!(
        "| {:<58} | {:>9} | {:>12} | {:>9} |",
        "path", "ns/call", "overhead ns", "ratio"
    );
    println!("|{:-<60}|{:->11}|{:->14}|{:->11}|", "", "", "", "");
    for (name, ns) in &rows {
        println!(
            "| {name:<58} | {ns:>9.2} | {:>12.2} | {:>8.1}x |",
            ns - direct,
            ns / direct
        );
    }
    println!();
    // SAFETY: created above, not used afterwards.
    unsafe { t.destroy.expect("destroy")(inst) };
    let _ = std::fs::remove_dir_all(&dir);
}
