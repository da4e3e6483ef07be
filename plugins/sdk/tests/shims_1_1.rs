//! A plugin that implements both ABI 1.1 methods, called through its C table in-process: the
//! batch entry equals single calls bit for bit, traces stream through the host's sink with
//! `every` decimation, the sink can stop a trace, and a 1.0 host sees none of it.

use krigopt_plugin::ffi::*;
use krigopt_plugin::{
    export_plugin, Description, EvalFailure, Input, Job, Plugin, TraceSink, TraceSpec,
};
use std::ffi::{c_char, c_void, CStr};

/// y = a·b + seed/1000, and seed mod 7 as an observation; seed 13 has no value.
struct Ramp;

fn value(x: &[f64], seed: u64) -> Result<[f64; 2], EvalFailure> {
    if seed == 13 {
        return Err(EvalFailure::Failed(format!("no value for seed {seed}")));
    }
    Ok([x[0] * x[1] + seed as f64 / 1000.0, (seed % 7) as f64])
}

impl Plugin for Ramp {
    const NAME: &'static CStr = c"ramp";
    const VERSION: &'static CStr = krigopt_plugin::pkg_version!();
    const DESCRIPTION: &'static CStr = c"a plugin with batches and traces";
    const BATCH: bool = true;
    const TRACE: bool = true;

    fn describe(_: &str) -> Result<Description, String> {
        Ok(Description::new(
            vec![Input::new("a", 0.0, 1.0), Input::new("b", 0.0, 1.0)],
            vec!["y".into(), "seed_mod_7".into()],
        )
        .with_traces(vec![
            TraceSpec::new("t", Some("s")),
            TraceSpec::new("v", None),
        ]))
    }

    fn create(_: &str, _: u64) -> Result<Self, String> {
        Ok(Ramp)
    }

    fn evaluate(&mut self, x: &[f64], seed: u64, y: &mut [f64]) -> Result<(), EvalFailure> {
        y.copy_from_slice(&value(x, seed)?);
        Ok(())
    }

    /// All products first, then the seed terms: another order of work, the same arithmetic
    /// per job, as a lane-parallel simulator would do.
    fn evaluate_batch(&mut self, jobs: &mut [Job<'_>]) -> Vec<Result<(), EvalFailure>> {
        let products: Vec<f64> = jobs.iter().map(|j| j.x[0] * j.x[1]).collect();
        jobs.iter_mut()
            .zip(products)
            .map(|(j, p)| {
                if j.seed == 13 {
                    return Err(EvalFailure::Failed(format!("no value for seed {}", j.seed)));
                }
                j.y[0] = p + j.seed as f64 / 1000.0;
                j.y[1] = (j.seed % 7) as f64;
                Ok(())
            })
            .collect()
    }

    /// Samples k = 0..=10 at t = k/10 of v = a·k + b; seed 99 panics half-way.
    fn trace(
        &mut self,
        x: &[f64],
        seed: u64,
        every: usize,
        sink: &mut TraceSink<'_>,
        y: &mut [f64],
    ) -> Result<(), EvalFailure> {
        for k in (0..=10usize).step_by(every) {
            if seed == 99 && k >= 5 {
                panic!("trace exploded at k = {k}");
            }
            sink.row(&[k as f64 / 10.0, x[0] * k as f64 + x[1]])?;
        }
        self.evaluate(x, seed, y)
    }
}

export_plugin!(Ramp);

fn table(minor: u32) -> KrigoptPluginV1 {
    let mut t: *const KrigoptPluginV1 = std::ptr::null();
    let host = KrigoptHost::with_minor(minor);
    assert_eq!(
        unsafe { krigopt_plugin_entry_v1(&host, &mut t) },
        KRIGOPT_OK
    );
    unsafe { *t }
}

fn text(buf: &[u8]) -> &str {
    CStr::from_bytes_until_nul(buf).unwrap().to_str().unwrap()
}

fn describe_json(t: &KrigoptPluginV1) -> serde_json::Value {
    let describe = t.describe.unwrap();
    let mut buf = vec![0u8; 4096];
    let n = unsafe { describe(c"".as_ptr(), buf.as_mut_ptr().cast(), 4096) };
    assert!(n > 0);
    serde_json::from_str(text(&buf)).unwrap()
}

struct Inst {
    t: KrigoptPluginV1,
    ptr: *mut KrigoptInstance,
}

impl Inst {
    fn new() -> Self {
        let t = table(1);
        let mut ptr: *mut KrigoptInstance = std::ptr::null_mut();
        let mut err = [0u8; 64];
        let code =
            unsafe { (t.create.unwrap())(c"".as_ptr(), 0, &mut ptr, err.as_mut_ptr().cast(), 64) };
        assert_eq!(code, KRIGOPT_OK);
        Inst { t, ptr }
    }

    fn single(&self, x: &[f64], seed: u64) -> (i32, [f64; 2]) {
        let mut y = [f64::NAN; 2];
        let mut err = [0u8; 64];
        let code = unsafe {
            (self.t.evaluate.unwrap())(
                self.ptr,
                x.as_ptr(),
                2,
                seed,
                y.as_mut_ptr(),
                2,
                err.as_mut_ptr().cast(),
                64,
            )
        };
        (code, y)
    }
}

impl Drop for Inst {
    fn drop(&mut self) {
        unsafe { (self.t.destroy.unwrap())(self.ptr) };
    }
}

#[test]
fn a_1_0_host_sees_a_1_0_plugin() {
    let t1 = table(1);
    let t0 = table(0);
    assert_eq!(
        describe_json(&t1)["traces"],
        serde_json::json!([{"name": "t", "unit": "s"}, {"name": "v"}])
    );
    let d0 = describe_json(&t0);
    assert!(d0.get("traces").is_none(), "{d0}");
    assert_eq!(d0["inputs"], describe_json(&t1)["inputs"]);
    assert_eq!(t0.struct_size as usize, KRIGOPT_PLUGIN_V1_0_SIZE);
    assert!(t0.evaluate_batch.is_none() && t0.trace.is_none());
}

#[test]
fn batch_is_bit_identical_to_single_calls_with_per_job_failures() {
    let inst = Inst::new();
    let batch = inst.t.evaluate_batch.unwrap();
    let seeds = [0u64, 5, 13, 1_000_003, 42];
    let n = seeds.len();
    let x: Vec<f64> = (0..n)
        .flat_map(|j| [0.1 + 0.17 * j as f64, 0.3 + 0.11 * j as f64])
        .collect();
    let mut y = vec![f64::NAN; 2 * n];
    let mut status = vec![-1i32; n];
    let mut errs = vec![0u8; 64 * n];
    let code = unsafe {
        batch(
            inst.ptr,
            n as i64,
            x.as_ptr(),
            2,
            seeds.as_ptr(),
            y.as_mut_ptr(),
            2,
            status.as_mut_ptr(),
            errs.as_mut_ptr().cast(),
            64,
        )
    };
    assert_eq!(code, KRIGOPT_OK);
    for j in 0..n {
        let (c, ys) = inst.single(&x[2 * j..2 * j + 2], seeds[j]);
        assert_eq!(status[j], c, "job {j}");
        if c == KRIGOPT_OK {
            assert_eq!(ys[0].to_bits(), y[2 * j].to_bits(), "job {j}");
            assert_eq!(ys[1].to_bits(), y[2 * j + 1].to_bits(), "job {j}");
        }
    }
    assert_eq!(status[2], KRIGOPT_EVAL_FAILED);
    assert_eq!(text(&errs[128..192]), "no value for seed 13");
    assert!(y[4].is_nan() && y[5].is_nan());
    assert_eq!(
        text(&errs[0..64]),
        "",
        "no message for a job that succeeded"
    );
}

/// Collects rows for the C sink; stops with `stop_code` once `limit` rows are in.
struct Rows {
    rows: Vec<Vec<f64>>,
    limit: usize,
    stop_code: i32,
}

unsafe extern "C" fn collect(ctx: *mut c_void, row: *const f64, n: i32) -> i32 {
    let rows = unsafe { &mut *ctx.cast::<Rows>() };
    if rows.rows.len() >= rows.limit {
        return rows.stop_code;
    }
    rows.rows
        .push(unsafe { std::slice::from_raw_parts(row, n as usize) }.to_vec());
    KRIGOPT_OK
}

fn run_trace(
    inst: &Inst,
    seed: u64,
    every: i64,
    n_traces: i32,
    rows: &mut Rows,
) -> (i32, [f64; 2], String) {
    let x = [0.5, 0.25];
    let mut y = [f64::NAN; 2];
    let mut err = vec![0u8; 128];
    let code = unsafe {
        (inst.t.trace.unwrap())(
            inst.ptr,
            x.as_ptr(),
            2,
            seed,
            every,
            Some(collect),
            (rows as *mut Rows).cast(),
            n_traces,
            y.as_mut_ptr(),
            2,
            err.as_mut_ptr().cast::<c_char>(),
            128,
        )
    };
    (code, y, text(&err).to_owned())
}

#[test]
fn traces_stream_through_the_sink_with_decimation() {
    let inst = Inst::new();
    let mut rows = Rows {
        rows: Vec::new(),
        limit: usize::MAX,
        stop_code: 0,
    };
    let (code, y, _) = run_trace(&inst, 4, 1, 2, &mut rows);
    assert_eq!(code, KRIGOPT_OK);
    assert_eq!(y, inst.single(&[0.5, 0.25], 4).1, "trace's y is evaluate's");
    assert_eq!(rows.rows.len(), 11);
    assert_eq!(rows.rows[10], [1.0, 0.5 * 10.0 + 0.25]);

    rows.rows.clear();
    let (code, _, _) = run_trace(&inst, 4, 3, 2, &mut rows);
    assert_eq!(code, KRIGOPT_OK);
    let t: Vec<f64> = rows.rows.iter().map(|r| r[0]).collect();
    assert_eq!(t, [0.0, 0.3, 0.6, 0.9]);

    // The host stops after two rows: trace returns the sink's code.
    let mut rows = Rows {
        rows: Vec::new(),
        limit: 2,
        stop_code: 77,
    };
    let (code, _, msg) = run_trace(&inst, 4, 1, 2, &mut rows);
    assert_eq!((code, rows.rows.len()), (77, 2));
    assert!(msg.contains("stopped"), "{msg}");

    // Wrong width and a bad `every` are refused before the plugin runs.
    let mut rows = Rows {
        rows: Vec::new(),
        limit: usize::MAX,
        stop_code: 0,
    };
    let (code, _, msg) = run_trace(&inst, 4, 1, 3, &mut rows);
    assert_eq!(code, KRIGOPT_BAD_ARGUMENT);
    assert!(msg.contains("n_traces = 2"), "{msg}");
    let (code, _, _) = run_trace(&inst, 4, 0, 2, &mut rows);
    assert_eq!(code, KRIGOPT_BAD_ARGUMENT);
    assert!(rows.rows.is_empty());
    // A failing evaluation fails its trace.
    let (code, _, msg) = run_trace(&inst, 13, 1, 2, &mut rows);
    assert_eq!(
        (code, msg.as_str()),
        (KRIGOPT_EVAL_FAILED, "no value for seed 13")
    );

    // A panic in trace is FATAL and poisons the instance.
    let (code, _, msg) = run_trace(&inst, 99, 1, 2, &mut rows);
    assert_eq!(code, KRIGOPT_FATAL);
    assert!(msg.starts_with("panic in trace: trace exploded"), "{msg}");
    assert_eq!(inst.single(&[0.5, 0.25], 4).0, KRIGOPT_FATAL);
}
