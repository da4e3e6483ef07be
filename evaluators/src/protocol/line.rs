//! The line reader: `\n`-terminated lines, `\r\n` tolerated, blank lines skipped, over-long
//! lines consumed and reported without buffering past the limit.

use super::codes::MAX_LINE_BYTES;
use super::message::RpcError;
use std::io::{self, BufRead};

/// Why a line could not be used; the stream itself is still good and reading goes on.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum LineError {
    #[error("line of {bytes} bytes exceeds the limit of {limit} bytes")]
    TooLong { bytes: usize, limit: usize },
    #[error("line is not valid UTF-8 (at byte {valid_up_to})")]
    NotUtf8 { valid_up_to: usize },
}

impl LineError {
    /// The error a server answers such a line with: it could not be parsed, so id null.
    pub fn to_rpc_error(&self) -> RpcError {
        RpcError::parse_error(self)
    }
}

/// Reads `\n`-terminated lines, tolerating `\r\n`, skipping blank lines, and rejecting lines
/// over the limit without ever buffering more than the limit: an over-long line is consumed
/// to its end and reported, so one bad message does not end the session.
pub struct LineReader<R> {
    inner: R,
    limit: usize,
    buf: Vec<u8>,
}

impl<R: BufRead> LineReader<R> {
    pub fn new(inner: R) -> Self {
        Self::with_limit(inner, MAX_LINE_BYTES)
    }

    pub fn with_limit(inner: R, limit: usize) -> Self {
        LineReader {
            inner,
            limit,
            buf: Vec::new(),
        }
    }

    pub fn get_mut(&mut self) -> &mut R {
        &mut self.inner
    }

    /// The next non-blank line without its terminator; `Ok(None)` at end of stream (a last
    /// line without `\n` is still returned).
    pub fn next_line(&mut self) -> io::Result<Option<Result<&str, LineError>>> {
        loop {
            self.buf.clear();
            let mut total = 0usize;
            let mut overflow = false;
            let mut saw_any = false;
            loop {
                let chunk = match self.inner.fill_buf() {
                    Ok(c) => c,
                    Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                    Err(e) => return Err(e),
                };
                if chunk.is_empty() {
                    break;
                }
                saw_any = true;
                let (take, used, done) = match chunk.iter().position(|&b| b == b'\n') {
                    Some(p) => (p, p + 1, true),
                    None => (chunk.len(), chunk.len(), false),
                };
                total += take;
                // One extra byte for a trailing '\r', stripped below.
                if !overflow && self.buf.len() + take <= self.limit + 1 {
                    self.buf.extend_from_slice(&chunk[..take]);
                } else {
                    overflow = true;
                    self.buf.clear();
                }
                self.inner.consume(used);
                if done {
                    break;
                }
            }
            if !saw_any {
                return Ok(None);
            }
            if !overflow && self.buf.last() == Some(&b'\r') {
                self.buf.pop();
                total -= 1;
            }
            if overflow || self.buf.len() > self.limit {
                return Ok(Some(Err(LineError::TooLong {
                    bytes: total,
                    limit: self.limit,
                })));
            }
            if self.buf.iter().all(|b| b.is_ascii_whitespace()) {
                continue;
            }
            return Ok(Some(std::str::from_utf8(&self.buf).map_err(|e| {
                LineError::NotUtf8 {
                    valid_up_to: e.valid_up_to(),
                }
            })));
        }
    }
}
