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
//!
//! Flags: INSTANCE_SEND | INSTANCES_PARALLEL (instances hold only their config; the simulation
//! has no global state) | STOCHASTIC.

use std::ffi::CStr;

use krigopt_plugin::{
    export_plugin, Description, EvalFailure, Input, Plugin, RunDefaults,
    KRIGOPT_FLAG_INSTANCES_PARALLEL, KRIGOPT_FLAG_INSTANCE_SEND, KRIGOPT_FLAG_STOCHASTIC,
};

use crate::sim::Model;
use crate::{Config, OUTPUT_NAMES};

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
}

impl Plugin for Microgrid {
    const NAME: &'static CStr = c"microgrid";
    const VERSION: &'static CStr = krigopt_plugin::pkg_version!();
    const DESCRIPTION: &'static CStr =
        c"isolated AC microgrid with PID/FOPID frequency control (Pan & Das 2015), cost J of eq. 9";
    const FLAGS: u32 =
        KRIGOPT_FLAG_INSTANCE_SEND | KRIGOPT_FLAG_INSTANCES_PARALLEL | KRIGOPT_FLAG_STOCHASTIC;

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
}

export_plugin!(Microgrid);

#[cfg(test)]
mod tests {
    use super::*;
    use krigopt_plugin::ffi::{KrigoptHost, KrigoptInstance, KrigoptPluginV1};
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
