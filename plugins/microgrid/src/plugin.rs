//! The krigopt plugin (docs/plugin-abi.md) built on the `krigopt-plugin` SDK: the cdylib of this
//! crate, `libkrigopt_microgrid.so`, exports `krigopt_plugin_entry_v1`.
//!
//! - describe → the problem description of [`Config::describe`] (inputs Kp, Ki, Kd[, lambda,
//!   mu] with bounds, outputs J, ise, isu, max_abs_df, unstable, stochastic, run_defaults
//!   150/50/10, the effective config).
//! - create → parse and validate the config (unknown keys are an error naming the key).
//! - evaluate → one realization with the evaluation's seed ([`crate::simulate`]). A blown-up
//!   run is a value, not a failure: J = `unstable_penalty`, `unstable` = 1, as docs/microgrid.md
//!   specifies. Invalid x (an order outside [0, 2], non-finite) is `EvalFailure::Failed`.
//! - evaluate_batch (ABI 1.1) → the jobs grouped by x (bit for bit); each group is one model and
//!   its seeds run together in SIMD lanes ([`crate::simulate_many_model`]), which gives each seed
//!   exactly what evaluate gives it. A trial's replicates are one group.
//! - trace (ABI 1.1) → one realization with the signals of [`crate::TRACE_COLUMNS`] streamed to
//!   the host at every `every`-th accepted step (one sample per step, dt = 0.01 s by default; the
//!   first is t = 0), the same run as [`crate::simulate_traced`]; `y` is evaluate's.
//!
//! Flags: INSTANCE_SEND | INSTANCES_PARALLEL (instances hold only their config; the simulation
//! has no global state) | STOCHASTIC.

use std::ffi::CStr;

use krigopt_plugin::{
    export_plugin, Description, EvalFailure, Input, Job, Plugin, RunDefaults, TraceSink, TraceSpec,
    KRIGOPT_FLAG_INSTANCES_PARALLEL, KRIGOPT_FLAG_INSTANCE_SEND, KRIGOPT_FLAG_STOCHASTIC,
};

use crate::sim::{Aux, Model, Sink};
use crate::{Config, OUTPUT_NAMES, TRACE_COLUMNS};

/// A plugin instance: the validated configuration.
pub struct Microgrid {
    cfg: Config,
}

impl Microgrid {
    /// The instance's configuration.
    pub fn config(&self) -> &Config {
        &self.cfg
    }
}

/// The SDK's typed description of a config (the same document as [`Config::describe`]).
pub fn description(cfg: &Config) -> Description {
    let doc = cfg.describe();
    let inputs = cfg
        .input_names()
        .iter()
        .enumerate()
        .map(|(i, &name)| {
            let lo = doc["inputs"][i]["lower"].as_f64().unwrap_or(f64::NAN);
            let hi = doc["inputs"][i]["upper"].as_f64().unwrap_or(f64::NAN);
            Input::new(name, lo, hi)
        })
        .collect();
    Description::new(inputs, OUTPUT_NAMES.iter().map(|s| s.to_string()).collect())
        .with_stochastic(cfg.noise)
        .with_run_defaults(RunDefaults {
            budget: Some(150),
            initial: Some(50),
            repeats: Some(10),
        })
        .with_config(cfg.to_json_value())
        .with_traces(
            TRACE_COLUMNS
                .iter()
                .map(|(name, unit)| TraceSpec::new(*name, *unit))
                .collect(),
        )
}

/// Streams the lane-0 signals of a traced run to the host, one row of [`TRACE_COLUMNS`] per
/// kept step. A refused row (the host stopped the trace) is kept, and no row goes after it.
struct RowSink<'s, 'a> {
    every: usize,
    sink: &'s mut TraceSink<'a>,
    refused: Option<EvalFailure>,
}

impl Sink for RowSink<'_, '_> {
    const ACTIVE: bool = true;
    fn record(&mut self, step: usize, t: f64, df: f64, aux: &Aux<1>, on: bool) {
        if step % self.every != 0 || self.refused.is_some() {
            return;
        }
        let row = [
            t,
            df,
            aux.u[0],
            aux.p_fc[0],
            aux.p_deg[0],
            aux.p_fess[0],
            aux.p_bess[0],
            if on { 1.0 } else { 0.0 },
            aux.dp[0],
            aux.p_w_in[0],
            aux.p_wtg[0],
            aux.p_pv[0],
            aux.p_l[0],
        ];
        if let Err(e) = self.sink.row(&row) {
            self.refused = Some(e);
        }
    }
}

fn write_outputs(y: &mut [f64], out: &crate::Outputs) {
    for (dst, v) in y.iter_mut().zip(out.to_array()) {
        *dst = v;
    }
}

impl Plugin for Microgrid {
    const NAME: &'static CStr = c"microgrid";
    const VERSION: &'static CStr = krigopt_plugin::pkg_version!();
    const DESCRIPTION: &'static CStr =
        c"isolated AC microgrid with PID/FOPID frequency control (Pan & Das 2015), cost J of eq. 9";
    const FLAGS: u32 =
        KRIGOPT_FLAG_INSTANCE_SEND | KRIGOPT_FLAG_INSTANCES_PARALLEL | KRIGOPT_FLAG_STOCHASTIC;
    // Replicates in SIMD lanes, and the traced run.
    const BATCH: bool = true;
    const TRACE: bool = true;

    fn describe(config: &str) -> Result<Description, String> {
        let cfg = Config::from_json_str(config).map_err(|e| e.to_string())?;
        Ok(description(&cfg))
    }

    fn create(config: &str, _seed: u64) -> Result<Self, String> {
        let cfg = Config::from_json_str(config).map_err(|e| e.to_string())?;
        Ok(Microgrid { cfg })
    }

    fn evaluate(&mut self, x: &[f64], seed: u64, y: &mut [f64]) -> Result<(), EvalFailure> {
        let model = Model::new(&self.cfg, x).map_err(|e| EvalFailure::Failed(e.to_string()))?;
        let out = crate::simulate_many_model(&model, &[seed]);
        let values = out
            .first()
            .map(|o| o.to_array())
            .ok_or_else(|| EvalFailure::Fatal("no output".into()))?;
        for (dst, v) in y.iter_mut().zip(values) {
            *dst = v;
        }
        Ok(())
    }

    fn evaluate_batch(&mut self, jobs: &mut [Job<'_>]) -> Vec<Result<(), EvalFailure>> {
        let mut results: Vec<Result<(), EvalFailure>> = (0..jobs.len()).map(|_| Ok(())).collect();
        // Groups of jobs with the same x (bit for bit), in order of first appearance.
        let mut groups: Vec<Vec<usize>> = Vec::new();
        for k in 0..jobs.len() {
            let same = |g: &Vec<usize>| {
                let x0 = jobs[g[0]].x;
                x0.len() == jobs[k].x.len()
                    && x0
                        .iter()
                        .zip(jobs[k].x)
                        .all(|(a, b)| a.to_bits() == b.to_bits())
            };
            match groups.iter_mut().find(|g| same(g)) {
                Some(g) => g.push(k),
                None => groups.push(vec![k]),
            }
        }
        for g in groups {
            match Model::new(&self.cfg, jobs[g[0]].x) {
                Err(e) => {
                    for &k in &g {
                        results[k] = Err(EvalFailure::Failed(e.to_string()));
                    }
                }
                Ok(model) => {
                    let seeds: Vec<u64> = g.iter().map(|&k| jobs[k].seed).collect();
                    let outs = crate::simulate_many_model(&model, &seeds);
                    for (&k, out) in g.iter().zip(&outs) {
                        write_outputs(jobs[k].y, out);
                    }
                }
            }
        }
        results
    }

    fn trace(
        &mut self,
        x: &[f64],
        seed: u64,
        every: usize,
        sink: &mut TraceSink<'_>,
        y: &mut [f64],
    ) -> Result<(), EvalFailure> {
        let model = Model::new(&self.cfg, x).map_err(|e| EvalFailure::Failed(e.to_string()))?;
        let mut rows = RowSink {
            every: every.max(1),
            sink,
            refused: None,
        };
        let out = crate::sim::run::<1, RowSink>(&model, &[seed], &mut rows)[0];
        if let Some(e) = rows.refused {
            return Err(e);
        }
        write_outputs(y, &out);
        Ok(())
    }
}

export_plugin!(Microgrid);

#[cfg(test)]
mod tests {
    use super::*;
    use krigopt_plugin::ffi::{KrigoptHost, KrigoptInstance, KrigoptPluginV1};
    use krigopt_plugin::{Job, TraceSink};
    use krigopt_plugin::{KRIGOPT_BAD_ARGUMENT, KRIGOPT_EVAL_FAILED, KRIGOPT_OK};

    #[test]
    fn trait_describe_matches_config_describe() {
        let d = Microgrid::describe("").unwrap();
        assert_eq!(d.to_value(), Config::default().describe());
        let err = Microgrid::describe(r#"{"Tfc": 1}"#).unwrap_err();
        assert!(err.contains("Tfc") && err.contains("T_fc"), "{err}");
    }

    #[test]
    fn trait_evaluate_equals_simulate() {
        let mut p = Microgrid::create(r#"{"controller": "pid"}"#, 0).unwrap();
        let x = [3.712, 1.391, 0.333];
        let mut y = [f64::NAN; 5];
        p.evaluate(&x, 17, &mut y).unwrap();
        let o = crate::simulate(p.config(), &x, 17).unwrap();
        assert_eq!(y, o.to_array());
        let bad = p.evaluate(&[f64::NAN, 0.0, 0.0], 1, &mut y);
        assert!(matches!(bad, Err(EvalFailure::Failed(_))));
    }

    /// A trial's replicates plus a second point and an invalid one in one batch: each job's y is
    /// bit for bit what one `simulate` call with its seed gives, and the invalid job fails with
    /// evaluate's message while the others succeed.
    #[test]
    fn batch_is_bit_identical_to_one_call_per_seed() {
        let cfg_text = r#"{"controller":"fopid","t_end":30,"t_cost":5}"#;
        let mut p = Microgrid::create(cfg_text, 0).unwrap();
        let cfg = p.config().clone();
        let x = [1.2, 0.8, 0.3, 0.9, 0.7];
        let x2 = [2.0, 0.4, 0.1, 1.1, 0.5];
        let bad = [1.0, 1.0, 1.0, 2.5, 0.5];
        // Ten replicates of x (more than two SIMD batches), x2 in between, the bad point last.
        let mut specs: Vec<(&[f64], u64)> = (0..10u64).map(|r| (&x[..], 1000 + 7 * r)).collect();
        specs.insert(3, (&x2[..], 5));
        specs.push((&bad[..], 9));
        let mut ys = vec![[f64::NAN; 5]; specs.len()];
        let mut jobs: Vec<Job<'_>> = specs
            .iter()
            .zip(ys.iter_mut())
            .map(|(&(x, seed), y)| Job { x, seed, y })
            .collect();
        let results = p.evaluate_batch(&mut jobs);
        assert_eq!(results.len(), specs.len());
        let mut single = [f64::NAN; 5];
        let bad_msg = p.evaluate(&bad, 9, &mut single).unwrap_err();
        for (k, (&(xk, seed), r)) in specs.iter().zip(&results).enumerate() {
            if xk == bad {
                assert_eq!(r, &Err(bad_msg.clone()), "job {k}");
                assert!(ys[k].iter().all(|v| v.is_nan()));
                continue;
            }
            assert_eq!(r, &Ok(()), "job {k}");
            let want = crate::simulate(&cfg, xk, seed).unwrap().to_array();
            assert_eq!(ys[k].map(f64::to_bits), want.map(f64::to_bits), "job {k}");
        }
        // The replicates differ from each other (the seeds matter), so the check is not vacuous.
        assert_ne!(ys[0][0].to_bits(), ys[1][0].to_bits());
    }

    /// The plugin's trace is the run of `simulate_traced`: every declared column, by name, equals
    /// the matching field of the Trace struct, at the same decimation, and y is evaluate's.
    #[test]
    fn trace_agrees_with_simulate_traced() {
        let cfg_text = r#"{"controller":"pid","t_end":20,"t_cost":5}"#;
        let mut p = Microgrid::create(cfg_text, 0).unwrap();
        let cfg = p.config().clone();
        let x = [3.712, 1.391, 0.333];
        let d = Microgrid::describe(cfg_text).unwrap();
        let names: Vec<&str> = d.traces.iter().map(|t| t.name.as_str()).collect();
        assert_eq!(
            &names[..8],
            ["t", "df", "u", "p_fc", "p_deg", "p_fess", "p_bess", "switch"]
        );
        let mut rows: Vec<Vec<f64>> = Vec::new();
        let mut collect = |r: &[f64]| {
            rows.push(r.to_vec());
            true
        };
        let mut sink = TraceSink::new(names.len(), &mut collect);
        let mut y = [f64::NAN; 5];
        p.trace(&x, 21, 7, &mut sink, &mut y).unwrap();
        let want = crate::simulate_traced(&cfg, &x, 21, 7).unwrap();
        assert_eq!(y, want.outputs.to_array());
        assert_eq!(y, crate::simulate(&cfg, &x, 21).unwrap().to_array());
        assert_eq!(rows.len(), want.t.len());
        assert!(rows.len() > 200, "{} rows", rows.len());
        let field = |name: &str| -> &Vec<f64> {
            match name {
                "t" => &want.t,
                "df" => &want.df,
                "u" => &want.u,
                "p_fc" => &want.p_fc,
                "p_deg" => &want.p_deg,
                "p_fess" => &want.p_fess,
                "p_bess" => &want.p_bess,
                "switch" => &want.switch_on,
                "dp" => &want.dp,
                "p_w_in" => &want.p_w_in,
                "p_wtg" => &want.p_wtg,
                "p_pv" => &want.p_pv,
                "p_l" => &want.p_l,
                other => panic!("undeclared column {other}"),
            }
        };
        for (c, name) in names.iter().enumerate() {
            let col: Vec<f64> = rows.iter().map(|r| r[c]).collect();
            assert_eq!(&col, field(name), "column {name}");
        }
        assert_eq!(rows[1][0], 0.07, "every = 7 keeps every 7th 0.01 s step");
        // The host stopping the trace ends it with an error, not with a partial Ok.
        let mut n = 0;
        let mut stop = |_: &[f64]| {
            n += 1;
            n < 3
        };
        let mut sink = TraceSink::new(names.len(), &mut stop);
        let r = p.trace(&x, 21, 1, &mut sink, &mut y);
        assert!(matches!(r, Err(EvalFailure::Failed(m)) if m.contains("stopped")));
    }

    /// The exported C entry point, called in-process through the function table.
    #[test]
    fn c_abi_round_trip() {
        let host = KrigoptHost::current();
        let mut table: *const KrigoptPluginV1 = std::ptr::null();
        // SAFETY: valid host and out pointers.
        let rc = unsafe { krigopt_plugin_entry_v1(&host, &mut table) };
        assert_eq!(rc, KRIGOPT_OK);
        // SAFETY: the entry returned OK, so `table` points to the static table.
        let t = unsafe { &*table };
        assert_eq!(
            t.flags,
            KRIGOPT_FLAG_INSTANCE_SEND | KRIGOPT_FLAG_INSTANCES_PARALLEL | KRIGOPT_FLAG_STOCHASTIC
        );
        // SAFETY: static NUL-terminated strings.
        assert_eq!(unsafe { CStr::from_ptr(t.name) }, c"microgrid");

        let cfg = c"{\"controller\":\"pid\"}";
        let mut buf = vec![0 as std::ffi::c_char; 1 << 16];
        // SAFETY: valid config string and buffer of the stated capacity.
        let need =
            unsafe { (t.describe.unwrap())(cfg.as_ptr(), buf.as_mut_ptr(), buf.len() as i64) };
        assert!(need > 0 && (need as usize) <= buf.len());
        // SAFETY: describe NUL-terminated the buffer.
        let text = unsafe { CStr::from_ptr(buf.as_ptr()) }.to_str().unwrap();
        let doc: serde_json::Value = serde_json::from_str(text).unwrap();
        assert_eq!(doc["inputs"].as_array().unwrap().len(), 3);

        let mut inst: *mut KrigoptInstance = std::ptr::null_mut();
        let mut err = [0 as std::ffi::c_char; 256];
        // SAFETY: valid pointers and capacities.
        let rc = unsafe { (t.create.unwrap())(cfg.as_ptr(), 0, &mut inst, err.as_mut_ptr(), 256) };
        assert_eq!(rc, KRIGOPT_OK);
        let x = [3.712, 1.391, 0.333];
        let mut y = [f64::NAN; 5];
        // SAFETY: a live instance, x and y of the described sizes.
        let rc = unsafe {
            (t.evaluate.unwrap())(
                inst,
                x.as_ptr(),
                3,
                5,
                y.as_mut_ptr(),
                5,
                err.as_mut_ptr(),
                256,
            )
        };
        assert_eq!(rc, KRIGOPT_OK);
        let cfg_rust = Config::from_json_str("{\"controller\":\"pid\"}").unwrap();
        assert_eq!(y, crate::simulate(&cfg_rust, &x, 5).unwrap().to_array());
        // Wrong n_in is refused by the shim.
        // SAFETY: as above.
        let rc = unsafe {
            (t.evaluate.unwrap())(
                inst,
                x.as_ptr(),
                2,
                5,
                y.as_mut_ptr(),
                5,
                err.as_mut_ptr(),
                256,
            )
        };
        assert_eq!(rc, KRIGOPT_BAD_ARGUMENT);
        // An order outside [0, 2] (FOPID) is a failed evaluation, not a crash.
        let fo = c"{}";
        let mut inst2: *mut KrigoptInstance = std::ptr::null_mut();
        // SAFETY: as above.
        let rc = unsafe { (t.create.unwrap())(fo.as_ptr(), 0, &mut inst2, err.as_mut_ptr(), 256) };
        assert_eq!(rc, KRIGOPT_OK);
        let xf = [1.0, 1.0, 1.0, 2.5, 0.5];
        let mut yf = [f64::NAN; 5];
        // SAFETY: as above.
        let rc = unsafe {
            (t.evaluate.unwrap())(
                inst2,
                xf.as_ptr(),
                5,
                1,
                yf.as_mut_ptr(),
                5,
                err.as_mut_ptr(),
                256,
            )
        };
        assert_eq!(rc, KRIGOPT_EVAL_FAILED);
        // SAFETY: instances created above, destroyed once.
        unsafe {
            (t.destroy.unwrap())(inst);
            (t.destroy.unwrap())(inst2);
        }
    }
}
