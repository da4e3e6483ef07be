//! The constants of docs/protocol.md: the JSON-RPC version, the protocol versions, the line
//! limit, the error codes and the method names of both directions.

/// The `jsonrpc` member every message carries.
pub const JSONRPC: &str = "2.0";
/// The protocol version this build speaks.
pub const PROTOCOL_VERSION: u32 = 1;
/// Every protocol version this build speaks (for `initialize` negotiation).
pub const SUPPORTED_VERSIONS: &[u32] = &[PROTOCOL_VERSION];
/// Longest accepted line in bytes, not counting the `\n` / `\r\n` terminator.
pub const MAX_LINE_BYTES: usize = 1 << 20;
/// Longest accepted response to a `trace` request: a trace at full rate is larger than an
/// ordinary message (the microgrid's 22 001 samples × 13 columns are about 5 MB of JSON), so
/// this one response may be up to 64 MiB.
pub const MAX_TRACE_LINE_BYTES: usize = 64 << 20;

/// Invalid JSON (the response's `id` is then null).
pub const PARSE_ERROR: i64 = -32700;
/// Valid JSON that is not a request object.
pub const INVALID_REQUEST: i64 = -32600;
pub const METHOD_NOT_FOUND: i64 = -32601;
/// The message names the field and says what was expected vs. found.
pub const INVALID_PARAMS: i64 = -32602;
pub const INTERNAL_ERROR: i64 = -32603;
/// No common protocol version; `data` is `{"supported":[1]}`.
pub const UNSUPPORTED_VERSION: i64 = -32001;
pub const UNKNOWN_TRIAL: i64 = -32002;
pub const ALREADY_TOLD: i64 = -32003;

/// Method names of both directions.
pub mod method {
    pub const INITIALIZE: &str = "initialize";
    pub const EVALUATE: &str = "evaluate";
    /// Optional (a worker that declares `capabilities.batch`): many `evaluate`s in one request.
    pub const EVALUATE_BATCH: &str = "evaluate_batch";
    /// Optional (a worker that declares `capabilities.traces`): the time series of one
    /// evaluation.
    pub const TRACE: &str = "trace";
    pub const SHUTDOWN: &str = "shutdown";
    pub const ASK: &str = "ask";
    pub const TELL: &str = "tell";
    pub const BEST: &str = "best";
    pub const STATUS: &str = "status";
    pub const CHECKPOINT: &str = "checkpoint";
}
