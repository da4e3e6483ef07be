//! ABI 1.1 and its compatibility rules (docs/plugin-abi.md), against real C plugins compiled in
//! the test: the ABI 1.0 example exactly as it was (with the 1.0 header), the 1.1 example, and a
//! plugin whose appended fields lie on an unreadable page, so that a host reading one it must not
//! read crashes the test instead of passing it.

mod common;

use krigopt_evaluators::plugin::{self, LoadOptions, PluginError};
use krigopt_evaluators::{EvalContext, EvalError, EvaluatorFactory, Job, TraceSpec};
use krigopt_plugin::ffi::*;
use std::path::Path;

/// cquad's value computed here, independently of the C code: Σ (x_i − 1)² plus `noise` times a
/// Box–Muller normal from splitmix64 seeded with `seed` (the algorithm cquad.c documents).
fn cquad_reference(x: &[f64], seed: u64, noise: f64) -> (f64, f64) {
    fn splitmix64(state: &mut u64) -> u64 {
        *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = *state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    let uniform = |s: &mut u64| ((splitmix64(s) >> 11) as f64 + 1.0) / 9_007_199_254_740_992.0;
    let f: f64 = x.iter().map(|v| (v - 1.0) * (v - 1.0)).sum();
    let mut s = seed;
    let (u1, u2) = (uniform(&mut s), uniform(&mut s));
    let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
    (f + noise * z, f)
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + b.abs())
}

fn ctx(r: u32) -> EvalContext {
    EvalContext {
        trial: 3,
        replicate: r,
    }
}

const CONFIG: &str = r#"{"dim":4,"noise":0.25}"#;

#[test]
fn the_abi_1_0_plugin_loads_and_evaluates_unchanged() {
    let dir = common::scratch_dir("abi10");
    let (Some(old), Some(new)) = (common::cquad_1_0(&dir), common::cquad(&dir)) else {
        return;
    };
    let lib = plugin::load(&old).unwrap();
    let info = lib.info();
    // A real 1.0 table: its minor, its size, no appended entries.
    assert_eq!((info.abi_major, info.abi_minor), (1, 0));
    assert_eq!(info.struct_size as usize, KRIGOPT_PLUGIN_V1_0_SIZE);
    assert!(!info.batch && !info.trace && info.entries_1_1().is_empty());
    assert!(info.to_string().contains("abi:         1.0\n"), "{info}");
    assert_eq!(info.version, "0.1.0");

    let factory = lib.factory(CONFIG).unwrap();
    let p = EvaluatorFactory::problem(&factory);
    assert_eq!(p.dim(), 4);
    assert_eq!(p.outputs, ["f", "f_exact"]);
    assert!(p.traces.is_empty());
    assert!(!factory.native_batch());
    let mut e = factory.create().unwrap();
    let xs = [
        [0.0, 1.0, 2.0, -1.5],
        [4.5, -4.5, 0.25, 1.0],
        [1.0, 1.0, 1.0, 1.0],
    ];
    let seeds = [42u64, 7, 1 << 40];
    for (x, &seed) in xs.iter().zip(&seeds) {
        let y = e.evaluate(x, seed).unwrap();
        let (f, exact) = cquad_reference(x, seed, 0.25);
        assert_eq!(y[1], exact, "f_exact is exact");
        assert!(
            close(y[0], f),
            "{x:?} seed {seed}: plugin {} reference {f}",
            y[0]
        );
    }
    assert_eq!(e.evaluate(&[0.0, 1.0, 2.0, -1.5], 42).unwrap()[1], 8.25);

    // The batch path of a 1.0 plugin is the host's loop: the same numbers.
    let jobs: Vec<Job<'_>> = xs
        .iter()
        .zip(&seeds)
        .enumerate()
        .map(|(r, (x, &seed))| Job {
            x,
            seed,
            ctx: ctx(r as u32),
        })
        .collect();
    let batch = e.evaluate_batch(&jobs);
    for (j, r) in jobs.iter().zip(&batch) {
        assert_eq!(r.as_ref().unwrap(), &e.evaluate(j.x, j.seed).unwrap());
    }
    assert!(!e.native_batch());
    match e.trace(&xs[0], 1, 1) {
        Err(EvalError::Failed(m)) => assert!(m.contains("records no traces"), "{m}"),
        other => panic!("a 1.0 plugin has no traces, got {other:?}"),
    }

    // The same numbers as the 1.1 example gives for the same points (same model, new ABI).
    let mut e11 = plugin::load(&new)
        .unwrap()
        .factory(CONFIG)
        .unwrap()
        .create()
        .unwrap();
    for (x, &seed) in xs.iter().zip(&seeds) {
        let a = e.evaluate(x, seed).unwrap();
        let b = e11.evaluate(x, seed).unwrap();
        assert_eq!(
            a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            b.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_1_1_c_plugin_batches_and_traces() {
    let dir = common::scratch_dir("abi11");
    let Some(so) = common::cquad(&dir) else {
        return;
    };
    let lib = plugin::load(&so).unwrap();
    let info = lib.info();
    assert_eq!(
        (info.abi_minor, info.struct_size as usize),
        (1, KRIGOPT_PLUGIN_V1_1_SIZE)
    );
    assert_eq!(info.entries_1_1(), ["evaluate_batch", "trace"]);
    let factory = lib.factory(r#"{"dim":5,"noise":0.5}"#).unwrap();
    let p = EvaluatorFactory::problem(&factory);
    assert_eq!(
        p.traces,
        [
            TraceSpec {
                name: "i".into(),
                unit: None
            },
            TraceSpec {
                name: "partial".into(),
                unit: None
            }
        ]
    );
    assert!(factory.native_batch());
    let mut e = factory.create().unwrap();
    assert!(e.native_batch());

    // A trial's replicates and a point with no value, in one batch.
    let x = [0.5, -2.0, 3.0, 1.0, 4.25];
    let nan = [f64::NAN, 0.0, 0.0, 0.0, 0.0];
    let mut jobs: Vec<Job<'_>> = (0..6u32)
        .map(|r| Job {
            x: &x,
            seed: 100 + u64::from(r),
            ctx: ctx(r),
        })
        .collect();
    jobs.insert(
        2,
        Job {
            x: &nan,
            seed: 9,
            ctx: ctx(9),
        },
    );
    let batch = e.evaluate_batch(&jobs);
    assert_eq!(batch.len(), jobs.len());
    for (k, (j, r)) in jobs.iter().zip(&batch).enumerate() {
        let single = e.evaluate(j.x, j.seed);
        match (&single, r) {
            (Ok(a), Ok(b)) => assert_eq!(
                a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                b.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                "job {k}"
            ),
            _ => assert_eq!(&single, r, "job {k}"),
        }
    }
    assert_eq!(
        batch[2],
        Err(EvalError::Failed("x[0] is not finite".into()))
    );
    let (f, exact) = cquad_reference(&x, 100, 0.5);
    let y0 = batch[0].as_ref().unwrap();
    assert!(close(y0[0], f) && y0[1] == exact);

    // The trace: declared columns, equal lengths, the running sum ending at f_exact.
    let t = e.trace(&x, 100, 1).unwrap();
    let names: Vec<&str> = t.columns.iter().map(|c| c.spec.name.as_str()).collect();
    assert_eq!(names, ["i", "partial"]);
    assert_eq!(
        (t.len(), t.column("i").unwrap()),
        (5, &[1.0, 2.0, 3.0, 4.0, 5.0][..])
    );
    let partial = t.column("partial").unwrap();
    let mut running = 0.0;
    for (k, v) in x.iter().enumerate() {
        running += (v - 1.0) * (v - 1.0);
        assert_eq!(partial[k], running);
    }
    assert_eq!(partial[4], exact);
    assert_eq!(
        t.outputs.as_deref(),
        Some(&e.evaluate(&x, 100).unwrap()[..])
    );
    let t2 = e.trace(&x, 100, 2).unwrap();
    assert_eq!(t2.column("i").unwrap(), [1.0, 3.0, 5.0]);
    assert_eq!(t2.column("partial").unwrap().len(), 3);
    assert!(matches!(e.trace(&nan, 1, 1), Err(EvalError::Failed(m)) if m == "x[0] is not finite"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_1_0_host_gets_the_1_0_table_of_a_1_1_plugin() {
    let dir = common::scratch_dir("abi10host");
    let Some(so) = common::cquad(&dir) else {
        return;
    };
    let lib0 = plugin::load_with(&so, LoadOptions { abi_minor: 0 }).unwrap();
    let lib1 = plugin::load(&so).unwrap();
    assert!(!std::ptr::eq(lib0, lib1), "one negotiation per minor");
    let i = lib0.info();
    assert_eq!(i.abi_minor, 0);
    assert!(!i.batch && !i.trace);
    // Its description is one a 1.0 host parses: only the keys 1.0 knows.
    let d = lib0.describe(CONFIG).unwrap();
    let keys: Vec<&String> = d.json.as_object().unwrap().keys().collect();
    for k in &keys {
        assert!(
            ["inputs", "outputs", "stochastic", "run_defaults", "config"].contains(&k.as_str()),
            "key {k} in a description for a 1.0 host"
        );
    }
    assert!(d.problem.traces.is_empty());
    assert!(lib1.describe(CONFIG).unwrap().json.get("traces").is_some());
    let mut e0 = lib0.factory(CONFIG).unwrap().create().unwrap();
    let mut e1 = lib1.factory(CONFIG).unwrap().create().unwrap();
    let x = [1.5, 0.0, -3.0, 2.0];
    assert_eq!(e0.evaluate(&x, 11).unwrap(), e1.evaluate(&x, 11).unwrap());
    assert!(!e0.native_batch() && e1.native_batch());
    assert!(e0.trace(&x, 11, 1).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A plugin whose table ends its 1.0 part exactly at a page boundary, with the appended fields
/// on the next page made unreadable (PROT_NONE); the appended entries abort if called. The
/// entry ignores the host's minor and always answers this table, claiming minor 1 and
/// `CLAIM_SIZE` bytes.
const GUARD: &str = r#"
#define _DEFAULT_SOURCE
#include "krigopt_plugin.h"
#include <stddef.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>
#ifndef CLAIM_SIZE
#define CLAIM_SIZE sizeof(krigopt_plugin_v1)
#endif
#ifdef WITH_TRACES
#define TRACES ",\"traces\":[{\"name\":\"t\"}]"
#else
#define TRACES ""
#endif
struct krigopt_instance { int unused; };
static struct krigopt_instance ONE;
static const char DESC[] = "{\"inputs\":[{\"name\":\"a\",\"lower\":0,\"upper\":1}],"
                           "\"outputs\":[{\"name\":\"y\"}]" TRACES "}";
static int64_t d(const char *config, char *buf, int64_t cap) {
    int64_t n = (int64_t)sizeof DESC;
    (void)config;
    if (buf != NULL && cap >= n) memcpy(buf, DESC, (size_t)n);
    return n;
}
static int32_t c(const char *config, uint64_t seed, krigopt_instance **out, char *err,
                 int64_t cap) {
    (void)config; (void)seed; (void)err; (void)cap;
    *out = &ONE;
    return KRIGOPT_OK;
}
static void x(krigopt_instance *i) { (void)i; }
static int32_t e(krigopt_instance *i, const double *xs, int32_t n_in, uint64_t seed, double *y,
                 int32_t n_out, char *err, int64_t cap) {
    (void)i; (void)n_in; (void)seed; (void)n_out; (void)err; (void)cap;
    y[0] = 3.0 * xs[0];
    return KRIGOPT_OK;
}
static int32_t tripwire_batch(krigopt_instance *i, int64_t n, const double *xs, int32_t n_in,
                              const uint64_t *s, double *y, int32_t n_out, int32_t *st,
                              char *err, int64_t cap) {
    (void)i; (void)n; (void)xs; (void)n_in; (void)s; (void)y; (void)n_out; (void)st; (void)err;
    (void)cap;
    abort();
}
static int32_t tripwire_trace(krigopt_instance *i, const double *xs, int32_t n_in, uint64_t s,
                              int64_t every, krigopt_trace_sink sink, void *ctx, int32_t n_tr,
                              double *y, int32_t n_out, char *err, int64_t cap) {
    (void)i; (void)xs; (void)n_in; (void)s; (void)every; (void)sink; (void)ctx; (void)n_tr;
    (void)y; (void)n_out; (void)err; (void)cap;
    abort();
}
static const krigopt_plugin_v1 *guarded(void) {
    static krigopt_plugin_v1 *table = NULL;
    if (table != NULL) return table;
    long page = sysconf(_SC_PAGESIZE);
    char *mem = (char *)mmap(NULL, (size_t)(2 * page), PROT_READ | PROT_WRITE,
                             MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (mem == MAP_FAILED) return NULL;
    krigopt_plugin_v1 *t =
        (krigopt_plugin_v1 *)(void *)(mem + page - offsetof(krigopt_plugin_v1, evaluate_batch));
    krigopt_plugin_v1 full = {CLAIM_SIZE, 1, 1,
                              KRIGOPT_FLAG_INSTANCE_SEND | KRIGOPT_FLAG_INSTANCES_PARALLEL,
                              "guard", "1.1.0", "appended fields on an unreadable page",
                              d, c, x, e, tripwire_batch, tripwire_trace};
    memcpy(t, &full, sizeof full);
    if (mprotect(mem + page, (size_t)page, PROT_NONE) != 0) return NULL;
    table = t;
    return table;
}
int32_t krigopt_plugin_entry_v1(const krigopt_host *host, const krigopt_plugin_v1 **out) {
    if (host == NULL || out == NULL) return KRIGOPT_BAD_ARGUMENT;
    *out = guarded();
    return *out == NULL ? KRIGOPT_FATAL : KRIGOPT_OK;
}
"#;

fn guard(dir: &Path, file: &str, defines: &str) -> Option<std::path::PathBuf> {
    common::compile_c_plugin(dir, file, &format!("{defines}\n{GUARD}"))
}

/// Evaluates and batches through `lib`: works only if the host touched no appended field.
fn exercise(lib: &'static plugin::PluginLibrary) {
    let mut e = lib.factory("").unwrap().create().unwrap();
    assert_eq!(e.evaluate(&[0.5], 0), Ok(vec![1.5]));
    let xs = [[0.1], [0.2], [0.3]];
    let jobs: Vec<Job<'_>> = xs
        .iter()
        .map(|x| Job {
            x,
            seed: 0,
            ctx: ctx(0),
        })
        .collect();
    let r = e.evaluate_batch(&jobs);
    assert_eq!(r, [0.1, 0.2, 0.3].map(|v| Ok(vec![3.0 * v])));
    assert!(e.trace(&[0.5], 0, 1).is_err());
}

#[test]
fn the_host_reads_no_appended_field_it_may_not() {
    let dir = common::scratch_dir("guard");
    // A minor-0 host against a table that claims 1.1 and the full size, with traces declared:
    // it must use the table as 1.0 (reading nothing past the 1.0 part) and ignore the traces.
    let Some(full) = guard(&dir, "libguard_full.so", "#define WITH_TRACES 1") else {
        return;
    };
    let lib = plugin::load_with(&full, LoadOptions { abi_minor: 0 }).unwrap();
    assert_eq!(
        (lib.info().abi_minor, lib.info().struct_size as usize),
        (0, KRIGOPT_PLUGIN_V1_1_SIZE)
    );
    assert!(!lib.info().batch && !lib.info().trace);
    assert!(lib.describe("").unwrap().problem.traces.is_empty());
    exercise(lib);

    // A 1.1 host against a table that claims minor 1 but only the 1.0 size: the size wins.
    let short = guard(
        &dir,
        "libguard_short.so",
        &format!("#define CLAIM_SIZE {KRIGOPT_PLUGIN_V1_0_SIZE}"),
    )
    .unwrap();
    let lib = plugin::load(&short).unwrap();
    assert_eq!(lib.info().abi_minor, 1);
    assert!(!lib.info().batch && !lib.info().trace);
    exercise(lib);

    // The same short table declaring traces: at 1.1 that needs a trace entry it does not have.
    let bad = guard(
        &dir,
        "libguard_short_traces.so",
        &format!("#define CLAIM_SIZE {KRIGOPT_PLUGIN_V1_0_SIZE}\n#define WITH_TRACES 1"),
    )
    .unwrap();
    let e = plugin::load(&bad).unwrap().describe("").unwrap_err();
    assert!(matches!(e, PluginError::InvalidDescription { .. }), "{e:?}");
    assert!(
        e.to_string()
            .contains("declares 1 traces but its function table has no `trace` entry"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
