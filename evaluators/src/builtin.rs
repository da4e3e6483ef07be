//! Built-in analytic evaluators (`--builtin NAME`): the functions of [`functions`] (the
//! `krigopt-functions` crate) behind the [`Evaluator`] traits, with no plugin in between.
//!
//! They are cheap, deterministic and have known minima, which makes them the yardstick for the
//! engine itself (strategy comparisons, regression tests, `docs/design.md` figures). With the
//! option `noise_sd = σ` (`--set noise_sd=σ`) a built-in is stochastic: it returns
//! `y = f(x) + σ·z`, z a standard normal drawn from the evaluation's seed, and the noise-free
//! value as the second output `y_true` (the yardstick of the noise benchmarks,
//! docs/benchmarks.md).

use crate::roles::ConstraintSpec;
use crate::{EvalError, Evaluator, EvaluatorFactory, Input, Problem, RunDefaults};
use functions::{ConstrainedFunction, MultiFunction, Spec, TestFunction};

/// The test functions: the `krigopt-functions` crate, which the `testfns` plugin exports too.
/// Not the `krigopt-testfns` crate itself: a plugin crate's rlib carries its exported
/// `krigopt_plugin_entry_v1` symbol, and no library crate of the evaluators may depend on one.
pub use krigopt_functions as functions;
use std::sync::Arc;

/// Why a built-in could not be made.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum BuiltinError {
    #[error("unknown built-in function `{name}`; known: {known}")]
    UnknownName { name: String, known: String },
    /// A dimension the function does not support (fixed-dimension functions, dim < 1, ...).
    #[error("built-in `{name}`: {message}")]
    BadDim { name: String, message: String },
}

/// The names accepted by [`builtin`], in documentation order (the constrained problems, then
/// the multi-objective ones, last).
pub fn builtin_names() -> Vec<&'static str> {
    TestFunction::ALL
        .iter()
        .map(|f| f.name())
        .chain(ConstrainedFunction::ALL.iter().map(|f| f.name()))
        .chain(MultiFunction::ALL.iter().map(|f| f.name()))
        .collect()
}

/// The names for error messages: `"branin, ..., gomez3, branin_currin"`.
fn known_names() -> String {
    builtin_names().join(", ")
}

/// What a built-in computes: one test function, a constrained problem, or a problem with
/// several objectives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Model {
    /// One objective, output `y`.
    Single(Spec),
    /// Outputs `y, g1, g2, ...`, declared as constraints `g_j ≤ 0`.
    Constrained(ConstrainedFunction),
    /// One named output per objective.
    Multi(MultiFunction),
}

impl Model {
    pub fn name(self) -> &'static str {
        match self {
            Model::Single(s) => s.function.name(),
            Model::Constrained(c) => c.name(),
            Model::Multi(f) => f.name(),
        }
    }

    pub fn dim(self) -> usize {
        match self {
            Model::Single(s) => s.dim,
            Model::Constrained(c) => c.dim(),
            Model::Multi(f) => f.dim(),
        }
    }

    fn eval(self, x: &[f64]) -> Vec<f64> {
        match self {
            Model::Single(s) => vec![s.eval(x)],
            Model::Constrained(c) => {
                let (y, g) = c.eval(x);
                std::iter::once(y).chain(g).collect()
            }
            Model::Multi(f) => f.eval(x),
        }
    }
}

/// The built-in `name` in `dim` dimensions. `dim = None` means the function's own dimension
/// (branin 2, hartmann6 6) or 5 for the dimension-free ones; branin and hartmann6 accept only
/// their own dimension.
pub fn builtin(name: &str, dim: Option<usize>) -> Result<BuiltinFactory, BuiltinError> {
    if let Some(c) = ConstrainedFunction::from_name(name) {
        return match dim {
            Some(d) if d != c.dim() => Err(BuiltinError::BadDim {
                name: name.to_owned(),
                message: format!("{name} is {}-dimensional; dim = {d} was given", c.dim()),
            }),
            _ => Ok(BuiltinFactory::constrained(c)),
        };
    }
    if let Some(f) = MultiFunction::from_name(name) {
        return match dim {
            Some(d) if d != f.dim() => Err(BuiltinError::BadDim {
                name: name.to_owned(),
                message: format!("{name} is {}-dimensional; dim = {d} was given", f.dim()),
            }),
            _ => Ok(BuiltinFactory::multi(f)),
        };
    }
    let function = TestFunction::from_name(name).ok_or_else(|| BuiltinError::UnknownName {
        name: name.to_owned(),
        known: known_names(),
    })?;
    let spec = Spec::new(function.name(), dim).map_err(|message| BuiltinError::BadDim {
        name: name.to_owned(),
        message,
    })?;
    Ok(BuiltinFactory::new(spec))
}

/// Builds [`BuiltinEvaluator`]s; any number may run in parallel.
#[derive(Clone, Debug)]
pub struct BuiltinFactory {
    model: Model,
    problem: Arc<Problem>,
    /// The standard deviation of the additive Gaussian noise (0: deterministic).
    noise_sd: f64,
}

impl BuiltinFactory {
    /// The function with additive Gaussian noise of standard deviation `sd` (> 0; 0 leaves it
    /// deterministic), seeded by each evaluation's seed: a stochastic problem with the outputs
    /// `y` (noisy), any constraint outputs, and `y_true` (the function's value).
    pub fn with_noise(self, sd: f64) -> Self {
        if !(sd > 0.0 && sd.is_finite()) {
            return self;
        }
        let mut problem = (*self.problem).clone();
        problem.stochastic = true;
        // The noise-free value goes last, so the constraint outputs keep their places.
        problem.outputs.push("y_true".to_owned());
        problem.config["noise_sd"] = serde_json::json!(sd);
        BuiltinFactory {
            problem: Arc::new(problem),
            noise_sd: sd,
            ..self
        }
    }

    pub fn new(spec: Spec) -> Self {
        Self::with_model(
            Model::Single(spec),
            spec.input_names(),
            spec.bounds(),
            vec!["y".to_owned()],
            Vec::new(),
        )
    }

    /// A constrained problem: inputs `x0..`, outputs `y, g1, ...`, each `g_j ≤ 0` declared as
    /// a constraint.
    pub fn constrained(f: ConstrainedFunction) -> Self {
        let names = (0..f.dim()).map(|k| format!("x{k}")).collect();
        let g: Vec<String> = (1..=f.constraints()).map(|j| format!("g{j}")).collect();
        let outputs = std::iter::once("y".to_owned())
            .chain(g.iter().cloned())
            .collect();
        let constraints = g
            .into_iter()
            .map(|output| ConstraintSpec {
                output,
                lower: None,
                upper: Some(0.0),
            })
            .collect();
        Self::with_model(
            Model::Constrained(f),
            names,
            f.bounds(),
            outputs,
            constraints,
        )
    }

    /// A problem with several objectives: inputs `x1..xd`, one named output per objective.
    pub fn multi(f: MultiFunction) -> Self {
        let names = (1..=f.dim()).map(|i| format!("x{i}")).collect();
        let outputs = f.outputs().into_iter().map(str::to_owned).collect();
        Self::with_model(Model::Multi(f), names, f.bounds(), outputs, Vec::new())
    }

    fn with_model(
        model: Model,
        names: Vec<String>,
        bounds: Vec<(f64, f64)>,
        outputs: Vec<String>,
        constraints: Vec<ConstraintSpec>,
    ) -> Self {
        let inputs = names
            .into_iter()
            .zip(bounds)
            .map(|(name, (lower, upper))| Input::bounded(name, lower, upper))
            .collect();
        let problem = Problem {
            inputs,
            outputs,
            stochastic: false,
            run_defaults: RunDefaults::default(),
            config: serde_json::json!({"function": model.name(), "dim": model.dim()}),
            traces: Vec::new(),
            objectives: Vec::new(),
            constraints,
        };
        BuiltinFactory {
            model,
            problem: Arc::new(problem),
            noise_sd: 0.0,
        }
    }

    pub fn model(&self) -> Model {
        self.model
    }

    /// The known global (feasible) minimum of a single-objective built-in, for tests and
    /// reports (None with several objectives).
    pub fn known_minimum(&self) -> Option<f64> {
        match self.model {
            Model::Single(s) => Some(s.function.minimum()),
            Model::Constrained(c) => Some(c.minimum()),
            Model::Multi(_) => None,
        }
    }

    /// A concrete (not boxed) evaluator, e.g. for benchmarks.
    pub fn evaluator(&self) -> BuiltinEvaluator {
        BuiltinEvaluator {
            model: self.model,
            problem: Arc::clone(&self.problem),
            noise_sd: self.noise_sd,
        }
    }
}

impl EvaluatorFactory for BuiltinFactory {
    fn problem(&self) -> &Problem {
        &self.problem
    }

    fn create(&self) -> Result<Box<dyn Evaluator>, EvalError> {
        Ok(Box::new(self.evaluator()))
    }
}

/// One built-in evaluator instance (stateless; cloning is free).
#[derive(Clone, Debug)]
pub struct BuiltinEvaluator {
    model: Model,
    problem: Arc<Problem>,
    noise_sd: f64,
}

/// SplitMix64's output function (Steele, Lea & Flood 2014): a bijective 64-bit mix.
fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A standard normal deviate determined by `seed`: Box & Muller (1958) on two uniforms from
/// the seed's SplitMix64 stream (u1 in (0, 1], so the logarithm is finite).
pub fn gaussian_from_seed(seed: u64) -> f64 {
    let a = splitmix(seed);
    let b = splitmix(a);
    let u1 = ((a >> 11) + 1) as f64 / (1u64 << 53) as f64;
    let u2 = (b >> 11) as f64 / (1u64 << 53) as f64;
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

impl Evaluator for BuiltinEvaluator {
    fn problem(&self) -> &Problem {
        &self.problem
    }

    fn evaluate(&mut self, x: &[f64], seed: u64) -> Result<Vec<f64>, EvalError> {
        if x.len() != self.model.dim() {
            return Err(EvalError::Failed(format!(
                "built-in {} expects {} inputs, got {}",
                self.model.name(),
                self.model.dim(),
                x.len()
            )));
        }
        let mut out = self.model.eval(x);
        if self.noise_sd > 0.0 {
            // The noisy objective in place, the noise-free value last (`y_true`).
            let y = out[0];
            out[0] = y + self.noise_sd * gaussian_from_seed(seed);
            out.push(y);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_names_and_errors() {
        let e = builtin("brannin", None).unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown built-in function `brannin`; known: branin, hartmann6, ackley, rastrigin, \
             rosenbrock, sphere, g24, g06, gomez3, branin_currin"
        );
        let e = builtin("branin", Some(5)).unwrap_err();
        assert!(e.to_string().contains("2-dimensional"), "{e}");
        assert_eq!(builtin_names().len(), 10);
        let e = builtin("g24", Some(3)).unwrap_err();
        assert!(e.to_string().contains("2-dimensional"), "{e}");
        let e = builtin("branin_currin", Some(3)).unwrap_err();
        assert!(e.to_string().contains("2-dimensional"), "{e}");
    }
    #[test]
    fn constrained_builtins_declare_their_constraints() {
        let f = builtin("g24", None).unwrap();
        let p = EvaluatorFactory::problem(&f);
        assert_eq!(p.outputs, ["y", "g1", "g2"]);
        let roles = p.roles("g24").unwrap();
        assert_eq!(roles.constraints.len(), 2);
        assert_eq!(roles.constraints[1].upper, Some(0.0));
        // At the published optimum both constraints are active and the objective is −5.508.
        let v = f
            .evaluator()
            .evaluate(&[2.329_520_197_477_623, 3.178_493_074_175_742], 0)
            .unwrap();
        // (The published point and value are rounded: they agree to 6e-11.)
        assert!((v[0] + 5.508_013_271_595_479).abs() < 1e-9, "{v:?}");
        assert!(v[1].abs() < 1e-9 && v[2].abs() < 1e-9, "{v:?}");
        assert!(roles.violation(&v) < 1e-9);
        assert!(roles.violation(&[v[0], 0.5, -1.0]) == 0.5);
    }

    #[test]
    fn boxes_and_values() {
        let f = builtin("branin", None).unwrap();
        let p = EvaluatorFactory::problem(&f);
        assert_eq!(p.dim(), 2);
        assert_eq!((p.inputs[0].lower, p.inputs[0].upper), (-5.0, 10.0));
        assert_eq!((p.inputs[1].lower, p.inputs[1].upper), (0.0, 15.0));
        let mut e = f.create().unwrap();
        let y = e.evaluate(&[std::f64::consts::PI, 2.275], 0).unwrap();
        assert!((y[0] - 0.397887).abs() < 1e-5);
        assert!(matches!(e.evaluate(&[1.0], 0), Err(EvalError::Failed(_))));

        let f = builtin("rastrigin", None).unwrap();
        let p = EvaluatorFactory::problem(&f);
        assert_eq!(p.dim(), 5);
        assert_eq!(p.inputs[4].upper, 5.12);
        assert_eq!(
            builtin("sphere", Some(3))
                .unwrap()
                .evaluator()
                .evaluate(&[1.0; 3], 0),
            Ok(vec![3.0])
        );
        assert_eq!(
            builtin("hartmann6", None).unwrap().known_minimum(),
            Some(-3.32237)
        );
    }

    #[test]
    fn branin_currin_has_two_named_outputs() {
        let f = builtin("branin_currin", None).unwrap();
        let p = EvaluatorFactory::problem(&f);
        assert_eq!(p.outputs, vec!["branin", "currin"]);
        assert_eq!(p.dim(), 2);
        assert_eq!((p.inputs[1].lower, p.inputs[1].upper), (0.0, 1.0));
        assert_eq!(f.known_minimum(), None);
        // (0, 0): Branin at its box corner (−5, 0) ≈ 308.129, Currin 60/20 = 3.
        let y = f.create().unwrap().evaluate(&[0.0, 0.0], 0).unwrap();
        assert_eq!(y.len(), 2);
        assert!((y[0] - 308.129_096).abs() < 1e-5 && y[1] == 3.0, "{y:?}");
    }

    /// With noise: y − y_true is σ times a standard normal of the seed (mean 0 and variance
    /// 1 over many seeds, the same value for the same seed), and the problem says stochastic.
    #[test]
    fn noise_is_gaussian_and_seeded() {
        let f = builtin("branin", None).unwrap().with_noise(2.0);
        let p = EvaluatorFactory::problem(&f);
        assert!(p.stochastic);
        assert_eq!(p.outputs, vec!["y", "y_true"]);
        let mut e = f.evaluator();
        let x = [1.0, 2.0];
        let truth = functions::branin(&x);
        let n = 20_000;
        let z: Vec<f64> = (0..n)
            .map(|s| {
                let v = e.evaluate(&x, s).unwrap();
                assert_eq!(v[1], truth);
                (v[0] - truth) / 2.0
            })
            .collect();
        let mean = z.iter().sum::<f64>() / n as f64;
        let var = z.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        // Standard errors: 1/sqrt(n) = 0.007 for the mean, sqrt(2/n) = 0.01 for the variance.
        assert!(mean.abs() < 0.03, "mean {mean}");
        assert!((var - 1.0).abs() < 0.05, "variance {var}");
        // The fraction beyond 1.96 is the normal's 5 %.
        let tail = z.iter().filter(|v| v.abs() > 1.96).count() as f64 / n as f64;
        assert!((tail - 0.05).abs() < 0.006, "tail {tail}");
        assert_eq!(e.evaluate(&x, 7), e.evaluate(&x, 7));
        assert_ne!(e.evaluate(&x, 7), e.evaluate(&x, 8));
        // Without noise nothing changes.
        let plain = builtin("branin", None).unwrap().with_noise(0.0);
        assert!(!EvaluatorFactory::problem(&plain).stochastic);
        assert_eq!(plain.evaluator().evaluate(&x, 3), Ok(vec![truth]));
    }

    /// Built-ins take the trait's defaults: a batch is the loop of single calls (no native
    /// batch), and there are no traces.
    #[test]
    fn batches_loop_and_there_are_no_traces() {
        let f = builtin("rosenbrock", Some(3)).unwrap();
        assert!(!f.native_batch() && EvaluatorFactory::problem(&f).traces.is_empty());
        let mut e = f.evaluator();
        let xs = [[1.0, 1.0, 1.0], [0.0, 0.0, 0.0], [2.0, -1.0, 0.5]];
        let jobs: Vec<crate::Job<'_>> = xs
            .iter()
            .map(|x| crate::Job {
                x,
                seed: 0,
                ctx: crate::EvalContext::default(),
            })
            .collect();
        let r = e.evaluate_batch(&jobs);
        assert_eq!(r, xs.map(|x| Ok(vec![functions::rosenbrock(&x)])));
        assert_eq!(r[0], Ok(vec![0.0]));
        assert!(
            matches!(e.trace(&xs[0], 0, 1), Err(EvalError::Failed(m)) if m.contains("no traces"))
        );
    }
}
