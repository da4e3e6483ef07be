//! `describe`: its size protocol, and the parsing and checking of the description JSON into a
//! [`Problem`].

use super::error::{c_buf_message, PluginError};
use super::library::PluginLibrary;
use crate::{Input, Problem, RunDefaults, TraceSpec};
use serde_json::Value;

/// A description larger than this is refused rather than allocated (a corrupt size answer).
const MAX_DESCRIPTION_BYTES: i64 = 64 << 20;

/// The answer of `describe`: the raw JSON document and the [`Problem`] parsed from it.
#[derive(Clone, Debug, PartialEq)]
pub struct Described {
    pub json: Value,
    pub problem: Problem,
}

impl PluginLibrary {
    /// Calls `describe` for `config` (JSON object text; "" → defaults) and validates the answer.
    pub fn describe(&self, config: &str) -> Result<Described, PluginError> {
        let c_config = self.config_cstring(config)?;
        let path = &self.info.path;
        let invalid = |what: String| PluginError::InvalidDescription {
            path: path.clone(),
            what,
        };
        let mut buf = vec![0u8; 4096];
        // Ask, and ask again once with the size the plugin said it needs.
        for attempt in 0..2 {
            buf.fill(0);
            let cap = buf.len() as i64;
            // SAFETY: c_config is NUL-terminated; buf is valid for cap bytes.
            let n = unsafe { (self.describe_fn)(c_config.as_ptr(), buf.as_mut_ptr().cast(), cap) };
            if n < 0 {
                let needed = n.checked_neg().unwrap_or(i64::MAX);
                if needed > cap && needed <= MAX_DESCRIPTION_BYTES && attempt == 0 {
                    // The SDK answers -(bytes needed) so the full message can be fetched.
                    buf = vec![0u8; needed as usize];
                    continue;
                }
                let message = c_buf_message(&buf);
                let message = if message.is_empty() {
                    format!("describe returned {n} without a message")
                } else {
                    message
                };
                return Err(PluginError::Config {
                    path: path.clone(),
                    message,
                });
            }
            if n == 0 {
                return Err(invalid(
                    "describe returned 0, expected the number of bytes needed including the NUL"
                        .into(),
                ));
            }
            if n > MAX_DESCRIPTION_BYTES {
                return Err(invalid(format!(
                    "describe says it needs {n} bytes, more than the {MAX_DESCRIPTION_BYTES} accepted"
                )));
            }
            if n > cap {
                buf = vec![0u8; n as usize];
                continue;
            }
            let text = &buf[..n as usize - 1];
            if buf[n as usize - 1] != 0 || text.contains(&0) {
                return Err(invalid(format!(
                    "describe returned {n} but the text is not {} bytes followed by a NUL",
                    n - 1
                )));
            }
            let text = std::str::from_utf8(text)
                .map_err(|e| invalid(format!("describe wrote text that is not UTF-8 ({e})")))?;
            let mut described = parse_description(text).map_err(invalid)?;
            self.reconcile_traces(&mut described.problem)
                .map_err(invalid)?;
            return Ok(described);
        }
        Err(invalid(format!(
            "describe asked for a larger buffer again after being given the {} bytes it asked for",
            buf.len()
        )))
    }

    /// The traces a host can ask for: none at a negotiated minor 0 (a 1.0 table has no trace
    /// entry, whatever its description says); at 1.1 the declared ones, which need the entry.
    fn reconcile_traces(&self, problem: &mut Problem) -> Result<(), String> {
        if self.info.abi_minor == 0 {
            problem.traces.clear();
        } else if !problem.traces.is_empty() && self.trace_fn.is_none() {
            return Err(format!(
                "declares {} traces but its function table has no `trace` entry",
                problem.traces.len()
            ));
        }
        Ok(())
    }

    /// Everything `krigopt plugin info` shows, as one JSON document: `path`, `abi`
    /// ("1.1"), `entries` (the ABI 1.1 entries offered: `evaluate_batch`, `trace`), `flags`
    /// (names), `name`, `version`, `description` and `problem` (the description JSON for
    /// `config`, as the plugin wrote it).
    pub fn info_document(&self, config: &str) -> Result<Value, PluginError> {
        let described = self.describe(config)?;
        let i = &self.info;
        Ok(serde_json::json!({
            "path": i.path.display().to_string(),
            "abi": format!("{}.{}", i.abi_major, i.abi_minor),
            "entries": i.entries_1_1(),
            "flags": i.flag_names(),
            "name": i.name,
            "version": i.version,
            "description": i.description,
            "problem": described.json,
        }))
    }
}

/// Parses and checks a description JSON document (docs/plugin-abi.md), returning the message to put
/// after "invalid problem description:" on failure.
pub fn parse_description(text: &str) -> Result<Described, String> {
    let json: Value = serde_json::from_str(text).map_err(|e| {
        let start: String = text.chars().take(60).collect();
        format!("describe returned text that is not JSON ({e}); it starts with {start:?}")
    })?;
    let doc = json
        .as_object()
        .ok_or_else(|| format!("expected a JSON object, found {}", kind(&json)))?;
    for key in doc.keys() {
        if ![
            "inputs",
            "outputs",
            "stochastic",
            "run_defaults",
            "config",
            "traces",
            "objectives",
            "constraints",
        ]
        .contains(&key.as_str())
        {
            return Err(format!(
                "unknown key `{key}`; known keys: inputs, outputs, stochastic, run_defaults, \
                 config, traces, objectives, constraints"
            ));
        }
    }
    let inputs_v = doc
        .get("inputs")
        .and_then(Value::as_array)
        .ok_or("expected an array `inputs`")?;
    if inputs_v.is_empty() {
        return Err("`inputs` is empty, expected at least one input".into());
    }
    let mut inputs = Vec::with_capacity(inputs_v.len());
    for (i, v) in inputs_v.iter().enumerate() {
        let name = v
            .get("name")
            .and_then(Value::as_str)
            .ok_or_else(|| format!("inputs[{i}]: expected a string `name`"))?;
        let bound = |key: &str| {
            v.get(key)
                .and_then(Value::as_f64)
                .filter(|b| b.is_finite())
                .ok_or_else(|| format!("inputs[{i}] ({name}): expected a finite number `{key}`"))
        };
        let (lower, upper) = (bound("lower")?, bound("upper")?);
        if lower >= upper {
            return Err(format!(
                "inputs[{i}] ({name}): expected lower < upper, found lower = {lower}, upper = {upper}"
            ));
        }
        if inputs.iter().any(|p: &Input| p.name == name) {
            return Err(format!("inputs[{i}]: duplicate input name `{name}`"));
        }
        let typing = crate::input::read_typing(
            &format!("inputs[{i}] ({name})"),
            v.get("type"),
            v.get("scale"),
            v.get("levels"),
            v.get("fixed"),
        )?;
        inputs.push(typing.apply(Input::bounded(name, lower, upper)));
    }
    let outputs_v = doc
        .get("outputs")
        .and_then(Value::as_array)
        .ok_or("expected an array `outputs`")?;
    if outputs_v.is_empty() {
        return Err("`outputs` is empty, expected at least the objective".into());
    }
    let mut outputs = Vec::with_capacity(outputs_v.len());
    for (i, v) in outputs_v.iter().enumerate() {
        let name = v
            .get("name")
            .and_then(Value::as_str)
            .ok_or_else(|| format!("outputs[{i}]: expected an object with a string `name`"))?;
        outputs.push(name.to_owned());
    }
    if inputs.len() > i32::MAX as usize || outputs.len() > i32::MAX as usize {
        return Err("too many inputs or outputs for the ABI's int32 sizes".into());
    }
    let stochastic = match doc.get("stochastic") {
        None => false,
        Some(v) => v
            .as_bool()
            .ok_or_else(|| format!("`stochastic`: expected true or false, found {}", kind(v)))?,
    };
    let run_defaults = match doc.get("run_defaults") {
        None | Some(Value::Null) => RunDefaults::default(),
        Some(v) => {
            let m = v
                .as_object()
                .ok_or_else(|| format!("`run_defaults`: expected an object, found {}", kind(v)))?;
            let get = |key: &str| -> Result<Option<usize>, String> {
                match m.get(key) {
                    None => Ok(None),
                    Some(v) => v
                        .as_u64()
                        .and_then(|n| usize::try_from(n).ok())
                        .map(Some)
                        .ok_or_else(|| {
                            format!(
                                "`run_defaults.{key}`: expected a non-negative integer, found {v}"
                            )
                        }),
                }
            };
            RunDefaults {
                budget: get("budget")?,
                initial: get("initial")?,
                repeats: get("repeats")?,
            }
        }
    };
    let config = doc
        .get("config")
        .cloned()
        .unwrap_or_else(|| Value::Object(Default::default()));
    let traces = match doc.get("traces") {
        None | Some(Value::Null) => Vec::new(),
        Some(v) => parse_traces(v)?,
    };
    let (objectives, constraints) = crate::roles::parse_declared(doc)?;
    let problem = Problem {
        inputs,
        outputs,
        stochastic,
        run_defaults,
        config,
        traces,
        objectives,
        constraints,
    };
    problem.roles("the description")?;
    Ok(Described { json, problem })
}

/// `"traces":[{"name":"t","unit":"s"}, ...]` (ABI 1.1): unique non-empty names, optional units.
fn parse_traces(v: &Value) -> Result<Vec<TraceSpec>, String> {
    let items = v
        .as_array()
        .ok_or_else(|| format!("`traces`: expected an array, found {}", kind(v)))?;
    let mut traces: Vec<TraceSpec> = Vec::with_capacity(items.len());
    for (i, t) in items.iter().enumerate() {
        let obj = t
            .as_object()
            .ok_or_else(|| format!("traces[{i}]: expected an object, found {}", kind(t)))?;
        if let Some(key) = obj.keys().find(|k| *k != "name" && *k != "unit") {
            return Err(format!(
                "traces[{i}]: unknown key `{key}`; known keys: name, unit"
            ));
        }
        let name = obj
            .get("name")
            .and_then(Value::as_str)
            .filter(|n| !n.trim().is_empty())
            .ok_or_else(|| format!("traces[{i}]: expected a non-empty string `name`"))?;
        let unit = match obj.get("unit") {
            None | Some(Value::Null) => None,
            Some(Value::String(u)) => Some(u.clone()),
            Some(other) => {
                return Err(format!(
                    "traces[{i}] ({name}): `unit` must be a string, found {}",
                    kind(other)
                ))
            }
        };
        if traces.iter().any(|t| t.name == name) {
            return Err(format!("traces[{i}]: duplicate trace name `{name}`"));
        }
        traces.push(TraceSpec {
            name: name.to_owned(),
            unit,
        });
    }
    if traces.len() > i32::MAX as usize {
        return Err("too many traces for the ABI's int32 sizes".into());
    }
    Ok(traces)
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn declared_output_roles_are_parsed_and_checked() {
        let doc = |roles: &str| {
            format!(
                r#"{{"inputs":[{{"name":"a","lower":0,"upper":1}}],"outputs":[{{"name":"J"}},{{"name":"unstable"}}]{roles}}}"#
            )
        };
        let d =
            parse_description(&doc(r#","constraints":[{"output":"unstable","upper":0}]"#)).unwrap();
        assert_eq!(d.problem.constraints[0].output, "unstable");
        assert_eq!(d.problem.constraints[0].upper, Some(0.0));
        let r = d.problem.roles("p").unwrap();
        assert_eq!(r.constraints[0].index, 1);
        for (roles, expected) in [
            (r#","constraints":[{"output":"ise","upper":0}]"#, "'ise'"),
            (
                r#","constraints":[{"output":"unstable","lower":1,"upper":0}]"#,
                "upper = 0 is below lower = 1",
            ),
            (r#","constraints":[{"output":"unstable","uper":0}]"#, "uper"),
            (r#","objectives":["J","J"]"#, "named twice"),
            (
                r#","objectives":["unstable"],"constraints":[{"output":"unstable","upper":0}]"#,
                "cannot also be a constraint",
            ),
        ] {
            let m = parse_description(&doc(roles)).unwrap_err();
            assert!(m.contains(expected), "{roles}: {m}");
        }
    }

    #[test]
    fn description_parsing_checks_everything() {
        let ok = r#"{"inputs":[{"name":"a","lower":0,"upper":1}],"outputs":[{"name":"J"},{"name":"ise"}],
                    "stochastic":true,"run_defaults":{"budget":150,"initial":50,"repeats":10},"config":{"k":1}}"#;
        let d = parse_description(ok).unwrap();
        assert_eq!(d.problem.outputs, vec!["J", "ise"]);
        assert!(d.problem.traces.is_empty());
        let traced = r#"{"inputs":[{"name":"a","lower":0,"upper":1}],"outputs":[{"name":"J"}],
                    "traces":[{"name":"t","unit":"s"},{"name":"df"}]}"#;
        let t = parse_description(traced).unwrap();
        assert_eq!(
            t.problem.traces,
            [
                TraceSpec {
                    name: "t".into(),
                    unit: Some("s".into())
                },
                TraceSpec {
                    name: "df".into(),
                    unit: None
                }
            ]
        );
        assert!(d.problem.stochastic);
        assert_eq!(d.problem.run_defaults.repeats, Some(10));
        // Typed inputs (issue 14): read as declared; a bounds-only input stays untyped.
        let typed = r#"{"inputs":[{"name":"n","lower":1,"upper":8,"type":"integer","scale":"log"},
                    {"name":"k","lower":1,"upper":4,"type":"ordinal","levels":[1,2,4]},
                    {"name":"l","lower":0,"upper":2,"fixed":1}],"outputs":[{"name":"J"}]}"#;
        let t = parse_description(typed).unwrap().problem.inputs;
        assert_eq!(t[0].kind, Some(crate::InputType::Integer));
        assert_eq!(t[0].scale, Some(crate::ScaleName::Log));
        assert_eq!(t[1].levels, Some(vec![1.0, 2.0, 4.0]));
        assert_eq!((t[2].kind, t[2].fixed), (None, Some(1.0)));
        assert!(!d.problem.inputs[0].is_typed());
        for (text, needle) in [
            ("nope", "not JSON"),
            ("[]", "expected a JSON object"),
            (
                r#"{"inputs":[],"outputs":[{"name":"y"}]}"#,
                "`inputs` is empty",
            ),
            (
                r#"{"inputs":[{"name":"a","lower":1,"upper":0}],"outputs":[{"name":"y"}]}"#,
                "lower < upper",
            ),
            (
                r#"{"inputs":[{"name":"a","lower":0}],"outputs":[{"name":"y"}]}"#,
                "`upper`",
            ),
            (
                r#"{"inputs":[{"name":"a","lower":0,"upper":1}],"outputs":[]}"#,
                "`outputs` is empty",
            ),
            (
                r#"{"inputs":[{"name":"a","lower":0,"upper":1,"type":"integr"}],"outputs":[{"name":"y"}]}"#,
                "inputs[0] (a): `type`: expected one of continuous, integer, ordinal",
            ),
            (
                r#"{"inputs":[{"name":"a","lower":0,"upper":1,"levels":"1,2"}],"outputs":[{"name":"y"}]}"#,
                "inputs[0] (a): `levels`: expected an array",
            ),
            (
                r#"{"inputs":[{"name":"a","lower":0,"upper":1}],"outputs":[{"name":"y"}],"extra":1}"#,
                "unknown key `extra`",
            ),
            (
                r#"{"inputs":[{"name":"a","lower":0,"upper":1}],"outputs":[{"name":"y"}],"traces":{}}"#,
                "`traces`: expected an array",
            ),
            (
                r#"{"inputs":[{"name":"a","lower":0,"upper":1}],"outputs":[{"name":"y"}],"traces":[{"name":"t"},{"name":"t"}]}"#,
                "duplicate trace name `t`",
            ),
            (
                r#"{"inputs":[{"name":"a","lower":0,"upper":1}],"outputs":[{"name":"y"}],"traces":[{"name":""}]}"#,
                "traces[0]: expected a non-empty string `name`",
            ),
            (
                r#"{"inputs":[{"name":"a","lower":0,"upper":1}],"outputs":[{"name":"y"}],"traces":[{"name":"t","units":"s"}]}"#,
                "unknown key `units`",
            ),
        ] {
            let e = parse_description(text).unwrap_err();
            assert!(e.contains(needle), "{text}: {e}");
        }
    }
}
