//! The server loop (for `krigopt serve` and workers written in Rust): one response per request,
//! an error response per bad line, each flushed at once.

use super::line::LineReader;
use super::message::{Request, Response, RpcError};
use super::parse::parse_request;
use serde_json::Value;
use std::io::{self, BufRead};

/// The server half of the framing rules, for `krigopt serve` and for workers written in Rust:
/// reads requests from `input` until EOF, answers each with `handler`'s result, and answers
/// every bad line (over-long, not UTF-8, not JSON, not a request) with the matching error
/// instead of stopping. Each response is flushed at once: the peer waits for it.
///
/// Returns at EOF (the clean end of a session, with or without a prior `shutdown`) or when
/// writing fails (the peer is gone). Requests are answered in order; a server that wants to
/// answer out of order runs its own loop with [`LineReader`] and [`parse_request`].
pub fn run_server<R: BufRead, W: io::Write>(
    input: R,
    mut output: W,
    mut handler: impl FnMut(&Request) -> Result<Value, RpcError>,
) -> io::Result<()> {
    let mut lines = LineReader::new(input);
    while let Some(line) = lines.next_line()? {
        let response = match line {
            Err(e) => Response::from_error(None, e.to_rpc_error()),
            Ok(text) => match parse_request(text) {
                Err(rejection) => rejection.into_response(),
                Ok(req) => Response {
                    id: Some(req.id.clone()),
                    outcome: handler(&req),
                },
            },
        };
        output.write_all(response.to_line().as_bytes())?;
        output.flush()?;
    }
    Ok(())
}
