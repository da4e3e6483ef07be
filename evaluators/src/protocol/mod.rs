//! The stdio protocol of docs/protocol.md: JSON-RPC 2.0 messages, one per line.
//!
//! Both directions use this module: the `--exec` host ([`crate::process`]) is a client that
//! talks to evaluator workers, and `krigopt serve` is a server that answers drivers. It holds
//! only what both need: message types and their classification, the line reader with its
//! 1 MiB limit, lenient number handling, and the typed params/results of the exec methods.
//!
//! Numbers: serde_json (with the workspace's `float_roundtrip` feature) prints the shortest
//! representation that reads back to the same double and parses it back exactly, so finite
//! values survive a round trip bit for bit. Non-finite values have no JSON spelling; they are
//! written as `null` and read back from `null` or the strings `"nan"`, `"inf"`, `"-inf"`.
//! Python's `json.dumps` writes the non-JSON literals `NaN` / `Infinity` unless told otherwise;
//! [`parse_json_lenient`] accepts those too rather than treating a common evaluator-script
//! mistake as a corrupt stream.
//!
//! Files: `codes` (constants and method names), `message` (ids, errors, requests, responses),
//! `decode` (typed decoding with field paths), `numbers` (non-finite numbers), `parse` (a line
//! → a message), `line` (the line reader), `server` (the server loop), `params` (typed params
//! and results).

mod codes;
mod decode;
mod line;
mod message;
mod numbers;
mod params;
mod parse;
mod server;

pub use codes::*;
pub use decode::{decode_at_path, plain_serde_message};
pub use line::{LineError, LineReader};
pub use message::{parse_params, Id, Message, Rejection, Request, Response, RpcError};
pub use numbers::{
    lenient_f64, lenient_f64_map, lenient_f64_option, lenient_f64_vec, parse_json_lenient,
    parse_special_float, Num,
};
pub use params::*;
pub use parse::{parse_message, parse_request, parse_response};
pub use server::run_server;
