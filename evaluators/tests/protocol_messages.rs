//! The stdio protocol layer: message round trips, classification of bad lines, the line
//! reader's limit and tolerance, and number handling.

use krigopt_evaluators::protocol::*;
use serde_json::{json, Value};
use std::io::{BufReader, Cursor};

#[test]
fn request_round_trip_with_integer_and_string_ids() {
    for id in [Id::Num(7), Id::Num(-3), Id::Str("abc-1".into())] {
        let r = Request::new(
            id.clone(),
            "evaluate",
            json!({"trial": 7, "x": [1.5, -2.0]}),
        );
        let line = r.to_line();
        assert!(line.ends_with('\n') && !line[..line.len() - 1].contains('\n'));
        let back = parse_request(line.trim_end()).unwrap();
        assert_eq!(back, r);
        assert!(matches!(parse_message(&line).unwrap(), Message::Request(_)));
    }
}

#[test]
fn response_round_trip_ok_and_error() {
    let ok = Response::ok(Id::Num(3), json!({"status": "ok", "y": 0.5}));
    assert_eq!(parse_response(&ok.to_line()).unwrap(), ok);

    let err = Response::err(
        Some(Id::Str("q".into())),
        UNSUPPORTED_VERSION,
        "unsupported",
        Some(json!({"supported": [1]})),
    );
    let line = err.to_line();
    assert!(line.contains("\"code\":-32001"), "{line}");
    assert_eq!(parse_response(&line).unwrap(), err);

    let null_id = Response::from_error(None, RpcError::parse_error("bad"));
    let line = null_id.to_line();
    assert!(line.contains("\"id\":null"), "{line}");
    assert_eq!(parse_response(&line).unwrap(), null_id);

    let typed: EvaluateResult = ok.into_result().unwrap();
    assert_eq!(
        typed,
        EvaluateResult::Ok {
            y: 0.5,
            outputs: Default::default()
        }
    );
}

#[test]
fn error_codes_have_their_protocol_values() {
    assert_eq!(PARSE_ERROR, -32700);
    assert_eq!(INVALID_REQUEST, -32600);
    assert_eq!(METHOD_NOT_FOUND, -32601);
    assert_eq!(INVALID_PARAMS, -32602);
    assert_eq!(INTERNAL_ERROR, -32603);
    assert_eq!(UNSUPPORTED_VERSION, -32001);
    assert_eq!(UNKNOWN_TRIAL, -32002);
    assert_eq!(ALREADY_TOLD, -32003);
    let e = RpcError::unsupported_version(&[2, 3]);
    assert_eq!(e.code, UNSUPPORTED_VERSION);
    assert_eq!(e.data, Some(json!({"supported": [1]})));
}

fn rejected(line: &str) -> Rejection {
    parse_request(line).expect_err(line)
}

#[test]
fn bad_lines_are_classified() {
    // Not JSON at all: parse error, id null.
    for line in ["{", "hello", "{\"jsonrpc\":\"2.0\",", "NaNa"] {
        let r = rejected(line);
        assert_eq!((r.error.code, r.id.clone()), (PARSE_ERROR, None), "{line}");
        assert!(r.into_response().to_line().contains("\"id\":null"));
    }
    // JSON, but not a request object: invalid request, with the id when it can be read.
    let cases: &[(&str, Option<Id>)] = &[
        ("[1,2]", None),
        ("42", None),
        ("\"x\"", None),
        (r#"{"jsonrpc":"2.0","method":"ask"}"#, None),
        (r#"{"jsonrpc":"2.0","id":1.5,"method":"ask"}"#, None),
        (r#"{"jsonrpc":"2.0","id":[1],"method":"ask"}"#, None),
        (
            r#"{"jsonrpc":"1.0","id":3,"method":"ask"}"#,
            Some(Id::Num(3)),
        ),
        (r#"{"id":3,"method":"ask"}"#, Some(Id::Num(3))),
        (
            r#"{"jsonrpc":"2.0","id":"a","method":5}"#,
            Some(Id::Str("a".into())),
        ),
        (
            r#"{"jsonrpc":"2.0","id":4,"method":"ask","params":"n=1"}"#,
            Some(Id::Num(4)),
        ),
        (r#"{"jsonrpc":"2.0","id":5}"#, Some(Id::Num(5))),
        (r#"{"jsonrpc":"2.0","id":6,"result":1}"#, Some(Id::Num(6))),
    ];
    for (line, id) in cases {
        let r = rejected(line);
        assert_eq!(r.error.code, INVALID_REQUEST, "{line}: {}", r.error.message);
        assert_eq!(&r.id, id, "{line}");
    }
    // Absent or null params read as an empty object.
    let r = parse_request(r#"{"jsonrpc":"2.0","id":9,"method":"ask"}"#).unwrap();
    assert_eq!(r.params, json!({}));
    let r = parse_request(r#"{"jsonrpc":"2.0","id":9,"method":"ask","params":null}"#).unwrap();
    assert_eq!(r.params, json!({}));
}

#[test]
fn bad_responses_are_classified() {
    for line in [
        r#"{"jsonrpc":"2.0","id":1}"#,
        r#"{"jsonrpc":"2.0","id":1,"result":1,"error":{"code":1,"message":"m"}}"#,
        r#"{"jsonrpc":"2.0","id":1,"error":"boom"}"#,
        r#"{"jsonrpc":"2.0","id":null,"result":3}"#,
        r#"{"jsonrpc":"2.0","id":1,"method":"evaluate"}"#,
    ] {
        let r = parse_response(line).expect_err(line);
        assert_eq!(r.error.code, INVALID_REQUEST, "{line}");
    }
    assert_eq!(
        parse_response("garbage").unwrap_err().error.code,
        PARSE_ERROR
    );
}

#[test]
fn typed_params_report_the_field() {
    let r = parse_request(
        r#"{"jsonrpc":"2.0","id":1,"method":"evaluate","params":{"trial":"seven","x":[1]}}"#,
    )
    .unwrap();
    let e = r.params::<EvaluateParams>().unwrap_err();
    assert_eq!(e.code, INVALID_PARAMS);
    assert!(
        e.message.contains("trial: ") && e.message.contains("seven"),
        "{}",
        e.message
    );
    let r = parse_request(
        r#"{"jsonrpc":"2.0","id":1,"method":"evaluate","params":{"trial":1,"x":[1,"a"]}}"#,
    )
    .unwrap();
    let e = r.params::<EvaluateParams>().unwrap_err();
    assert!(e.message.starts_with("x[1]: "), "{}", e.message);
}

#[test]
fn version_negotiation() {
    assert_eq!(negotiate_version(None).unwrap(), 1);
    assert_eq!(
        negotiate_version(Some(&VersionOffer {
            versions: vec![1, 2]
        }))
        .unwrap(),
        1
    );
    let e = negotiate_version(Some(&VersionOffer { versions: vec![2] })).unwrap_err();
    assert_eq!(e.code, UNSUPPORTED_VERSION);
}

fn read_all(input: &[u8], capacity: usize, limit: usize) -> Vec<Result<String, LineError>> {
    let mut r = LineReader::with_limit(
        BufReader::with_capacity(capacity, Cursor::new(input)),
        limit,
    );
    let mut out = Vec::new();
    while let Some(l) = r.next_line().unwrap() {
        out.push(l.map(str::to_owned));
    }
    out
}

#[test]
fn line_reader_tolerates_crlf_skips_blank_lines_and_keeps_a_last_unterminated_line() {
    let input = b"a\r\n\r\n   \nbb\n\n{\"c\":1}\r\nlast";
    for cap in [1, 2, 3, 7, 64, 8192] {
        let lines = read_all(input, cap, 100);
        let want: Vec<Result<String, LineError>> = ["a", "bb", "{\"c\":1}", "last"]
            .iter()
            .map(|s| Ok(s.to_string()))
            .collect();
        assert_eq!(lines, want, "capacity {cap}");
    }
    assert!(read_all(b"", 8, 10).is_empty());
    assert!(read_all(b"\n\r\n", 8, 10).is_empty());
}

#[test]
fn line_reader_enforces_the_limit_and_reads_on() {
    let mut input = Vec::new();
    input.extend(std::iter::repeat_n(b'x', 10));
    input.extend(b"\r\n");
    input.extend(std::iter::repeat_n(b'y', 11));
    input.extend(b"\nok\n");
    input.extend(std::iter::repeat_n(b'z', 10_000));
    input.extend(b"\nend\n");
    for cap in [1, 4, 16, 4096] {
        let lines = read_all(&input, cap, 10);
        assert_eq!(lines.len(), 5, "capacity {cap}");
        assert_eq!(lines[0], Ok("x".repeat(10)), "the \\r does not count");
        assert_eq!(
            lines[1],
            Err(LineError::TooLong {
                bytes: 11,
                limit: 10
            })
        );
        assert_eq!(lines[2], Ok("ok".into()));
        assert_eq!(
            lines[3],
            Err(LineError::TooLong {
                bytes: 10_000,
                limit: 10
            })
        );
        assert_eq!(lines[4], Ok("end".into()));
    }
}

#[test]
fn the_default_limit_is_one_mebibyte() {
    assert_eq!(MAX_LINE_BYTES, 1024 * 1024);
    let mut input = vec![b'a'; MAX_LINE_BYTES];
    input.push(b'\n');
    input.extend(vec![b'b'; MAX_LINE_BYTES + 1]);
    input.push(b'\n');
    input.extend(b"{}\n");
    let mut r = LineReader::new(Cursor::new(input));
    assert_eq!(
        r.next_line().unwrap().unwrap().unwrap().len(),
        MAX_LINE_BYTES
    );
    let e = r.next_line().unwrap().unwrap().unwrap_err();
    assert_eq!(
        e,
        LineError::TooLong {
            bytes: MAX_LINE_BYTES + 1,
            limit: MAX_LINE_BYTES
        }
    );
    assert_eq!(e.to_rpc_error().code, PARSE_ERROR);
    assert_eq!(r.next_line().unwrap().unwrap().unwrap(), "{}");
    assert!(r.next_line().unwrap().is_none());
}

#[test]
fn line_reader_reports_invalid_utf8() {
    let lines = read_all(b"ok\n\xff\xfe\nok2\n", 8, 100);
    assert_eq!(lines[0], Ok("ok".into()));
    assert!(matches!(
        lines[1],
        Err(LineError::NotUtf8 { valid_up_to: 0 })
    ));
    assert_eq!(lines[2], Ok("ok2".into()));
}

#[test]
fn lenient_numbers_accept_null_and_special_strings() {
    let read = |s: &str| serde_json::from_str::<Num>(s).map(|n| n.0);
    assert!(read("null").unwrap().is_nan());
    assert!(read("\"nan\"").unwrap().is_nan());
    assert!(read("\"NaN\"").unwrap().is_nan());
    assert_eq!(read("\"inf\"").unwrap(), f64::INFINITY);
    assert_eq!(read("\"-inf\"").unwrap(), f64::NEG_INFINITY);
    assert_eq!(read("\"Infinity\"").unwrap(), f64::INFINITY);
    assert_eq!(read("3").unwrap(), 3.0);
    assert_eq!(read("-2.5e-3").unwrap(), -2.5e-3);
    assert_eq!(
        read("18446744073709551615").unwrap(),
        18446744073709551615.0
    );
    for bad in ["\"abc\"", "\"1.5\"", "true", "[1]", "{}"] {
        assert!(read(bad).is_err(), "{bad}");
    }
    for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        assert_eq!(serde_json::to_string(&Num(v)).unwrap(), "null");
    }
    // Python's json.dumps default spellings are accepted where a whole message is parsed.
    let r = parse_response(
        r#"{"jsonrpc":"2.0","id":1,"result":{"status":"ok","y":NaN,"outputs":{"a":-Infinity}}}"#,
    )
    .unwrap();
    match r.into_result::<EvaluateResult>().unwrap() {
        EvaluateResult::Ok { y, outputs } => {
            assert!(y.is_nan());
            assert_eq!(outputs["a"], f64::NEG_INFINITY);
        }
        other => panic!("{other:?}"),
    }
}

/// A small deterministic generator (splitmix64) so the test needs no RNG crate.
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[test]
fn finite_doubles_round_trip_exactly() {
    let mut s = 12345u64;
    let mut values = vec![
        0.0,
        -0.0,
        f64::MIN_POSITIVE,
        5e-324,
        -5e-324,
        f64::MAX,
        f64::MIN,
        0.1,
        1.0 / 3.0,
    ];
    while values.len() < 200_000 {
        let bits = splitmix(&mut s);
        let v = f64::from_bits(bits);
        if v.is_finite() {
            values.push(v);
        }
        // Also "ordinary" magnitudes, where most real data lives.
        let u = (splitmix(&mut s) >> 11) as f64 / (1u64 << 53) as f64;
        values.push((u - 0.5) * 10f64.powi((splitmix(&mut s) % 20) as i32 - 10));
    }
    for &v in &values {
        let text = serde_json::to_string(&Num(v)).unwrap();
        let back: Num = serde_json::from_str(&text).unwrap();
        assert_eq!(back.0.to_bits(), v.to_bits(), "{v:e} -> {text}");
    }
    // And through whole messages: a request's x and a response's y.
    for chunk in values.chunks(1000).take(50) {
        let p = EvaluateParams {
            trial: 1,
            replicate: 0,
            x: chunk.to_vec(),
            seed: u64::MAX,
        };
        let req = Request::with_params(1u64, method::EVALUATE, &p).unwrap();
        let back: EvaluateParams = parse_request(&req.to_line()).unwrap().params().unwrap();
        assert!(back
            .x
            .iter()
            .zip(chunk)
            .all(|(a, b)| a.to_bits() == b.to_bits()));
        assert_eq!(back.seed, u64::MAX);
        for &y in chunk.iter().take(20) {
            let resp = Response::ok_with(
                1u64,
                &EvaluateResult::Ok {
                    y,
                    outputs: Default::default(),
                },
            );
            let back: EvaluateResult = parse_response(&resp.to_line())
                .unwrap()
                .into_result()
                .unwrap();
            assert_eq!(
                back,
                EvaluateResult::Ok {
                    y,
                    outputs: Default::default()
                }
            );
        }
    }
}

#[test]
fn non_finite_values_are_written_as_null() {
    let p = EvaluateParams {
        trial: 0,
        replicate: 0,
        x: vec![f64::NAN, f64::INFINITY, 1.0],
        seed: 0,
    };
    let v = serde_json::to_value(&p).unwrap();
    assert_eq!(v["x"], json!([null, null, 1.0]));
    let r = EvaluateResult::Ok {
        y: f64::NAN,
        outputs: [("a".to_string(), f64::NEG_INFINITY)].into(),
    };
    let v = serde_json::to_value(&r).unwrap();
    assert_eq!(
        v,
        json!({"status": "ok", "y": null, "outputs": {"a": null}})
    );
}

#[test]
fn evaluate_results_parse_leniently() {
    let parse = |v: Value| serde_json::from_value::<EvaluateResult>(v);
    assert_eq!(
        parse(json!({"status": "ok", "y": 1.5, "outputs": {"ise": 0.25}})).unwrap(),
        EvaluateResult::Ok {
            y: 1.5,
            outputs: [("ise".to_string(), 0.25)].into()
        }
    );
    assert_eq!(
        parse(json!({"y": 2})).unwrap(),
        EvaluateResult::Ok {
            y: 2.0,
            outputs: Default::default()
        }
    );
    assert_eq!(
        parse(json!({"status": "failed", "message": "diverged"})).unwrap(),
        EvaluateResult::Failed {
            message: "diverged".into()
        }
    );
    match parse(json!({"status": "ok", "y": null})).unwrap() {
        EvaluateResult::Ok { y, .. } => assert!(y.is_nan()),
        other => panic!("{other:?}"),
    }
    assert!(parse(json!({"status": "ok"})).is_err());
    assert!(parse(json!({"status": "maybe", "y": 1})).is_err());
    let failed = serde_json::to_value(EvaluateResult::Failed {
        message: "m".into(),
    })
    .unwrap();
    assert_eq!(failed, json!({"status": "failed", "message": "m"}));
}

#[test]
fn initialize_messages_round_trip() {
    let params = InitializeParams {
        protocol: Some(VersionOffer { versions: vec![1] }),
        engine: Some(Software::krigopt()),
        client: None,
        options: json!({"controller": "pid"}),
    };
    let v = serde_json::to_value(&params).unwrap();
    assert_eq!(v["options"], json!({"controller": "pid"}));
    assert!(v.get("client").is_none());
    assert_eq!(
        serde_json::from_value::<InitializeParams>(v).unwrap(),
        params
    );

    let result: ExecInitializeResult = serde_json::from_value(json!({
        "protocol": {"version": 1},
        "problem": {"inputs": [{"name": "Kp", "lower": 0, "upper": 5}], "outputs": [{"name": "J"}]},
        "capabilities": {"max_concurrency": 4},
        "something_new": true
    }))
    .unwrap();
    assert_eq!(result.capabilities.unwrap().max_concurrency, Some(4));
    let inputs = result.problem.unwrap().inputs.unwrap();
    assert_eq!(
        inputs[0],
        InputDecl {
            name: "Kp".into(),
            lower: 0.0,
            upper: 5.0,
            ..Default::default()
        }
    );
    assert_eq!(
        serde_json::from_value::<ExecInitializeResult>(json!({})).unwrap(),
        Default::default()
    );
}

#[test]
fn nonstandard_literals_are_replaced_outside_strings_only() {
    let v = parse_json_lenient(
        r#"{"a":NaN,"b":-Infinity,"c":"NaN Infinity","d":[Infinity],"e":"q\"NaN"}"#,
    )
    .unwrap();
    assert_eq!(v["a"], Value::Null);
    assert_eq!(v["b"], Value::from("-inf"));
    assert_eq!(v["c"], Value::from("NaN Infinity"));
    assert_eq!(v["d"][0], Value::from("inf"));
    assert_eq!(v["e"], Value::from("q\"NaN"));
    assert!(parse_json_lenient("NaNx").is_err());
    assert!(parse_json_lenient("[1, Nan]").is_err());
}

#[test]
fn numbers_beyond_a_double_are_read_as_infinite_and_the_request_keeps_its_id() {
    let v = parse_json_lenient(r#"{"y":1e400,"x":[-2E999,3.5],"s":"1e400","z":NaN}"#).unwrap();
    assert_eq!(v["y"], Value::from("inf"));
    assert_eq!(v["x"][0], Value::from("-inf"));
    assert_eq!(v["x"][1], Value::from(3.5));
    assert_eq!(v["s"], Value::from("1e400"));
    assert_eq!(v["z"], Value::Null);
    let req = parse_request(r#"{"jsonrpc":"2.0","id":7,"method":"tell","params":{"y":1e400}}"#)
        .expect("a request, not a parse error");
    assert_eq!(req.id, Id::Num(7));
}

#[test]
fn run_server_answers_every_line_and_reads_on() {
    let mut input = String::new();
    input.push_str("{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"echo\",\"params\":{\"v\":1.5}}\r\n");
    input.push_str("not json\n");
    input.push_str(&"x".repeat(MAX_LINE_BYTES + 10));
    input.push('\n');
    input.push_str("{\"jsonrpc\":\"2.0\",\"id\":\"b\",\"method\":\"nope\"}\n");
    input.push_str("[]\n");
    input.push_str("{\"jsonrpc\":\"2.0\",\"id\":3,\"method\":\"echo\"}"); // no final newline
    let mut out = Vec::new();
    run_server(Cursor::new(input), &mut out, |req| {
        match req.method.as_str() {
            "echo" => Ok(req.params.clone()),
            m => Err(RpcError::method_not_found(m)),
        }
    })
    .unwrap();
    let replies: Vec<Response> = String::from_utf8(out)
        .unwrap()
        .lines()
        .map(|l| parse_response(l).unwrap())
        .collect();
    assert_eq!(replies.len(), 6);
    assert_eq!(replies[0], Response::ok(1i64, json!({"v": 1.5})));
    let codes: Vec<(Option<Id>, i64)> = replies[1..]
        .iter()
        .map(|r| {
            (
                r.id.clone(),
                r.outcome.as_ref().map_or_else(|e| e.code, |_| 0),
            )
        })
        .collect();
    assert_eq!(
        codes,
        vec![
            (None, PARSE_ERROR),
            (None, PARSE_ERROR),
            (Some(Id::Str("b".into())), METHOD_NOT_FOUND),
            (None, INVALID_REQUEST),
            (Some(Id::Num(3)), 0),
        ]
    );
}

#[test]
fn serde_messages_use_the_protocols_words() {
    assert_eq!(
        plain_serde_message("invalid value: integer `-1`, expected u64"),
        "invalid value: `-1`, expected a whole number ≥ 0"
    );
    assert_eq!(
        plain_serde_message("invalid type: null, expected struct RawEvaluateResult"),
        "invalid type: null, expected an object"
    );
    assert_eq!(
        plain_serde_message("invalid type: string \"x\", expected f64"),
        "invalid type: string \"x\", expected a number"
    );
}
