//! The problem description of docs/plugin-abi.md as Rust types: inputs, outputs, run defaults,
//! the effective config and (ABI 1.1) the declared traces, and its JSON for a given host minor.

/// One bounded, named input (user units).
#[derive(Clone, Debug, PartialEq)]
pub struct Input {
    pub name: String,
    pub lower: f64,
    pub upper: f64,
}

impl Input {
    pub fn new(name: impl Into<String>, lower: f64, upper: f64) -> Self {
        Input {
            name: name.into(),
            lower,
            upper,
        }
    }
}

/// The `run_defaults` object of the description: settings the plugin's author recommends when
/// the user gives none. Every field is optional.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RunDefaults {
    pub budget: Option<u64>,
    pub initial: Option<u64>,
    pub repeats: Option<u64>,
}

/// One named time series a plugin can record (ABI 1.1, the description's `"traces"`), with an
/// optional unit for axis labels and CSV headers.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TraceSpec {
    pub name: String,
    pub unit: Option<String>,
}

impl TraceSpec {
    pub fn new(name: impl Into<String>, unit: Option<&str>) -> Self {
        TraceSpec {
            name: name.into(),
            unit: unit.map(str::to_owned),
        }
    }
}

/// The problem description of docs/plugin-abi.md, typed so authors never hand-write its JSON.
///
/// `inputs.len()` is `n_in` and `outputs.len()` is `n_out`; the shim checks every `evaluate`
/// call against them. `outputs[0]` is the objective (minimised), the rest are observations.
/// `traces` (ABI 1.1) are the time series [`Plugin::trace`](crate::Plugin::trace) records, in
/// the order of its rows; empty means the plugin records none.
#[derive(Clone, Debug, PartialEq)]
pub struct Description {
    pub inputs: Vec<Input>,
    /// Output names; the first is the objective.
    pub outputs: Vec<String>,
    pub stochastic: bool,
    pub run_defaults: Option<RunDefaults>,
    /// The effective configuration, defaults filled in (a JSON object).
    pub config: serde_json::Value,
    /// The time series `trace` records (ABI 1.1); by convention the first is time.
    pub traces: Vec<TraceSpec>,
}

impl Description {
    /// A deterministic description with an empty effective config and no run defaults.
    pub fn new(inputs: Vec<Input>, outputs: Vec<String>) -> Self {
        Description {
            inputs,
            outputs,
            stochastic: false,
            run_defaults: None,
            config: serde_json::Value::Object(Default::default()),
            traces: Vec::new(),
        }
    }

    pub fn with_config(mut self, config: serde_json::Value) -> Self {
        self.config = config;
        self
    }

    pub fn with_stochastic(mut self, stochastic: bool) -> Self {
        self.stochastic = stochastic;
        self
    }

    pub fn with_run_defaults(mut self, run_defaults: RunDefaults) -> Self {
        self.run_defaults = Some(run_defaults);
        self
    }

    /// Declares the time series [`Plugin::trace`](crate::Plugin::trace) records (ABI 1.1).
    pub fn with_traces(mut self, traces: Vec<TraceSpec>) -> Self {
        self.traces = traces;
        self
    }

    /// The JSON value of docs/plugin-abi.md ("The problem description JSON"), with `traces`
    /// when there are any.
    pub fn to_value(&self) -> serde_json::Value {
        self.value_for_minor(crate::ffi::KRIGOPT_ABI_MINOR)
    }

    /// The JSON value for a host that negotiated `abi_minor`: a 1.0 host gets no `traces` key,
    /// since it rejects keys it does not know.
    pub fn value_for_minor(&self, abi_minor: u32) -> serde_json::Value {
        use serde_json::{json, Map, Value};
        let inputs: Vec<Value> = self
            .inputs
            .iter()
            .map(|i| json!({"name": i.name, "lower": i.lower, "upper": i.upper}))
            .collect();
        let outputs: Vec<Value> = self.outputs.iter().map(|o| json!({"name": o})).collect();
        let mut doc = Map::new();
        doc.insert("inputs".into(), Value::Array(inputs));
        doc.insert("outputs".into(), Value::Array(outputs));
        doc.insert("stochastic".into(), Value::Bool(self.stochastic));
        if let Some(rd) = &self.run_defaults {
            let mut m = Map::new();
            for (key, v) in [
                ("budget", rd.budget),
                ("initial", rd.initial),
                ("repeats", rd.repeats),
            ] {
                if let Some(v) = v {
                    m.insert(key.into(), Value::from(v));
                }
            }
            doc.insert("run_defaults".into(), Value::Object(m));
        }
        doc.insert("config".into(), self.config.clone());
        if abi_minor >= 1 && !self.traces.is_empty() {
            let traces: Vec<Value> = self
                .traces
                .iter()
                .map(|t| match &t.unit {
                    Some(u) => json!({"name": t.name, "unit": u}),
                    None => json!({"name": t.name}),
                })
                .collect();
            doc.insert("traces".into(), Value::Array(traces));
        }
        Value::Object(doc)
    }

    /// The JSON text written by `describe`.
    pub fn to_json(&self) -> String {
        self.to_value().to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn description_json_has_the_abi_shape() {
        let d = Description::new(
            vec![Input::new("a", -1.0, 2.0)],
            vec!["J".into(), "ise".into()],
        )
        .with_stochastic(true)
        .with_run_defaults(RunDefaults {
            budget: Some(150),
            initial: None,
            repeats: Some(10),
        })
        .with_config(serde_json::json!({"k": 1}));
        let v: serde_json::Value = serde_json::from_str(&d.to_json()).unwrap();
        assert_eq!(
            v,
            serde_json::json!({
                "inputs": [{"name": "a", "lower": -1.0, "upper": 2.0}],
                "outputs": [{"name": "J"}, {"name": "ise"}],
                "stochastic": true,
                "run_defaults": {"budget": 150, "repeats": 10},
                "config": {"k": 1}
            })
        );
        // Traces appear for a 1.1 host only, in declaration order, units where given.
        let d = d.with_traces(vec![
            TraceSpec::new("t", Some("s")),
            TraceSpec::new("n", None),
        ]);
        let v = d.to_value();
        assert_eq!(
            v["traces"],
            serde_json::json!([{"name": "t", "unit": "s"}, {"name": "n"}])
        );
        assert!(d.value_for_minor(0).get("traces").is_none());
        assert_eq!(d.value_for_minor(0)["inputs"], v["inputs"]);
    }
}
