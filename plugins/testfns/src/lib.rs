//! The analytic test functions of [`functions`], exported as a krigopt plugin.
//!
//! This crate is two things:
//!
//! 1. A re-export: [`functions`] is the `krigopt-functions` crate (branin, hartmann6, ackley,
//!    rastrigin, rosenbrock and sphere with their boxes and known minima), the model this plugin
//!    exports. The engine's `--builtin` evaluators use that crate directly, never this one: a
//!    plugin crate's rlib carries the exported `krigopt_plugin_entry_v1` symbol.
//! 2. A worked example of a plugin written with the `krigopt-plugin` SDK: the cdylib built from
//!    this crate (`libkrigopt_testfns.so`) exports the same functions through the C ABI. Read
//!    the [`TestFns`] impl below top to bottom; it is everything a plugin needs.
//!
//! # Config
//!
//! ```json
//! {"function": "branin", "dim": 5}
//! ```
//!
//! - `function`: one of `branin`, `hartmann6`, `ackley`, `rastrigin`, `rosenbrock`, `sphere`
//!   (default `branin`).
//! - `dim`: the dimension of ackley, rastrigin, rosenbrock, sphere (default 5). branin (2) and
//!   hartmann6 (6) accept only their own dimension.
//!
//! Test-only knobs, so a host can exercise its error handling against a real Rust plugin:
//!
//! - `fault`: `"panic"` (evaluate panics → `KRIGOPT_FATAL`), `"fatal"` (returns
//!   `EvalFailure::Fatal`), `"fail"` (returns `EvalFailure::Failed` → `KRIGOPT_EVAL_FAILED`),
//!   `"nan"` (writes NaN and returns OK), `"abort"` (aborts the process, as a segfaulting
//!   simulator would: only a host that isolates the plugin survives it).
//! - `fault_x0_above`: the fault happens only where `x[0] > fault_x0_above` (default: everywhere).
//! - `sleep_ms`: each evaluation first sleeps this long, as a slow simulator would (default 0).
//!
//! An unknown key is an error naming it and listing the known keys (docs/plugin-abi.md).

pub use krigopt_functions as functions;

use functions::Spec;
use krigopt_plugin::{config, export_plugin, Description, EvalFailure, Input, Plugin};
use std::ffi::CStr;

/// The keys [`parse_config`] understands.
const KNOWN_KEYS: &[&str] = &["function", "dim", "fault", "fault_x0_above", "sleep_ms"];

/// Misbehaviour on request, for host tests.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fault {
    Panic,
    Fatal,
    Fail,
    Nan,
    Abort,
}

impl Fault {
    fn parse(s: &str) -> Result<Fault, String> {
        match s {
            "panic" => Ok(Fault::Panic),
            "fatal" => Ok(Fault::Fatal),
            "fail" => Ok(Fault::Fail),
            "nan" => Ok(Fault::Nan),
            "abort" => Ok(Fault::Abort),
            other => Err(format!(
                "unknown fault `{other}`; known: panic, fatal, fail, nan, abort"
            )),
        }
    }

    fn name(self) -> &'static str {
        match self {
            Fault::Panic => "panic",
            Fault::Fatal => "fatal",
            Fault::Fail => "fail",
            Fault::Nan => "nan",
            Fault::Abort => "abort",
        }
    }
}

/// The parsed config of the plugin.
#[derive(Clone, Debug, PartialEq)]
pub struct Config {
    pub spec: Spec,
    pub fault: Option<Fault>,
    pub fault_x0_above: f64,
    pub sleep_ms: u64,
}

/// Parses the plugin's config text ("" or "{}" → branin).
pub fn parse_config(text: &str) -> Result<Config, String> {
    let cfg = config::parse_object(text)?;
    config::reject_unknown(&cfg, KNOWN_KEYS)?;
    let name = config::get_str(&cfg, "function")?.unwrap_or("branin");
    let spec = Spec::new(name, config::get_usize(&cfg, "dim")?)?;
    let fault = config::get_str(&cfg, "fault")?
        .map(Fault::parse)
        .transpose()?;
    let fault_x0_above = config::get_f64(&cfg, "fault_x0_above")?.unwrap_or(f64::NEG_INFINITY);
    let sleep_ms = config::get_usize(&cfg, "sleep_ms")?.unwrap_or(0) as u64;
    Ok(Config {
        spec,
        fault,
        fault_x0_above,
        sleep_ms,
    })
}

/// One plugin instance: a resolved test function (plus the optional fault).
///
/// The type is `Send` and holds no shared state, so the default flags (instances may move
/// between threads and run in parallel) are right.
pub struct TestFns {
    config: Config,
}

impl Plugin for TestFns {
    // Static metadata: shown by `krigopt plugin list` / `info`.
    const NAME: &'static CStr = c"testfns";
    const VERSION: &'static CStr = krigopt_plugin::pkg_version!();
    const DESCRIPTION: &'static CStr =
        c"analytic test functions: branin, hartmann6, ackley, rastrigin, rosenbrock, sphere";

    // The problem for a config: named, bounded inputs, named outputs, and the effective config
    // with defaults filled in (it is stored with the run, so a rerun needs nothing else).
    fn describe(text: &str) -> Result<Description, String> {
        let cfg = parse_config(text)?;
        let inputs = cfg
            .spec
            .input_names()
            .into_iter()
            .zip(cfg.spec.bounds())
            .map(|(name, (lo, hi))| Input::new(name, lo, hi))
            .collect();
        let mut effective = serde_json::json!({
            "function": cfg.spec.function.name(),
            "dim": cfg.spec.dim,
        });
        if let Some(f) = cfg.fault {
            effective["fault"] = f.name().into();
            if cfg.fault_x0_above.is_finite() {
                effective["fault_x0_above"] = cfg.fault_x0_above.into();
            }
        }
        if cfg.sleep_ms > 0 {
            effective["sleep_ms"] = cfg.sleep_ms.into();
        }
        Ok(Description::new(inputs, vec!["y".into()]).with_config(effective))
    }

    // An instance. The SDK has already checked the config through `describe`, but `create`
    // parses it again: the two are independent entry points of the ABI.
    fn create(text: &str, _seed: u64) -> Result<Self, String> {
        Ok(TestFns {
            config: parse_config(text)?,
        })
    }

    // One evaluation. `x.len()` is the description's n_in and `y.len()` its n_out: the SDK
    // checked both before calling, so indexing cannot go out of bounds.
    fn evaluate(&mut self, x: &[f64], _seed: u64, y: &mut [f64]) -> Result<(), EvalFailure> {
        if self.config.sleep_ms > 0 {
            std::thread::sleep(std::time::Duration::from_millis(self.config.sleep_ms));
        }
        if let Some(fault) = self.config.fault {
            if x[0] > self.config.fault_x0_above {
                match fault {
                    Fault::Panic => panic!("testfns: requested panic at x[0] = {}", x[0]),
                    Fault::Fatal => {
                        return Err(EvalFailure::Fatal(format!(
                            "testfns: requested fatal error at x[0] = {}",
                            x[0]
                        )))
                    }
                    Fault::Fail => {
                        return Err(EvalFailure::Failed(format!(
                            "testfns: requested failure at x[0] = {}",
                            x[0]
                        )))
                    }
                    Fault::Nan => {
                        y[0] = f64::NAN;
                        return Ok(());
                    }
                    Fault::Abort => std::process::abort(),
                }
            }
        }
        y[0] = self.config.spec.eval(x);
        Ok(())
    }
}

// The one line that makes this crate's cdylib a plugin: it defines `krigopt_plugin_entry_v1`.
export_plugin!(TestFns);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_defaults_and_errors() {
        let c = parse_config("").unwrap();
        assert_eq!(c.spec.function, functions::TestFunction::Branin);
        let c = parse_config(r#"{"function":"sphere","dim":3}"#).unwrap();
        assert_eq!(c.spec.dim, 3);
        let e = parse_config(r#"{"function":"sphere","dimension":3}"#).unwrap_err();
        assert!(
            e.contains("`dimension`") && e.contains("function, dim, fault"),
            "{e}"
        );
        assert!(parse_config(r#"{"fault":"boom"}"#)
            .unwrap_err()
            .contains("panic, fatal"));
    }

    #[test]
    fn describe_matches_the_function() {
        let d = TestFns::describe(r#"{"function":"hartmann6"}"#).unwrap();
        assert_eq!(d.inputs.len(), 6);
        assert_eq!(
            d.config,
            serde_json::json!({"function":"hartmann6","dim":6})
        );
        let d = TestFns::describe(r#"{"function":"branin"}"#).unwrap();
        assert_eq!((d.inputs[1].lower, d.inputs[1].upper), (0.0, 15.0));
    }
}
