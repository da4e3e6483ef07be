//! Fuzz targets of krigopt, usable two ways:
//!
//! - by cargo-fuzz / libFuzzer (`fuzz_targets/*.rs`, nightly): coverage-guided;
//! - by the libFuzzer-free [`smoke`] loop (`src/bin/smoke.rs`, any toolchain): seeds from
//!   `seeds/<target>/` mutated by a fixed-seed PRNG for a given time, with a crude novelty
//!   signal (the outcome class of each input) standing in for coverage.
//!
//! Each target takes arbitrary bytes, must not panic, and checks the properties a user relies
//! on beyond "no crash": what the engine writes it can read back (protocol lines, checkpoints),
//! and every error names the file it is about (configuration, checkpoint). A violated property
//! panics, so both drivers report it like a crash.

use krigopt::checkpoint::{self, MAGIC};
use krigopt::settings::evaluator::EvaluatorOverrides;
use krigopt::settings::file::FileConfig;
use krigopt::settings::search::SearchOverrides;
use krigopt::run::RunState;
use krigopt_evaluators::protocol::{
    parse_json_lenient, parse_message, parse_request, parse_response, parse_special_float,
    EvaluateParams, EvaluateResult, ExecInitializeResult, InitializeParams, LineError, LineReader,
    Request, Response, MAX_LINE_BYTES,
};
use krigopt_evaluators::RunDefaults;
use serde_json::Value;
use std::io::Cursor;
use std::path::Path;

// ---------------------------------------------------------------------------------------------
// protocol_line
// ---------------------------------------------------------------------------------------------

/// Feeds `data` as a byte stream to [`LineReader`] (with the real 1 MiB limit and with a tiny
/// one, so the over-long path is reached by small inputs) and every line it yields to the
/// request/response parsers. Checks: the reader makes progress and honours its contract
/// (no terminator, no blank line, no line over the limit, `TooLong` only when too long);
/// whatever parses re-serialises to one line that parses back to the same message; a rejected
/// line's error response is itself a valid response.
pub fn protocol_line(data: &[u8]) {
    protocol_line_class(data);
}

/// [`protocol_line`], returning the outcome class of the input for the smoke driver.
fn protocol_line_class(data: &[u8]) -> u64 {
    let mut class = Class::default();
    for limit in [MAX_LINE_BYTES, 16] {
        let mut reader = LineReader::with_limit(Cursor::new(data), limit);
        let mut lines = 0usize;
        while let Some(line) = reader.next_line().expect("reading a Cursor cannot fail") {
            lines += 1;
            assert!(lines <= data.len(), "more lines than input bytes");
            match line {
                Ok(text) => {
                    assert!(text.len() <= limit, "a line of {} bytes passed", text.len());
                    assert!(!text.contains('\n'), "a line kept its terminator");
                    assert!(
                        !text.bytes().all(|b| b.is_ascii_whitespace()),
                        "a blank line was returned"
                    );
                    class.add(&check_line(text));
                }
                Err(LineError::TooLong { bytes, limit: l }) => {
                    assert_eq!(l, limit);
                    assert!(bytes > limit, "TooLong for {bytes} bytes, limit {limit}");
                    class.add("too long");
                }
                Err(LineError::NotUtf8 { .. }) => class.add("not utf8"),
            }
        }
    }
    if let Ok(text) = std::str::from_utf8(data) {
        class.add(&check_line(text));
    }
    class.0
}

/// One serialised message must be exactly one `\n`-terminated line.
fn one_line(line: &str) -> &str {
    let body = line
        .strip_suffix('\n')
        .unwrap_or_else(|| panic!("to_line without a newline: {line:?}"));
    assert!(
        !body.contains('\n'),
        "to_line wrote an embedded newline: {line:?}"
    );
    body
}

fn check_request_round_trip(req: &Request) {
    let line = req.to_line();
    let back = parse_request(one_line(&line))
        .unwrap_or_else(|e| panic!("own request line does not parse: {line:?}: {e:?}"));
    assert_eq!(&back, req, "request round trip changed it: {line:?}");
}

fn check_response_round_trip(resp: &Response) {
    let line = resp.to_line();
    let back = parse_response(one_line(&line))
        .unwrap_or_else(|e| panic!("own response line does not parse: {line:?}: {e:?}"));
    assert_eq!(&back, resp, "response round trip changed it: {line:?}");
}

/// Checks one line; returns a description of what happened to it (its outcome class).
fn check_line(text: &str) -> String {
    let mut what = String::new();
    what.push_str(if parse_json_lenient(text).is_ok() {
        "json "
    } else {
        "not-json "
    });
    let _ = parse_special_float(text);
    let _ = parse_message(text);
    match parse_request(text) {
        Ok(req) => {
            check_request_round_trip(&req);
            // The typed params of the exec and serve methods (custom float decoding).
            what.push_str(&format!("request {} ", req.method.len().min(12)));
            what.push_str(&outcome(&req.params::<EvaluateParams>()));
            what.push_str(&outcome(&req.params::<InitializeParams>()));
        }
        Err(rejection) => {
            what.push_str(&format!("rejected {} ", rejection.error.code));
            what.push_str(&rejection.error.message);
            check_response_round_trip(&rejection.into_response());
        }
    }
    if let Ok(resp) = parse_response(text) {
        check_response_round_trip(&resp);
        what.push_str(&outcome(&resp.clone().into_result::<EvaluateResult>()));
        what.push_str(&outcome(&resp.into_result::<ExecInitializeResult>()));
    }
    what
}

fn outcome<T, E: std::fmt::Debug>(r: &Result<T, E>) -> String {
    match r {
        Ok(_) => "ok ".into(),
        Err(e) => format!("{e:?} "),
    }
}

// ---------------------------------------------------------------------------------------------
// config_file
// ---------------------------------------------------------------------------------------------

/// Parses `data` as TOML and as JSON, as `FileConfig::read` does, and gives what parses to
/// [`FileConfig::from_value`]; an accepted file then goes through what `run` does next with it
/// (evaluator choice, options, timeout, strategy resolution). Checks: no panic, and every
/// error message names the file.
pub fn config_file(data: &[u8]) {
    config_file_class(data);
}

fn config_file_class(data: &[u8]) -> u64 {
    let mut class = Class::default();
    let Ok(text) = std::str::from_utf8(data) else {
        return 1;
    };
    match toml::from_str::<toml::Table>(text) {
        Ok(table) => {
            if let Ok(v) = serde_json::to_value(table) {
                class.add(&check_config(Path::new("fuzz.toml"), &v));
            }
        }
        // Not the message: TOML errors are too varied to be a useful novelty signal.
        Err(_) => class.add("toml error"),
    }
    if let Ok(v) = serde_json::from_str::<Value>(text) {
        class.add(&check_config(Path::new("fuzz.json"), &v));
    }
    class.0
}

fn check_config(path: &Path, root: &Value) -> String {
    let file = match FileConfig::from_value(path, root) {
        Ok(f) => f,
        Err(e) => {
            let m = e.to_string();
            assert!(m.contains("fuzz."), "the error does not name the file: {m}");
            return m;
        }
    };
    let args = EvaluatorOverrides::default();
    let mut what = String::from("accepted ");
    what.push_str(&outcome(&args.choice(&file)));
    what.push_str(&outcome(&args.options(&file)));
    what.push_str(&outcome(&args.timeout(&file)));
    let dim = file
        .problem
        .as_ref()
        .map_or(2, |p| p.inputs.len())
        .clamp(1, 50);
    match SearchOverrides::from_file(&file).resolve(dim, &RunDefaults::default()) {
        Ok(settings) => what.push_str(&outcome(&settings.optimizer_config())),
        Err(e) => what.push_str(&e.0),
    }
    what
}

// ---------------------------------------------------------------------------------------------
// checkpoint
// ---------------------------------------------------------------------------------------------

/// FNV-1a 64 as the checkpoint envelope uses (private there; restated so that inputs can be
/// wrapped in a valid envelope).
fn fnv1a(data: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in data {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// `payload` in a well-formed envelope (magic, version, length, checksum).
pub fn envelope(payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(28 + payload.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&checkpoint::FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&fnv1a(payload).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// Gives `data` to `checkpoint::decode::<RunState>` twice: as a whole file (the envelope
/// checks), and wrapped in a valid envelope (so arbitrary bytes reach the bincode decoder of
/// the run state, which a checksum would otherwise guard). Checks: no panic; an error names
/// the file; a decoded state encodes, decodes again, and encodes to the same bytes.
pub fn checkpoint(data: &[u8]) {
    checkpoint_class(data);
}

fn checkpoint_class(data: &[u8]) -> u64 {
    let mut class = Class::default();
    class.add(&check_decoded(data));
    class.add(&check_decoded(&envelope(data)));
    class.0
}

fn check_decoded(bytes: &[u8]) -> String {
    let path = Path::new("fuzz-checkpoint.bin");
    match checkpoint::decode::<RunState>(bytes, path) {
        Ok(state) => {
            let again = checkpoint::encode(&state).expect("a decoded state encodes");
            let state2: RunState = checkpoint::decode(&again, path)
                .unwrap_or_else(|e| panic!("own encoding does not decode: {e}"));
            let third = checkpoint::encode(&state2).expect("encodes");
            assert_eq!(
                again, third,
                "encode(decode(encode(s))) differs from encode(s)"
            );
            // What `--resume` reads first.
            let _ = state2.optimizer.evaluations();
            let _ = state2.optimizer.best();
            let _ = state2.optimizer.pending();
            let _ = state2.optimizer.phase();
            format!("decoded {}", state2.optimizer.trials().len().min(64))
        }
        Err(e) => {
            let m = e.to_string();
            assert!(
                m.contains("fuzz-checkpoint.bin"),
                "the error does not name the file: {m}"
            );
            m
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The libFuzzer-free driver
// ---------------------------------------------------------------------------------------------

pub const TARGETS: &[&str] = &["protocol_line", "config_file", "checkpoint"];

/// The target function of a name; it returns the input's outcome class (see [`Class`]).
pub fn target(name: &str) -> Option<fn(&[u8]) -> u64> {
    match name {
        "protocol_line" => Some(protocol_line_class),
        "config_file" => Some(config_file_class),
        "checkpoint" => Some(checkpoint_class),
        _ => None,
    }
}

/// The smoke driver's stand-in for coverage: a hash of what the target did with an input
/// (which parser accepted it, which error it got), with digits and quoted text removed so
/// that error messages echoing the input do not make every input "new".
#[derive(Default)]
struct Class(u64);

impl Class {
    fn add(&mut self, what: &str) {
        let mut in_quote = false;
        let mut h = self.0 ^ 0xcbf2_9ce4_8422_2325;
        for c in what.chars().take(80) {
            if c == '\'' || c == '`' || c == '"' {
                in_quote = !in_quote;
                continue;
            }
            if in_quote || c.is_ascii_digit() {
                continue;
            }
            h ^= u64::from(c);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        self.0 = h;
    }
}

/// xorshift64*: small, fast, and reproducible from its seed.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }
}

/// Tokens worth inserting whole: JSON-RPC, TOML and number spellings a byte-level mutator
/// would take long to assemble.
const DICTIONARY: &[&[u8]] = &[
    b"{",
    b"}",
    b"[",
    b"]",
    b"\"",
    b":",
    b",",
    b"\n",
    b"\r\n",
    b"=",
    b"[[",
    b"]]",
    b"null",
    b"true",
    b"NaN",
    b"-Infinity",
    b"Infinity",
    b"\"nan\"",
    b"\"-inf\"",
    b"1e308",
    b"-0",
    b"1e400",
    b"18446744073709551616",
    b"-9223372036854775809",
    b"\\u0000",
    b"\\ud800",
    b"\"jsonrpc\":\"2.0\"",
    b"\"id\":",
    b"\"method\":",
    b"\"params\":",
    b"\"result\":",
    b"\"error\":",
    b"\"x\":",
    b"\"seed\":",
    b"\"status\":",
    b"\"y\":",
    b"[problem]",
    b"[[problem.inputs]]",
    b"[strategy]",
    b"[run]",
    b"[kriging]",
    b"[evaluator]",
    b"eval_timeout = ",
    b"budget = ",
    b"initial = ",
    b"lower = ",
    b"upper = ",
    b"name = ",
    b"1e30",
    b"1e-320",
    b"0xff",
    b"\xff",
    b"\xc3\x28",
    b"\x00",
];

fn mutate(rng: &mut Rng, input: &[u8], pool: &[Vec<u8>]) -> Vec<u8> {
    let mut v = input.to_vec();
    let rounds = 1 + rng.below(6);
    for _ in 0..rounds {
        let len = v.len();
        match rng.below(9) {
            0 if len > 0 => {
                let i = rng.below(len);
                v[i] ^= 1 << rng.below(8);
            }
            1 if len > 0 => {
                let i = rng.below(len);
                v[i] = [0u8, 0xff, 0x7f, 0x80, b'0', b'9', b'"', b'\n'][rng.below(8)];
            }
            2 if len > 0 => {
                let i = rng.below(len);
                let n = 1 + rng.below((len - i).min(16));
                v.drain(i..i + n);
            }
            3 => {
                let i = rng.below(len + 1);
                let tok = DICTIONARY[rng.below(DICTIONARY.len())];
                v.splice(i..i, tok.iter().copied());
            }
            4 if len > 0 => {
                // Duplicate a chunk (long lines, repeated tables, nested brackets).
                let i = rng.below(len);
                let n = 1 + rng.below((len - i).min(64));
                let chunk = v[i..i + n].to_vec();
                let at = rng.below(len + 1);
                v.splice(at..at, chunk);
            }
            5 if !pool.is_empty() => {
                // Splice: our head, another input's tail.
                let other = &pool[rng.below(pool.len())];
                let cut = rng.below(len + 1);
                let from = rng.below(other.len() + 1);
                v.truncate(cut);
                v.extend_from_slice(&other[from..]);
            }
            6 if len >= 8 => {
                // Overwrite an aligned word with an extreme integer (lengths, counts, tags).
                let i = rng.below(len - 7);
                let w: u64 =
                    [0, 1, u64::MAX, u64::MAX / 2, 1 << 32, 250, 251, 252, 253][rng.below(9)];
                v[i..i + 8].copy_from_slice(&w.to_le_bytes());
            }
            7 if len > 0 => {
                let i = rng.below(len);
                v[i] = v[i].wrapping_add(rng.below(5) as u8).wrapping_sub(2);
            }
            _ => {
                let i = rng.below(len + 1);
                v.insert(i, rng.next() as u8);
            }
        }
    }
    v.truncate(1 << 16);
    v
}

/// Reads the committed seeds of `target` (`seeds/<target>/*`).
pub fn seeds(target: &str) -> Vec<Vec<u8>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("seeds")
        .join(target);
    let mut out: Vec<Vec<u8>> = std::fs::read_dir(&dir)
        .map(|entries| {
            let mut paths: Vec<_> = entries.filter_map(Result::ok).map(|e| e.path()).collect();
            paths.sort();
            paths
                .into_iter()
                .filter_map(|p| std::fs::read(p).ok())
                .collect()
        })
        .unwrap_or_default();
    if out.is_empty() {
        out.push(Vec::new());
    }
    out
}

/// What a [`smoke`] run did.
#[derive(Debug, Default)]
pub struct SmokeReport {
    pub executions: u64,
    /// Inputs kept because their outcome class was new.
    pub pool: usize,
    /// Each distinct panic message, with the first input that caused it.
    pub crashes: Vec<(String, Vec<u8>)>,
}

/// Runs `target` on mutated seeds for `duration`, from the fixed PRNG `seed`. Panics are
/// caught and collected (one per distinct message), never propagated.
pub fn smoke(name: &str, duration: std::time::Duration, seed: u64) -> SmokeReport {
    let f = target(name).unwrap_or_else(|| panic!("unknown target {name}; known: {TARGETS:?}"));
    let mut pool = seeds(name);
    let n_seeds = pool.len();
    let mut seen = std::collections::HashSet::new();
    let mut report = SmokeReport::default();
    let mut rng = Rng(seed | 1);
    let last_panic = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
    let sink = last_panic.clone();
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let msg = match info.payload().downcast_ref::<&str>() {
            Some(s) => (*s).to_owned(),
            None => info
                .payload()
                .downcast_ref::<String>()
                .cloned()
                .unwrap_or_default(),
        };
        let loc = info
            .location()
            .map(|l| format!("{}:{}", l.file(), l.line()))
            .unwrap_or_default();
        if let Ok(mut s) = sink.lock() {
            *s = format!("{msg} (at {loc})");
        }
    }));
    let start = std::time::Instant::now();
    // Every seed once as it is, then mutants.
    let mut queue: Vec<Vec<u8>> = pool.clone();
    while start.elapsed() < duration {
        let input = match queue.pop() {
            Some(i) => i,
            None => {
                // Half the time a committed seed: the pool fills with near-junk, the seeds
                // hold the structure worth mutating.
                let from = if rng.below(2) == 0 {
                    n_seeds
                } else {
                    pool.len()
                };
                let base = pool[rng.below(from)].clone();
                mutate(&mut rng, &base, &pool)
            }
        };
        report.executions += 1;
        match std::panic::catch_unwind(|| f(&input)) {
            Err(_) => {
                let msg = last_panic.lock().map(|s| s.clone()).unwrap_or_default();
                if !report.crashes.iter().any(|(m, _)| *m == msg) {
                    report.crashes.push((msg, input.clone()));
                }
            }
            Ok(class) => {
                if seen.insert(class) && pool.len() < 4096 {
                    pool.push(input);
                }
            }
        }
    }
    std::panic::set_hook(previous);
    report.pool = pool.len();
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A short smoke run of every target on its seeds: quick enough for `cargo test`, and the
    /// seeds themselves must pass.
    #[test]
    fn every_target_survives_a_short_smoke_run() {
        for name in TARGETS {
            for s in seeds(name) {
                target(name).expect("target")(&s);
            }
            let r = smoke(name, std::time::Duration::from_secs(2), 42);
            assert!(r.executions > 0);
            assert!(
                r.crashes.is_empty(),
                "{name}: {} crash(es), first: {} on {:?}",
                r.crashes.len(),
                r.crashes[0].0,
                String::from_utf8_lossy(&r.crashes[0].1)
            );
        }
    }

    #[test]
    fn envelope_is_what_checkpoint_encode_writes() {
        let v: Vec<u64> = vec![1, 2, 3];
        let bytes = checkpoint::encode(&v).expect("encode");
        assert_eq!(envelope(&bytes[28..]), bytes);
    }
}
