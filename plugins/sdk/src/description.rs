//! The problem description of docs/plugin-abi.md as Rust types: inputs, outputs, run defaults,
//! the effective config and (ABI 1.1) the declared traces, and its JSON for a given host minor.

/// What values an input takes (the description's optional `"type"`; docs/plugin-abi.md).
#[derive(Clone, Debug, Default, PartialEq)]
pub enum InputKind {
    /// Any value in the box (no `"type"` key is written).
    #[default]
    Continuous,
    /// The whole numbers of the box (whole bounds).
    Integer,
    /// One of these ordered values, each inside the box.
    Ordinal(Vec<f64>),
}

/// One bounded, named input (user units), with optional typing: a host that reads the typing
/// (krigopt since issue 14) searches only valid points; an older host ignores it and searches
/// the box, so a plugin should still accept any x inside its box.
#[derive(Clone, Debug, PartialEq)]
pub struct Input {
    pub name: String,
    pub lower: f64,
    pub upper: f64,
    pub kind: InputKind,
    /// `"scale": "log"`: equal ratios take equal steps (continuous or integer, bounds > 0).
    pub log: bool,
    /// `"fixed"`: the input is held at this value and leaves the search.
    pub fixed: Option<f64>,
}

impl Input {
    /// A continuous, linear, free input.
    pub fn new(name: impl Into<String>, lower: f64, upper: f64) -> Self {
        Input {
            name: name.into(),
            lower,
            upper,
            kind: InputKind::Continuous,
            log: false,
            fixed: None,
        }
    }

    /// Only the whole numbers of the box (`"type": "integer"`).
    pub fn integer(mut self) -> Self {
        self.kind = InputKind::Integer;
        self
    }

    /// One of `levels`, ordered (`"type": "ordinal"`, `"levels": [...]`).
    pub fn ordinal(mut self, levels: Vec<f64>) -> Self {
        self.kind = InputKind::Ordinal(levels);
        self
    }

    /// On a log scale (`"scale": "log"`).
    pub fn log(mut self) -> Self {
        self.log = true;
        self
    }

    /// Held at `value` (`"fixed": value`).
    pub fn fixed(mut self, value: f64) -> Self {
        self.fixed = Some(value);
        self
    }

    /// The input's JSON object: the box, and the typing keys only when they say something.
    fn to_value(&self) -> serde_json::Value {
        let mut v =
            serde_json::json!({"name": self.name, "lower": self.lower, "upper": self.upper});
        match &self.kind {
            InputKind::Continuous => {}
            InputKind::Integer => v["type"] = "integer".into(),
            InputKind::Ordinal(levels) => {
                v["type"] = "ordinal".into();
                v["levels"] = levels.clone().into();
            }
        }
        if self.log {
            v["scale"] = "log".into();
        }
        if let Some(f) = self.fixed {
            v["fixed"] = f.into();
        }
        v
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
        let inputs: Vec<Value> = self.inputs.iter().map(Input::to_value).collect();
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

    #[test]
    fn typed_inputs_write_the_keys_a_config_entry_has() {
        let d = Description::new(
            vec![
                Input::new("n", 1.0, 12.0).integer(),
                Input::new("gain", 1e-3, 10.0).log(),
                Input::new("order", 1.0, 4.0).ordinal(vec![1.0, 2.0, 4.0]),
                Input::new("lambda", 0.0, 2.0).fixed(1.0),
                Input::new("m", 1.0, 64.0).integer().log(),
            ],
            vec!["J".into()],
        );
        assert_eq!(
            d.to_value()["inputs"],
            serde_json::json!([
                {"name": "n", "lower": 1.0, "upper": 12.0, "type": "integer"},
                {"name": "gain", "lower": 0.001, "upper": 10.0, "scale": "log"},
                {"name": "order", "lower": 1.0, "upper": 4.0, "type": "ordinal",
                 "levels": [1.0, 2.0, 4.0]},
                {"name": "lambda", "lower": 0.0, "upper": 2.0, "fixed": 1.0},
                {"name": "m", "lower": 1.0, "upper": 64.0, "type": "integer", "scale": "log"},
            ])
        );
    }
}
