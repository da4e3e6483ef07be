//! The typed params and results of the methods: `initialize` of both directions, the exec
//! methods (`evaluate`, and the optional `evaluate_batch` and `trace`) and the declarations they
//! carry.

use super::codes::{PROTOCOL_VERSION, SUPPORTED_VERSIONS};
use super::message::RpcError;
use super::numbers::{lenient_f64, lenient_f64_option, lenient_f64_vec, Num};
use crate::TraceSpec;
use serde::de::{self, Deserializer};
use serde::ser::Serializer;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;

/// `{"versions":[1]}`: the versions a peer offers in `initialize`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct VersionOffer {
    pub versions: Vec<u32>,
}

/// `{"version":1}`: the version chosen in the `initialize` result.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct VersionChoice {
    pub version: u32,
}

/// The highest version both sides speak; no offer means version 1 (docs/protocol.md: a driver that
/// skips `initialize` gets version 1).
pub fn negotiate_version(offer: Option<&VersionOffer>) -> Result<u32, RpcError> {
    match offer {
        None => Ok(PROTOCOL_VERSION),
        Some(o) => o
            .versions
            .iter()
            .copied()
            .filter(|v| SUPPORTED_VERSIONS.contains(v))
            .max()
            .ok_or_else(|| RpcError::unsupported_version(&o.versions)),
    }
}

/// A program's name and version (`engine`, `client`, `evaluator`).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Software {
    pub name: String,
    #[serde(default)]
    pub version: String,
}

impl Software {
    /// This engine, as announced to workers and drivers.
    pub fn krigopt() -> Self {
        Software {
            name: "krigopt".into(),
            version: env!("CARGO_PKG_VERSION").into(),
        }
    }
}

/// `initialize` params of both directions: the engine sends `engine` and `options` to an exec
/// worker; a serve driver sends `client`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InitializeParams {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub protocol: Option<VersionOffer>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub engine: Option<Software>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub client: Option<Software>,
    /// The user's evaluator configuration, passed through untouched.
    #[serde(default, skip_serializing_if = "Value::is_null")]
    pub options: Value,
}

/// One input as declared on the wire (bounds read leniently so a typo'd `"inf"` bound reaches
/// the bounds check with a clear message instead of failing to parse). The typing keys
/// (`type`, `scale`, `levels`, `fixed`; docs/protocol.md) are optional and kept as JSON here, so
/// a wrong one gets a message naming the input and the key ([`InputDecl::to_input`]) instead of
/// failing the whole `initialize` result.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct InputDecl {
    pub name: String,
    #[serde(with = "lenient_f64")]
    pub lower: f64,
    #[serde(with = "lenient_f64")]
    pub upper: f64,
    #[serde(default, rename = "type", skip_serializing_if = "Option::is_none")]
    pub kind: Option<Value>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<Value>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub levels: Option<Value>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fixed: Option<Value>,
}

impl From<&crate::Input> for InputDecl {
    fn from(i: &crate::Input) -> Self {
        let json = |v: serde_json::Result<Value>| v.ok();
        InputDecl {
            name: i.name.clone(),
            lower: i.lower,
            upper: i.upper,
            kind: i.kind.and_then(|k| json(serde_json::to_value(k))),
            scale: i.scale.and_then(|s| json(serde_json::to_value(s))),
            levels: i.levels.as_ref().map(|l| Value::from(l.clone())),
            fixed: i.fixed.map(Value::from),
        }
    }
}

impl InputDecl {
    /// The declared input, its typing keys read (`at` names it in messages, e.g.
    /// `inputs[2] (n)`).
    pub fn to_input(&self, at: &str) -> Result<crate::Input, String> {
        let typing = crate::input::read_typing(
            at,
            self.kind.as_ref(),
            self.scale.as_ref(),
            self.levels.as_ref(),
            self.fixed.as_ref(),
        )?;
        Ok(typing.apply(crate::Input::bounded(
            self.name.clone(),
            self.lower,
            self.upper,
        )))
    }
}

#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct OutputDecl {
    pub name: String,
}

/// A problem as declared on the wire: `{"inputs":[...], "outputs":[{"name":"J"}, ...]}`.
/// `stochastic` is an optional extension (absent: the engine assumes seed-dependent results).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ProblemDecl {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inputs: Option<Vec<InputDecl>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outputs: Option<Vec<OutputDecl>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stochastic: Option<bool>,
    /// The time series `trace` records, in column order: `[{"name":"t","unit":"s"}, ...]`.
    /// Declared together with `capabilities.traces`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub traces: Option<Vec<TraceSpec>>,
    /// The objectives by output name (absent: the first output); docs/protocol.md.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub objectives: Option<Vec<String>>,
    /// Constraints on outputs: `[{"output":"g1","upper":0}]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub constraints: Option<Vec<crate::roles::ConstraintSpec>>,
}

/// `{"max_concurrency":N, "batch":true, "traces":true}`: how many requests a worker accepts
/// at once, and which optional methods it answers (absent: false).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Capabilities {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_concurrency: Option<usize>,
    /// The worker answers `evaluate_batch`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub batch: Option<bool>,
    /// The worker answers `trace` (its problem declares `traces`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub traces: Option<bool>,
}

/// An exec worker's `initialize` result; every field is optional.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ExecInitializeResult {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub protocol: Option<VersionChoice>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub evaluator: Option<Software>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub problem: Option<ProblemDecl>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub capabilities: Option<Capabilities>,
}

/// `evaluate` params (also the one-shot stdin object).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvaluateParams {
    pub trial: u64,
    #[serde(default)]
    pub replicate: u32,
    #[serde(with = "lenient_f64_vec")]
    pub x: Vec<f64>,
    #[serde(default)]
    pub seed: u64,
}

/// `evaluate` result. A model failure is data (`Failed`), not a JSON-RPC error.
#[derive(Clone, Debug, PartialEq)]
pub enum EvaluateResult {
    Ok {
        y: f64,
        outputs: BTreeMap<String, f64>,
    },
    Failed {
        message: String,
    },
}

#[derive(Serialize, Deserialize)]
struct RawEvaluateResult {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    status: Option<String>,
    #[serde(
        default,
        with = "lenient_f64_option",
        skip_serializing_if = "Option::is_none"
    )]
    y: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    outputs: Option<BTreeMap<String, Num>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    message: Option<String>,
}

impl Serialize for EvaluateResult {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let raw = match self {
            EvaluateResult::Ok { y, outputs } => RawEvaluateResult {
                status: Some("ok".into()),
                y: Some(*y),
                outputs: (!outputs.is_empty())
                    .then(|| outputs.iter().map(|(k, v)| (k.clone(), Num(*v))).collect()),
                message: None,
            },
            EvaluateResult::Failed { message } => RawEvaluateResult {
                status: Some("failed".into()),
                y: None,
                outputs: None,
                message: Some(message.clone()),
            },
        };
        raw.serialize(s)
    }
}

impl<'de> Deserialize<'de> for EvaluateResult {
    /// `status` may be omitted when `y` is given (then it is a success); a failure's message
    /// defaults to "failed".
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let raw = RawEvaluateResult::deserialize(d)?;
        match raw.status.as_deref() {
            Some("ok") | None => {
                let y = raw.y.ok_or_else(|| de::Error::missing_field("y"))?;
                let outputs = raw
                    .outputs
                    .unwrap_or_default()
                    .into_iter()
                    .map(|(k, v)| (k, v.0))
                    .collect();
                Ok(EvaluateResult::Ok { y, outputs })
            }
            Some("failed") => Ok(EvaluateResult::Failed {
                message: raw.message.unwrap_or_else(|| "failed".into()),
            }),
            Some(other) => Err(de::Error::custom(format!(
                "status must be \"ok\" or \"failed\", found {other:?}"
            ))),
        }
    }
}

/// `evaluate_batch` params: `{"jobs":[<evaluate params>, ...]}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvaluateBatchParams {
    pub jobs: Vec<EvaluateParams>,
}

/// `evaluate_batch` result: `{"results":[<evaluate result>, ...]}`, one per job, in order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvaluateBatchResult {
    pub results: Vec<EvaluateResult>,
}

fn one() -> u64 {
    1
}

/// `trace` params: `{"x":[...], "seed":123, "every":1}` (`every` defaults to 1: every sample
/// of the worker's own sampling).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TraceParams {
    #[serde(with = "lenient_f64_vec")]
    pub x: Vec<f64>,
    #[serde(default)]
    pub seed: u64,
    #[serde(default = "one")]
    pub every: u64,
}

/// `trace` result: `{"status":"ok", "columns":{"t":[...], "df":[...]}, "y":0.01,
/// "outputs":{...}}` (`y` and `outputs` optional: the evaluation's results), or
/// `{"status":"failed", "message":"..."}`. Column values follow the number rules (`null` is
/// NaN).
#[derive(Clone, Debug, PartialEq)]
pub enum TraceResult {
    Ok {
        columns: BTreeMap<String, Vec<f64>>,
        y: Option<f64>,
        outputs: BTreeMap<String, f64>,
    },
    Failed {
        message: String,
    },
}

#[derive(Serialize, Deserialize)]
struct RawTraceResult {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    status: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    columns: Option<BTreeMap<String, Vec<Num>>>,
    #[serde(
        default,
        with = "lenient_f64_option",
        skip_serializing_if = "Option::is_none"
    )]
    y: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    outputs: Option<BTreeMap<String, Num>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    message: Option<String>,
}

impl Serialize for TraceResult {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let raw = match self {
            TraceResult::Ok {
                columns,
                y,
                outputs,
            } => RawTraceResult {
                status: Some("ok".into()),
                columns: Some(
                    columns
                        .iter()
                        .map(|(k, v)| (k.clone(), v.iter().map(|x| Num(*x)).collect()))
                        .collect(),
                ),
                y: *y,
                outputs: (!outputs.is_empty())
                    .then(|| outputs.iter().map(|(k, v)| (k.clone(), Num(*v))).collect()),
                message: None,
            },
            TraceResult::Failed { message } => RawTraceResult {
                status: Some("failed".into()),
                columns: None,
                y: None,
                outputs: None,
                message: Some(message.clone()),
            },
        };
        raw.serialize(s)
    }
}

impl<'de> Deserialize<'de> for TraceResult {
    /// `status` may be omitted when `columns` is given; a failure's message defaults to
    /// "failed".
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let raw = RawTraceResult::deserialize(d)?;
        match raw.status.as_deref() {
            Some("ok") | None => {
                let columns = raw
                    .columns
                    .ok_or_else(|| de::Error::missing_field("columns"))?
                    .into_iter()
                    .map(|(k, v)| (k, v.into_iter().map(|n| n.0).collect()))
                    .collect();
                let outputs = raw
                    .outputs
                    .unwrap_or_default()
                    .into_iter()
                    .map(|(k, v)| (k, v.0))
                    .collect();
                Ok(TraceResult::Ok {
                    columns,
                    y: raw.y,
                    outputs,
                })
            }
            Some("failed") => Ok(TraceResult::Failed {
                message: raw.message.unwrap_or_else(|| "failed".into()),
            }),
            Some(other) => Err(de::Error::custom(format!(
                "status must be \"ok\" or \"failed\", found {other:?}"
            ))),
        }
    }
}
