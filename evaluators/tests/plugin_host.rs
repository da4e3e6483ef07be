//! The plugin host against real plugins: the Rust testfns cdylib (built with cargo), the C
//! example plugin and deliberately broken C libraries (compiled with gcc in the test).

mod common;

use krigopt_evaluators::plugin::{self, PluginError, PluginEvaluator};
use krigopt_evaluators::{EvalError, Evaluator, EvaluatorFactory};
use krigopt_functions::TestFunction;
use krigopt_plugin::ffi::*;
use std::path::{Path, PathBuf};

fn testfns() -> &'static plugin::PluginLibrary {
    plugin::load(&common::testfns_cdylib(false)).expect("load testfns")
}

/// Deterministic points spread over a function's box.
fn sample_points(f: TestFunction, dim: usize, n: usize) -> Vec<Vec<f64>> {
    let mut state = 0x2545F4914F6CDD1Du64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| {
            (0..dim)
                .map(|i| {
                    let (lo, hi) = f.bounds(i);
                    lo + (hi - lo) * next()
                })
                .collect()
        })
        .collect()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + b.abs())
}

#[test]
fn rust_plugin_negotiates_and_matches_the_analytic_functions() {
    let lib = testfns();
    let info = lib.info();
    assert_eq!(info.name, "testfns");
    assert_eq!((info.abi_major, info.abi_minor), (1, 1));
    assert_eq!(info.struct_size as usize, KRIGOPT_PLUGIN_V1_1_SIZE);
    // An SDK plugin that switches on neither 1.1 entry offers neither: the host loops.
    assert!(!info.batch && !info.trace);
    assert!(info.parallel(), "flags {:?}", info.flag_names());
    assert!(info.path.is_absolute());

    for f in TestFunction::ALL {
        let dim = f.fixed_dim().unwrap_or(4);
        let config = format!(r#"{{"function":"{}","dim":{dim}}}"#, f.name());
        let factory = lib.factory(&config).unwrap();
        let problem = EvaluatorFactory::problem(&factory);
        assert_eq!(problem.dim(), dim);
        for (i, input) in problem.inputs.iter().enumerate() {
            assert_eq!((input.lower, input.upper), f.bounds(i), "{} box", f.name());
        }
        assert_eq!(problem.config["function"], f.name());
        assert_eq!(factory.max_parallel(), usize::MAX);
        let mut e = factory.create().unwrap();
        for x in sample_points(f, dim, 20)
            .into_iter()
            .chain(f.minimisers(dim))
        {
            let y = e.evaluate(&x, 7).unwrap();
            assert_eq!(y.len(), 1);
            assert!(
                close(y[0], f.eval(&x)),
                "{}({x:?}): plugin {} direct {}",
                f.name(),
                y[0],
                f.eval(&x)
            );
        }
    }
}

#[test]
fn info_document_for_plugin_info() {
    let doc = testfns()
        .info_document(r#"{"function":"hartmann6"}"#)
        .unwrap();
    assert_eq!(doc["abi"], "1.1");
    assert_eq!(doc["entries"], serde_json::json!([]));
    assert_eq!(doc["name"], "testfns");
    assert_eq!(
        doc["flags"],
        serde_json::json!(["INSTANCE_SEND", "INSTANCES_PARALLEL"])
    );
    assert_eq!(doc["problem"]["inputs"].as_array().unwrap().len(), 6);
    assert_eq!(doc["problem"]["config"]["function"], "hartmann6");
    let text = testfns().info().to_string();
    assert!(
        text.contains("abi:         1.1\n") && text.contains("name:        testfns"),
        "{text}"
    );
    let spec = common::testfns_cdylib(false);
    let f = plugin::factory(spec.to_str().unwrap(), r#"{"function":"ackley"}"#).unwrap();
    assert_eq!(EvaluatorFactory::problem(&f).dim(), 5);
}

#[test]
fn same_file_loads_once() {
    let a = testfns();
    let b = plugin::load(&common::testfns_cdylib(false)).unwrap();
    assert!(std::ptr::eq(a, b));
    let c = plugin::open(a.path().to_str().unwrap()).unwrap();
    assert!(std::ptr::eq(a, c));
}

#[test]
fn large_description_uses_the_size_protocol() {
    // 300 inputs make a description of > 10 kB, more than the host's first 4 KiB buffer.
    let d = testfns()
        .describe(r#"{"function":"sphere","dim":300}"#)
        .unwrap();
    assert_eq!(d.problem.dim(), 300);
    assert_eq!(d.problem.inputs[299].name, "x300");
}

#[test]
fn config_errors_name_the_key_and_the_file() {
    let lib = testfns();
    let e = lib
        .factory(r#"{"function":"sphere","dimm":3}"#)
        .unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, PluginError::Config { .. }), "{e:?}");
    assert!(
        msg.contains("`dimm`") && msg.contains("known keys: function, dim, fault"),
        "{msg}"
    );
    assert!(msg.contains(&lib.path().display().to_string()), "{msg}");
    let e = lib
        .factory(r#"{"function":"nosuch"}"#)
        .unwrap_err()
        .to_string();
    assert!(e.contains("`nosuch`") && e.contains("hartmann6"), "{e}");
    let e = lib.factory("[1,2]").unwrap_err().to_string();
    assert!(e.contains("JSON object"), "{e}");
}

#[test]
fn panic_becomes_fatal_and_the_instance_is_recreated() {
    let factory = testfns()
        .factory(r#"{"function":"sphere","dim":2,"fault":"panic","fault_x0_above":0}"#)
        .unwrap();
    let mut e: PluginEvaluator = factory.new_evaluator().unwrap();
    assert_eq!(e.evaluate(&[-1.0, 2.0], 1), Ok(vec![5.0]));
    match e.evaluate(&[1.0, 0.0], 1) {
        Err(EvalError::Fatal(m)) => assert!(m.contains("requested panic"), "{m}"),
        other => panic!("expected Fatal, got {other:?}"),
    }
    // Without recreation the SDK would refuse the poisoned instance; with it, this works.
    assert_eq!(e.evaluate(&[-1.0, 0.0], 1), Ok(vec![1.0]));
    assert_eq!(e.recreations(), 1);
    // Repeatedly: each panic costs one instance, never the process.
    for _ in 0..3 {
        assert!(matches!(
            e.evaluate(&[2.0, 0.0], 1),
            Err(EvalError::Fatal(_))
        ));
        assert_eq!(e.evaluate(&[-2.0, 0.0], 1), Ok(vec![4.0]));
    }
    assert_eq!(e.recreations(), 4);
}

#[test]
fn fault_kinds_map_to_eval_errors() {
    let lib = testfns();
    let cfg = |fault: &str| format!(r#"{{"function":"sphere","dim":1,"fault":"{fault}"}}"#);
    let mut e = lib.factory(&cfg("fail")).unwrap().create().unwrap();
    match e.evaluate(&[1.0], 0) {
        Err(EvalError::Failed(m)) => assert!(m.contains("requested failure"), "{m}"),
        other => panic!("expected Failed, got {other:?}"),
    }
    let mut e = lib.factory(&cfg("fatal")).unwrap().create().unwrap();
    assert!(matches!(e.evaluate(&[1.0], 0), Err(EvalError::Fatal(_))));
    let mut e = lib.factory(&cfg("nan")).unwrap().create().unwrap();
    let y = e.evaluate(&[1.0], 0).unwrap();
    assert!(y[0].is_nan(), "NaN passes through to the engine");
    // Wrong number of inputs is refused before reaching the plugin.
    let mut e = lib
        .factory(r#"{"function":"sphere","dim":2}"#)
        .unwrap()
        .create()
        .unwrap();
    assert!(
        matches!(e.evaluate(&[1.0], 0), Err(EvalError::Failed(m)) if m.contains("expects 2 inputs"))
    );
}

#[test]
fn parallel_instances_on_worker_threads() {
    let factory = testfns()
        .factory(r#"{"function":"rastrigin","dim":3}"#)
        .unwrap();
    std::thread::scope(|s| {
        for t in 0..4 {
            let mut e = factory.create().unwrap();
            s.spawn(move || {
                for i in 0..200 {
                    let x = [t as f64 * 0.1, i as f64 * 0.01, -0.5];
                    let y = e.evaluate(&x, i).unwrap();
                    assert!(close(y[0], krigopt_functions::rastrigin(&x)));
                }
            });
        }
    });
}

#[test]
fn c_example_plugin_values() {
    let dir = common::scratch_dir("cquad");
    let Some(path) = common::cquad(&dir) else {
        return;
    };
    let lib = plugin::load(&path).unwrap();
    assert_eq!(lib.info().name, "cquad");
    assert_eq!(
        lib.info().flag_names(),
        ["INSTANCE_SEND", "INSTANCES_PARALLEL", "STOCHASTIC"]
    );
    let factory = lib.factory(r#"{"dim":4,"noise":0.25}"#).unwrap();
    let p = EvaluatorFactory::problem(&factory);
    assert_eq!(p.dim(), 4);
    assert_eq!(p.outputs, ["f", "f_exact"]);
    assert!(p.stochastic);
    assert_eq!(p.config, serde_json::json!({"dim": 4, "noise": 0.25}));
    let mut a = factory.create().unwrap();
    let mut b = factory.create().unwrap();
    let x = [0.0, 1.0, 2.0, -1.5];
    let exact = 1.0 + 0.0 + 1.0 + 6.25;
    let y = a.evaluate(&x, 42).unwrap();
    assert_eq!(y[1], exact);
    assert!(
        y[0] != exact && (y[0] - exact).abs() < 2.0,
        "noise 0.25: {y:?}"
    );
    // Same (x, seed) → same y, on any instance, in any order.
    assert_eq!(b.evaluate(&[3.0; 4], 5).unwrap().len(), 2);
    assert_eq!(b.evaluate(&x, 42).unwrap(), y);
    assert_ne!(a.evaluate(&x, 43).unwrap()[0], y[0]);
    // Defaults and config errors from C.
    let d = lib.describe("").unwrap();
    assert_eq!(d.problem.dim(), 3);
    let e = lib.describe(r#"{"dimm":3}"#).unwrap_err().to_string();
    assert!(
        e.contains("unknown config key `dimm`; known keys: dim, noise"),
        "{e}"
    );
    assert!(e.contains(&path.display().to_string()), "{e}");
    let e = lib.factory(r#"{"noise":-1}"#).unwrap_err().to_string();
    assert!(e.contains("`noise`"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A minimal valid C plugin; each broken variant `#define`s one thing differently.
const TEMPLATE: &str = r#"
#include "krigopt_plugin.h"
#include <string.h>
#include <stdlib.h>
#ifdef STRICT_THREAD
#include <pthread.h>
#endif
#ifndef TABLE_SIZE
#define TABLE_SIZE sizeof(krigopt_plugin_v1)
#endif
#ifndef TABLE_MAJOR
#define TABLE_MAJOR KRIGOPT_ABI_MAJOR
#endif
#ifndef PLUGIN_NAME
#define PLUGIN_NAME "tiny"
#endif
#ifndef FLAGS
#define FLAGS (KRIGOPT_FLAG_INSTANCE_SEND | KRIGOPT_FLAG_INSTANCES_PARALLEL)
#endif
#ifndef DESCRIPTION_JSON
#define DESCRIPTION_JSON "{\"inputs\":[{\"name\":\"a\",\"lower\":0,\"upper\":1}],\"outputs\":[{\"name\":\"y\"}]}"
#endif
#ifndef ENTRY_NAME
#define ENTRY_NAME krigopt_plugin_entry_v1
#endif

struct krigopt_instance {
#ifdef STRICT_THREAD
    pthread_t owner;
#endif
    int calls;
};

static void put(char *err, int64_t cap, const char *msg) {
    int64_t n = (int64_t)strlen(msg);
    if (err == NULL || cap <= 0) return;
    if (n > cap - 1) n = cap - 1;
    memcpy(err, msg, (size_t)n);
    err[n] = '\0';
}

static int64_t tiny_describe(const char *config, char *buf, int64_t cap) {
    (void)config;
    int64_t n = (int64_t)strlen(DESCRIPTION_JSON) + 1;
    if (buf != NULL && cap >= n) memcpy(buf, DESCRIPTION_JSON, (size_t)n);
    return n;
}

static int32_t tiny_create(const char *config, uint64_t seed, krigopt_instance **out, char *err,
                           int64_t err_cap) {
    (void)config; (void)seed; (void)err; (void)err_cap;
    krigopt_instance *i = (krigopt_instance *)calloc(1, sizeof *i);
    if (i == NULL) return KRIGOPT_FATAL;
#ifdef STRICT_THREAD
    i->owner = pthread_self();
#endif
    *out = i;
    return KRIGOPT_OK;
}

static void tiny_destroy(krigopt_instance *i) { free(i); }

static int32_t tiny_evaluate(krigopt_instance *i, const double *x, int32_t n_in, uint64_t seed,
                             double *y, int32_t n_out, char *err, int64_t err_cap) {
    (void)seed;
    if (n_in != 1 || n_out != 1) { put(err, err_cap, "sizes"); return KRIGOPT_BAD_ARGUMENT; }
#ifdef STRICT_THREAD
    if (!pthread_equal(i->owner, pthread_self())) {
        put(err, err_cap, "called from a thread other than the creating one");
        return KRIGOPT_FATAL;
    }
#endif
#ifdef EVAL_RETURNS
    put(err, err_cap, "tiny says no");
    return EVAL_RETURNS;
#endif
    i->calls++;
    y[0] = 2.0 * x[0];
    return KRIGOPT_OK;
}

static const krigopt_plugin_v1 TABLE = {
    TABLE_SIZE, TABLE_MAJOR, KRIGOPT_ABI_MINOR, FLAGS,
    PLUGIN_NAME, "1.2.3", "a tiny test plugin",
    tiny_describe, tiny_create, tiny_destroy, tiny_evaluate, NULL, NULL,
};

int32_t ENTRY_NAME(const krigopt_host *host, const krigopt_plugin_v1 **out);
int32_t ENTRY_NAME(const krigopt_host *host, const krigopt_plugin_v1 **out) {
    if (host == NULL || out == NULL) return KRIGOPT_BAD_ARGUMENT;
#ifdef ENTRY_INCOMPATIBLE
    return KRIGOPT_INCOMPATIBLE;
#endif
    *out = &TABLE;
    return KRIGOPT_OK;
}
"#;

/// Compiles TEMPLATE with `defines` prepended into `dir/file`.
fn tiny(dir: &Path, file: &str, defines: &str) -> Option<PathBuf> {
    common::compile_c_plugin(dir, file, &format!("{defines}\n{TEMPLATE}"))
}

fn load_err(path: &Path) -> (PluginError, String) {
    let e = plugin::load(path).expect_err("loading should fail");
    let msg = e.to_string();
    assert!(
        msg.contains(&path.display().to_string()),
        "message does not name the file: {msg}"
    );
    (e, msg)
}

#[test]
fn broken_libraries_get_clear_errors() {
    let dir = common::scratch_dir("broken");
    let dir = dir.canonicalize().unwrap();

    // The valid template works (so the failures below are the defines' doing).
    let Some(ok) = tiny(&dir, "libtiny_ok.so", "") else {
        return;
    };
    let lib = plugin::load(&ok).unwrap();
    assert_eq!(
        (lib.info().name.as_str(), lib.info().version.as_str()),
        ("tiny", "1.2.3")
    );
    let mut e = lib.factory("").unwrap().create().unwrap();
    assert_eq!(e.evaluate(&[0.25], 0), Ok(vec![0.5]));

    let p = tiny(
        &dir,
        "libtiny_noentry.so",
        "#define ENTRY_NAME krigopt_plugin_entry_v2",
    )
    .unwrap();
    let (e, msg) = load_err(&p);
    assert!(matches!(e, PluginError::NoEntry { .. }), "{e:?}");
    assert!(
        msg.contains("expected it to export the symbol `krigopt_plugin_entry_v1`"),
        "{msg}"
    );

    let p = tiny(&dir, "libtiny_major.so", "#define TABLE_MAJOR 2").unwrap();
    let (e, msg) = load_err(&p);
    assert!(matches!(e, PluginError::Incompatible { .. }), "{e:?}");
    assert!(
        msg.contains("expected ABI major 1, found a table with ABI major 2"),
        "{msg}"
    );

    let p = tiny(&dir, "libtiny_incompat.so", "#define ENTRY_INCOMPATIBLE 1").unwrap();
    let (_, msg) = load_err(&p);
    assert!(
        msg.contains("KRIGOPT_INCOMPATIBLE") && msg.contains("expected"),
        "{msg}"
    );

    let p = tiny(&dir, "libtiny_small.so", "#define TABLE_SIZE 40").unwrap();
    let (e, msg) = load_err(&p);
    assert!(matches!(e, PluginError::InvalidTable { .. }), "{e:?}");
    assert!(
        msg.contains(&format!(
            "struct_size is 40 bytes, expected at least {KRIGOPT_PLUGIN_V1_0_SIZE}"
        )),
        "{msg}"
    );

    let p = tiny(&dir, "libtiny_nullname.so", "#define PLUGIN_NAME NULL").unwrap();
    let (_, msg) = load_err(&p);
    assert!(
        msg.contains("`name` is NULL, expected a static UTF-8 string"),
        "{msg}"
    );

    let p = tiny(&dir, "libtiny_utf8.so", "#define PLUGIN_NAME \"bad\\xff\"").unwrap();
    let (_, msg) = load_err(&p);
    assert!(msg.contains("`name` is not valid UTF-8"), "{msg}");

    let p = tiny(
        &dir,
        "libtiny_json.so",
        "#define DESCRIPTION_JSON \"{not json\"",
    )
    .unwrap();
    let lib = plugin::load(&p).unwrap();
    let e = lib.factory("").unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, PluginError::InvalidDescription { .. }), "{e:?}");
    assert!(msg.contains(&p.display().to_string()), "{msg}");
    assert!(
        msg.contains("not JSON") && msg.contains("{not json"),
        "{msg}"
    );

    let p = tiny(
        &dir,
        "libtiny_noout.so",
        r#"#define DESCRIPTION_JSON "{\"inputs\":[{\"name\":\"a\",\"lower\":0,\"upper\":1}],\"outputs\":[]}""#,
    )
    .unwrap();
    let msg = plugin::load(&p)
        .unwrap()
        .describe("")
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("`outputs` is empty, expected at least the objective"),
        "{msg}"
    );

    let not_a_plugin = dir.join("libnothing.so");
    std::fs::write(&not_a_plugin, b"this is not an ELF file").unwrap();
    let (e, _) = load_err(&not_a_plugin);
    assert!(matches!(e, PluginError::Load { .. }), "{e:?}");

    let e = plugin::load(&dir.join("libmissing.so")).unwrap_err();
    assert!(matches!(e, PluginError::NoSuchFile { .. }), "{e:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn evaluate_status_codes_are_mapped() {
    let dir = common::scratch_dir("codes");
    let cases = [
        (KRIGOPT_EVAL_FAILED, "EVAL_FAILED"),
        (KRIGOPT_BAD_ARGUMENT, "BAD_ARGUMENT"),
        (KRIGOPT_FATAL, "FATAL"),
        (42, "UNKNOWN"),
    ];
    for (code, tag) in cases {
        let file = format!("libtiny_code_{tag}.so");
        let Some(p) = tiny(&dir, &file, &format!("#define EVAL_RETURNS {code}")) else {
            return;
        };
        let factory = plugin::load(&p).unwrap().factory("").unwrap();
        let mut e = factory.new_evaluator().unwrap();
        let r = e.evaluate(&[0.5], 0);
        match (code, &r) {
            (KRIGOPT_EVAL_FAILED, Err(EvalError::Failed(m))) => assert_eq!(m, "tiny says no"),
            (KRIGOPT_BAD_ARGUMENT, Err(EvalError::Failed(m))) => {
                assert!(m.contains("rejected the arguments: tiny says no"), "{m}")
            }
            (KRIGOPT_FATAL, Err(EvalError::Fatal(m))) => assert!(m.contains("tiny says no"), "{m}"),
            (42, Err(EvalError::Fatal(m))) => assert!(m.contains("unknown status 42"), "{m}"),
            _ => panic!("code {code}: unexpected {r:?}"),
        }
        let recreated = matches!(r, Err(EvalError::Fatal(_)));
        let _ = e.evaluate(&[0.5], 0);
        assert_eq!(e.recreations(), u64::from(recreated), "code {code}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn plugins_without_send_stay_on_one_thread_and_run_serially() {
    let dir = common::scratch_dir("strict");
    let defines = "#define _POSIX_C_SOURCE 200809L\n#define STRICT_THREAD 1\n#define FLAGS 0u";
    let Some(p) = tiny(&dir, "libtiny_strict.so", defines) else {
        return;
    };
    let lib = plugin::load(&p).unwrap();
    assert!(lib.info().flag_names().is_empty());
    let factory = lib.factory("").unwrap();
    assert_eq!(factory.max_parallel(), 1);
    // Created here, evaluated on other threads: the host must keep the instance on its own
    // thread, or the plugin answers FATAL.
    let mut e = factory.create().unwrap();
    assert_eq!(e.evaluate(&[1.0], 0), Ok(vec![2.0]));
    let mut e = std::thread::spawn(move || {
        assert_eq!(e.evaluate(&[2.0], 0), Ok(vec![4.0]));
        e
    })
    .join()
    .unwrap();
    assert_eq!(e.evaluate(&[3.0], 0), Ok(vec![6.0]));
    drop(e);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The SDK's shims, called through the raw C table of the Rust testfns plugin.
#[test]
fn sdk_shims_enforce_the_abi() {
    use std::ffi::{c_char, CStr};
    let path = common::testfns_cdylib(false);
    // SAFETY: the test's own plugin; kept loaded (leaked) like the host does.
    let lib: &'static libloading::Library = Box::leak(Box::new(
        unsafe { libloading::Library::new(&path) }.unwrap(),
    ));
    let entry: EntryFn = *unsafe { lib.get::<EntryFn>(KRIGOPT_ENTRY_SYMBOL) }.unwrap();
    let mut table: *const KrigoptPluginV1 = std::ptr::null();
    unsafe {
        assert_eq!(entry(std::ptr::null(), &mut table), KRIGOPT_BAD_ARGUMENT);
        let wrong = KrigoptHost {
            struct_size: 12,
            abi_major: 2,
            abi_minor: 0,
        };
        assert_eq!(entry(&wrong, &mut table), KRIGOPT_INCOMPATIBLE);
        assert!(table.is_null());
        assert_eq!(entry(&KrigoptHost::current(), &mut table), KRIGOPT_OK);
    }
    let t = unsafe { *table };
    let (describe, create, destroy, evaluate) = (
        t.describe.unwrap(),
        t.create.unwrap(),
        t.destroy.unwrap(),
        t.evaluate.unwrap(),
    );

    // describe: size first, then the text; nothing written when it does not fit.
    let cfg = c"{\"function\":\"branin\"}";
    let mut buf = vec![0x55u8; 4096];
    let needed = unsafe { describe(cfg.as_ptr(), buf.as_mut_ptr().cast(), 10) };
    assert!(needed > 10);
    assert!(
        buf.iter().all(|&b| b == 0x55),
        "describe wrote into a too-small buffer"
    );
    let n = unsafe { describe(cfg.as_ptr(), buf.as_mut_ptr().cast(), needed) };
    assert_eq!(n, needed);
    let text = CStr::from_bytes_until_nul(&buf).unwrap().to_str().unwrap();
    assert_eq!(text.len() as i64 + 1, needed);
    assert!(text.contains("\"x2\""));
    let bad = c"{\"zzz\":1}";
    let n = unsafe { describe(bad.as_ptr(), buf.as_mut_ptr().cast(), 4096) };
    assert!(n < 0);
    let text = CStr::from_bytes_until_nul(&buf).unwrap().to_str().unwrap();
    assert!(
        text.contains("`zzz`") && -n == text.len() as i64 + 1,
        "{n}: {text}"
    );
    assert!(unsafe { describe(std::ptr::null(), buf.as_mut_ptr().cast(), 4096) } < 0);

    // create: bad config → BAD_ARGUMENT, message truncated to the capacity and terminated.
    let mut inst: *mut KrigoptInstance = std::ptr::null_mut();
    let mut err = [0x55u8; 16];
    let code = unsafe { create(bad.as_ptr(), 0, &mut inst, err.as_mut_ptr().cast(), 8) };
    assert_eq!(code, KRIGOPT_BAD_ARGUMENT);
    assert!(inst.is_null());
    assert_eq!(err[7], 0);
    assert_eq!(err[8], 0x55, "wrote past err_cap");
    assert_eq!(
        unsafe {
            create(
                cfg.as_ptr(),
                0,
                std::ptr::null_mut(),
                std::ptr::null_mut(),
                0,
            )
        },
        KRIGOPT_BAD_ARGUMENT
    );

    // evaluate: NULLs and wrong sizes are BAD_ARGUMENT; a panic poisons the instance.
    let panicky = c"{\"function\":\"sphere\",\"dim\":2,\"fault\":\"panic\",\"fault_x0_above\":0}";
    let code = unsafe { create(panicky.as_ptr(), 0, &mut inst, err.as_mut_ptr().cast(), 16) };
    assert_eq!(code, KRIGOPT_OK);
    let mut e = vec![0u8; 256];
    let (ep, cap) = (e.as_mut_ptr().cast::<c_char>(), e.len() as i64);
    let x = [-1.0, 3.0];
    let mut y = [f64::NAN];
    unsafe {
        assert_eq!(
            evaluate(inst, x.as_ptr(), 2, 0, y.as_mut_ptr(), 1, ep, cap),
            KRIGOPT_OK
        );
        assert_eq!(y[0], 10.0);
        assert_eq!(
            evaluate(inst, x.as_ptr(), 3, 0, y.as_mut_ptr(), 1, ep, cap),
            KRIGOPT_BAD_ARGUMENT
        );
        let m = CStr::from_ptr(ep).to_str().unwrap();
        assert!(m.contains("expected n_in = 2 and n_out = 1"), "{m}");
        assert_eq!(
            evaluate(inst, std::ptr::null(), 2, 0, y.as_mut_ptr(), 1, ep, cap),
            KRIGOPT_BAD_ARGUMENT
        );
        assert_eq!(
            evaluate(
                std::ptr::null_mut(),
                x.as_ptr(),
                2,
                0,
                y.as_mut_ptr(),
                1,
                ep,
                cap
            ),
            KRIGOPT_BAD_ARGUMENT
        );
        let hot = [1.0, 0.0];
        assert_eq!(
            evaluate(inst, hot.as_ptr(), 2, 0, y.as_mut_ptr(), 1, ep, cap),
            KRIGOPT_FATAL
        );
        let m = CStr::from_ptr(ep).to_str().unwrap();
        assert!(
            m.starts_with("panic in evaluate: testfns: requested panic"),
            "{m}"
        );
        assert_eq!(
            evaluate(inst, x.as_ptr(), 2, 0, y.as_mut_ptr(), 1, ep, cap),
            KRIGOPT_FATAL
        );
        let m = CStr::from_ptr(ep).to_str().unwrap();
        assert!(
            m.contains("instance unusable after an earlier error"),
            "{m}"
        );
        destroy(inst);
        destroy(std::ptr::null_mut());
    }
}
