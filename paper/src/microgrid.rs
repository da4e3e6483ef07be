//! The one place the paper reaches the microgrid: `libkrigopt_microgrid.so`, loaded through the
//! plugin host of `krigopt-evaluators` like any plugin (docs/plugin-abi.md), found the way
//! `krigopt run --plugin microgrid` finds it (`KRIGOPT_PLUGIN_PATH`, the executable's
//! directory, `../lib/krigopt`).
//!
//! Why not link the microgrid crate: the engine is evaluator-agnostic (docs/design.md,
//! "Dependency rules"), and the reproduction is then exactly what `run --plugin microgrid`
//! computes, through the same ABI. What the reproduction needs from the model, the ABI 1.1
//! carries:
//!
//! - a configuration is the plugin's config JSON; the plugin validates it (`describe`) and
//!   reports the effective configuration, defaults filled in, as the description's `config`
//!   ([`Model::config`]); `describe` of the empty config gives the defaults
//!   ([`Microgrid::defaults`]);
//! - a trial's replicates go to `evaluate_batch` as one call, so the plugin simulates them
//!   together in its SIMD lanes, bit for bit what one `evaluate` per seed gives
//!   ([`Simulator::mean_of`]);
//! - the figures' signals come from the `trace` entry ([`Simulator::trace`]), every declared
//!   column by name.

use crate::ReproduceError;
use krigopt::space::Space;
use krigopt_evaluators::plugin::{self, PluginEvaluator, PluginFactory, PluginLibrary};
use krigopt_evaluators::{EvalContext, Evaluator, EvaluatorFactory, Job};
use serde_json::{Map, Value};
use std::fmt;
use std::path::Path;
use std::sync::Arc;

/// The plugin's name, as `--plugin microgrid` spells it.
pub const PLUGIN: &str = "microgrid";

/// The outputs the reproduction reads, in the plugin's order (docs/microgrid.md).
pub const OUTPUTS: [&str; 5] = ["J", "ise", "isu", "max_abs_df", "unstable"];

/// The loaded microgrid plugin and its default configuration.
#[derive(Clone)]
pub struct Microgrid {
    lib: &'static PluginLibrary,
    /// The effective configuration of the empty config (`describe("")`'s `config`).
    defaults: Arc<Map<String, Value>>,
}

impl fmt::Debug for Microgrid {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Microgrid")
            .field("path", &self.lib.path())
            .finish_non_exhaustive()
    }
}

/// Two handles are equal when they hold the same loaded library.
impl PartialEq for Microgrid {
    fn eq(&self, other: &Self) -> bool {
        std::ptr::eq(self.lib, other.lib)
    }
}

impl Microgrid {
    /// Finds and loads the plugin by name, as `krigopt run --plugin microgrid` does. A missing
    /// plugin is a usage error that lists every directory searched and says how to fix it.
    pub fn open() -> Result<Microgrid, ReproduceError> {
        let lib = plugin::open(PLUGIN).map_err(|e| {
            ReproduceError::Usage(format!(
                "krigopt reproduce simulates through the microgrid plugin: {e} (build it with \
                 `cargo build --release -p krigopt-microgrid` and put libkrigopt_microgrid.so \
                 beside the krigopt executable or in a directory of KRIGOPT_PLUGIN_PATH)"
            ))
        })?;
        Microgrid::from_library(lib).map_err(ReproduceError::Usage)
    }

    /// Loads the plugin from a file (tests, benchmarks).
    pub fn load(path: &Path) -> Result<Microgrid, ReproduceError> {
        let lib = plugin::load(path).map_err(|e| ReproduceError::Usage(e.to_string()))?;
        Microgrid::from_library(lib).map_err(ReproduceError::Usage)
    }

    /// Wraps a loaded library after checking it is the microgrid: its name, and the outputs
    /// and the effective config of its default description.
    pub fn from_library(lib: &'static PluginLibrary) -> Result<Microgrid, String> {
        let path = lib.path().display();
        if lib.info().name != PLUGIN {
            return Err(format!(
                "{path} is the plugin `{}`, expected `{PLUGIN}`",
                lib.info().name
            ));
        }
        let described = lib.describe("").map_err(|e| e.to_string())?;
        check_outputs(&described.problem.outputs).map_err(|e| format!("{path}: {e}"))?;
        let defaults = config_object(&described.json)
            .ok_or_else(|| format!("{path}: the description has no `config` object"))?;
        Ok(Microgrid {
            lib,
            defaults: Arc::new(defaults),
        })
    }

    /// The file the plugin was loaded from.
    pub fn path(&self) -> &Path {
        self.lib.path()
    }

    /// The default configuration, every key (what docs/microgrid.md documents).
    pub fn defaults(&self) -> &Map<String, Value> {
        &self.defaults
    }

    /// The model of a config map (any subset of the keys; the rest take their defaults), or the
    /// plugin's message naming the key it refuses.
    pub fn model(&self, config: &Map<String, Value>) -> Result<Model, String> {
        let text = Value::Object(config.clone()).to_string();
        let factory = self.lib.factory(&text).map_err(|e| e.to_string())?;
        check_outputs(&EvaluatorFactory::problem(&factory).outputs)
            .map_err(|e| format!("{}: {e}", self.lib.path().display()))?;
        let effective = config_object(factory.description_json()).ok_or_else(|| {
            format!(
                "{}: the description has no `config` object",
                self.lib.path().display()
            )
        })?;
        Ok(Model {
            factory,
            config: effective,
        })
    }

    /// The model of `sets` with `controller` ("pid" or "fopid") set.
    pub fn controller_model(
        &self,
        sets: &Map<String, Value>,
        controller: &str,
    ) -> Result<Model, String> {
        let mut map = sets.clone();
        map.insert("controller".into(), Value::String(controller.into()));
        self.model(&map)
    }
}

fn config_object(description: &Value) -> Option<Map<String, Value>> {
    description.get("config")?.as_object().cloned()
}

fn check_outputs(outputs: &[String]) -> Result<(), String> {
    if outputs.iter().map(String::as_str).eq(OUTPUTS) {
        Ok(())
    } else {
        Err(format!(
            "the microgrid plugin declares the outputs {outputs:?}, expected {OUTPUTS:?}"
        ))
    }
}

/// One microgrid configuration, validated by the plugin, and the factory of its instances.
pub struct Model {
    factory: PluginFactory,
    /// The effective configuration (the description's `config`).
    config: Map<String, Value>,
}

impl fmt::Debug for Model {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Model")
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

impl Model {
    /// The effective configuration: every key, defaults filled in, as the plugin reports it.
    pub fn config(&self) -> &Map<String, Value> {
        &self.config
    }

    /// The number under `key` of the effective configuration.
    pub fn number(&self, key: &str) -> Result<f64, String> {
        self.config
            .get(key)
            .and_then(Value::as_f64)
            .ok_or_else(|| format!("microgrid config has no number `{key}`"))
    }

    /// The search space of the controller: the inputs and bounds the plugin describes.
    pub fn space(&self) -> Result<Space, ReproduceError> {
        let bounds: Vec<(f64, f64)> = EvaluatorFactory::problem(&self.factory)
            .inputs
            .iter()
            .map(|i| (i.lower, i.upper))
            .collect();
        Space::from_bounds(&bounds)
            .map_err(|e| ReproduceError::Usage(format!("microgrid bounds: {e}")))
    }

    /// An instance for one thread (the first is the one the factory made to check the config).
    pub fn simulator(&self) -> Result<Simulator, String> {
        self.factory
            .new_evaluator()
            .map(|ev| Simulator { ev })
            .map_err(|e| e.to_string())
    }

    /// [`Simulator::mean_of`] on a fresh instance.
    pub fn mean_of(&self, x: &[f64], seeds: &[u64]) -> Result<[f64; 5], String> {
        self.simulator()?.mean_of(x, seeds)
    }

    /// [`Simulator::trace`] on a fresh instance.
    pub fn trace(&self, x: &[f64], seed: u64, every: usize) -> Result<Trace, String> {
        self.simulator()?.trace(x, seed, every)
    }
}

/// One plugin instance.
pub struct Simulator {
    ev: PluginEvaluator,
}

impl Simulator {
    /// Mean outputs (J, ise, isu, max_abs_df, unstable share) of one realization per seed, all
    /// in one `evaluate_batch` call, or the first failure's message. The sum runs in seed order
    /// and is divided once, as the run loop does, so the mean J equals what `krigopt run`
    /// tells.
    pub fn mean_of(&mut self, x: &[f64], seeds: &[u64]) -> Result<[f64; 5], String> {
        let jobs: Vec<Job<'_>> = seeds
            .iter()
            .enumerate()
            .map(|(r, &seed)| Job {
                x,
                seed,
                ctx: EvalContext {
                    trial: 0,
                    replicate: r as u32,
                },
            })
            .collect();
        let n = seeds.len().max(1) as f64;
        let mut acc = [0.0; 5];
        for result in self.ev.evaluate_batch(&jobs) {
            let y = result.map_err(|e| e.to_string())?;
            if y.len() != acc.len() {
                return Err(format!(
                    "the microgrid plugin returned {} outputs, expected {} ({})",
                    y.len(),
                    acc.len(),
                    OUTPUTS.join(", ")
                ));
            }
            for (a, v) in acc.iter_mut().zip(y) {
                *a += v;
            }
        }
        Ok(acc.map(|a| a / n))
    }

    /// The signals of one realization at every `every`-th accepted step (the plugin's `trace`
    /// entry), and its outputs.
    pub fn trace(&mut self, x: &[f64], seed: u64, every: usize) -> Result<Trace, String> {
        let tr = self.ev.trace(x, seed, every).map_err(|e| e.to_string())?;
        Trace::from_columns(&tr)
    }
}

/// The signals of one realization (the plugin's trace columns, under the names the figures
/// use), and its outputs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trace {
    /// Time, s.
    pub t: Vec<f64>,
    /// Frequency deviation Δf, Hz.
    pub df: Vec<f64>,
    /// Controller output u, pu.
    pub u: Vec<f64>,
    /// Power balance ΔP (deficit < 0, excess > 0), pu.
    pub dp: Vec<f64>,
    /// Wind power before the WTG lag, χ_w·Γ_w (Fig. 4), pu.
    pub p_w_in: Vec<f64>,
    pub p_wtg: Vec<f64>,
    pub p_pv: Vec<f64>,
    pub p_l: Vec<f64>,
    /// FC and DEG powers after limiters and switching gate.
    pub p_fc: Vec<f64>,
    pub p_deg: Vec<f64>,
    pub p_fess: Vec<f64>,
    pub p_bess: Vec<f64>,
    /// Switching state (1 = FC and DEG connected).
    pub switch_on: Vec<f64>,
    /// The outputs of the run, in [`OUTPUTS`] order.
    pub outputs: Vec<f64>,
}

impl Trace {
    /// Picks the figures' columns out of a host trace by name; a missing column is an error
    /// naming it.
    fn from_columns(tr: &krigopt_evaluators::Trace) -> Result<Trace, String> {
        let col = |name: &str| -> Result<Vec<f64>, String> {
            tr.column(name).map(<[f64]>::to_vec).ok_or_else(|| {
                let have: Vec<&str> = tr.columns.iter().map(|c| c.spec.name.as_str()).collect();
                format!("the microgrid plugin's trace has no column `{name}` (it has {have:?})")
            })
        };
        Ok(Trace {
            t: col("t")?,
            df: col("df")?,
            u: col("u")?,
            dp: col("dp")?,
            p_w_in: col("p_w_in")?,
            p_wtg: col("p_wtg")?,
            p_pv: col("p_pv")?,
            p_l: col("p_l")?,
            p_fc: col("p_fc")?,
            p_deg: col("p_deg")?,
            p_fess: col("p_fess")?,
            p_bess: col("p_bess")?,
            switch_on: col("switch")?,
            outputs: tr.outputs.clone().unwrap_or_default(),
        })
    }
}

/// The plugin for the crate's tests: `KRIGOPT_MICROGRID_CDYLIB` if set, else the cdylib built
/// on demand with the cargo running the tests (docs/pitfalls.md "cdylib in tests": during
/// `cargo test` a cdylib is not uplifted, so the path comes from cargo's JSON messages).
#[cfg(test)]
pub(crate) fn test_plugin() -> Microgrid {
    use std::path::PathBuf;
    use std::sync::OnceLock;
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    let path = PATH.get_or_init(|| {
        if let Some(p) = std::env::var_os("KRIGOPT_MICROGRID_CDYLIB") {
            return PathBuf::from(p);
        }
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let mut cmd = std::process::Command::new(env!("CARGO"));
        cmd.current_dir(&root).args([
            "build",
            "-p",
            "krigopt-microgrid",
            "--lib",
            "--message-format=json",
        ]);
        if cfg!(not(debug_assertions)) {
            cmd.arg("--release");
        }
        let out = cmd.output().expect("run cargo build");
        assert!(
            out.status.success(),
            "cargo build -p krigopt-microgrid failed:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter_map(|l| serde_json::from_str::<Value>(l).ok())
            .filter(|m| m["reason"] == "compiler-artifact")
            .filter(|m| {
                m["target"]["kind"]
                    .as_array()
                    .is_some_and(|k| k.iter().any(|v| v == "cdylib"))
            })
            .find_map(|m| {
                m["filenames"]
                    .as_array()?
                    .iter()
                    .filter_map(Value::as_str)
                    .find(|f| f.ends_with(".so"))
                    .map(PathBuf::from)
            })
            .expect("cargo build -p krigopt-microgrid reported no cdylib")
    });
    Microgrid::load(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    //! The plugin path against the microgrid's own library (a dev-dependency): the same
    //! defaults, effective configs, means and traces, bit for bit.
    use super::*;
    use krigopt_microgrid as lib;

    fn as_map(v: Value) -> Map<String, Value> {
        match v {
            Value::Object(m) => m,
            other => panic!("expected an object, found {other}"),
        }
    }

    #[test]
    fn defaults_and_effective_configs_are_the_librarys() {
        let mg = test_plugin();
        assert_eq!(
            mg.defaults(),
            &as_map(lib::Config::default().to_json_value())
        );
        let sets = as_map(serde_json::json!({"T_fc": 0.3, "switching": "naive", "wtg_max": 0.244}));
        for c in ["pid", "fopid"] {
            let model = mg.controller_model(&sets, c).unwrap();
            let mut want = sets.clone();
            want.insert("controller".into(), c.into());
            let cfg = lib::Config::from_json_value(Value::Object(want)).unwrap();
            assert_eq!(model.config(), &as_map(cfg.to_json_value()), "{c}");
            assert_eq!(model.space().unwrap().dim(), cfg.n_inputs());
            assert_eq!(model.number("T_fc").unwrap(), 0.3);
        }
        // A refused key comes back with the plugin's message naming it.
        let bad = as_map(serde_json::json!({"Tfc": 1}));
        let err = mg.model(&bad).unwrap_err();
        assert!(err.contains("Tfc") && err.contains("T_fc"), "{err}");
    }

    /// A trial's replicates through `evaluate_batch` give the mean of one direct `simulate`
    /// per seed, summed in seed order, bit for bit; an invalid x is an error, not a value.
    #[test]
    fn the_batch_mean_is_the_mean_of_direct_simulations() {
        let mg = test_plugin();
        let sets = as_map(serde_json::json!({"t_end": 30, "t_cost": 5}));
        let model = mg.controller_model(&sets, "fopid").unwrap();
        let mut want = sets.clone();
        want.insert("controller".into(), "fopid".into());
        let cfg = lib::Config::from_json_value(Value::Object(want)).unwrap();
        let x = [1.2, 0.8, 0.3, 0.9, 0.7];
        let seeds: Vec<u64> = (0..7).map(|r| 1000 + 13 * r).collect();
        let mut acc = [0.0; 5];
        for &s in &seeds {
            let o = lib::simulate(&cfg, &x, s).unwrap().to_array();
            for (a, v) in acc.iter_mut().zip(o) {
                *a += v;
            }
        }
        let want = acc.map(|a| a / seeds.len() as f64);
        let got = model.mean_of(&x, &seeds).unwrap();
        assert_eq!(got.map(f64::to_bits), want.map(f64::to_bits));
        // The seeds matter, so the comparison is not vacuous.
        let other = model.mean_of(&x, &seeds[1..]).unwrap();
        assert_ne!(other[0].to_bits(), got[0].to_bits());
        let err = model
            .mean_of(&[1.0, 1.0, 1.0, 2.5, 0.5], &seeds)
            .unwrap_err();
        assert!(err.contains("microgrid input"), "{err}");
    }

    /// The plugin's trace is `simulate_traced`: every field the figures read, and the outputs.
    #[test]
    fn traces_are_the_librarys_traced_simulation() {
        let mg = test_plugin();
        let sets = as_map(serde_json::json!({"t_end": 20, "t_cost": 5, "switching": "naive"}));
        let model = mg.controller_model(&sets, "pid").unwrap();
        let mut want = sets.clone();
        want.insert("controller".into(), "pid".into());
        let cfg = lib::Config::from_json_value(Value::Object(want)).unwrap();
        let x = [3.712, 1.391, 0.333];
        for every in [1, 10] {
            let got = model.trace(&x, 21, every).unwrap();
            let w = lib::simulate_traced(&cfg, &x, 21, every).unwrap();
            assert!(got.t.len() > 150, "{} samples", got.t.len());
            let pairs: [(&str, &Vec<f64>, &Vec<f64>); 13] = [
                ("t", &got.t, &w.t),
                ("df", &got.df, &w.df),
                ("u", &got.u, &w.u),
                ("dp", &got.dp, &w.dp),
                ("p_w_in", &got.p_w_in, &w.p_w_in),
                ("p_wtg", &got.p_wtg, &w.p_wtg),
                ("p_pv", &got.p_pv, &w.p_pv),
                ("p_l", &got.p_l, &w.p_l),
                ("p_fc", &got.p_fc, &w.p_fc),
                ("p_deg", &got.p_deg, &w.p_deg),
                ("p_fess", &got.p_fess, &w.p_fess),
                ("p_bess", &got.p_bess, &w.p_bess),
                ("switch", &got.switch_on, &w.switch_on),
            ];
            for (name, a, b) in pairs {
                let bits = |v: &Vec<f64>| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(a), bits(b), "column {name}, every {every}");
            }
            assert_eq!(got.outputs, w.outputs.to_array().to_vec());
        }
    }

    #[test]
    fn a_missing_file_is_a_usage_error_naming_it() {
        let err = Microgrid::load(Path::new("/nonexistent/libkrigopt_microgrid.so")).unwrap_err();
        assert!(matches!(err, ReproduceError::Usage(_)), "{err}");
        assert!(
            err.to_string()
                .contains("/nonexistent/libkrigopt_microgrid.so"),
            "{err}"
        );
    }
}
