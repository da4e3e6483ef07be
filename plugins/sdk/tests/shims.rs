//! The `export_plugin!` shims, called through the generated entry point in-process (no cdylib
//! needed): describe's size protocol, error truncation, panics and poisoning, and what a plugin
//! that implements neither ABI 1.1 method gets (no 1.1 entries: a 1.0 plugin in a 1.1 table).

use krigopt_plugin::ffi::*;
use krigopt_plugin::{config, export_plugin, Description, EvalFailure, Input, Plugin};
use std::ffi::{c_char, CStr};

struct Toy {
    calls: u32,
}

impl Plugin for Toy {
    const NAME: &'static CStr = c"toy";
    const VERSION: &'static CStr = krigopt_plugin::pkg_version!();
    const DESCRIPTION: &'static CStr = c"toy plugin for the shim tests";
    const FLAGS: u32 = KRIGOPT_FLAG_INSTANCE_SEND;

    fn describe(text: &str) -> Result<Description, String> {
        let cfg = config::parse_object(text)?;
        config::reject_unknown(&cfg, &["boom"])?;
        if config::get_bool(&cfg, "boom")? == Some(true) {
            panic!("describe exploded: ééé");
        }
        Ok(Description::new(
            vec![Input::new("a", 0.0, 1.0), Input::new("b", 0.0, 1.0)],
            vec!["y".into(), "calls".into()],
        ))
    }

    fn create(_text: &str, _seed: u64) -> Result<Self, String> {
        Ok(Toy { calls: 0 })
    }

    fn evaluate(&mut self, x: &[f64], seed: u64, y: &mut [f64]) -> Result<(), EvalFailure> {
        self.calls += 1;
        match seed {
            1 => return Err("no value here".into()),
            2 => return Err(EvalFailure::Fatal("broken".into())),
            3 => panic!("ééé panic"),
            _ => {}
        }
        y[0] = x[0] + x[1];
        y[1] = f64::from(self.calls);
        Ok(())
    }
}

export_plugin!(Toy);

fn table() -> KrigoptPluginV1 {
    table_for(KrigoptHost::current())
}

fn table_for(host: KrigoptHost) -> KrigoptPluginV1 {
    let mut t: *const KrigoptPluginV1 = std::ptr::null();
    assert_eq!(
        unsafe { krigopt_plugin_entry_v1(&host, &mut t) },
        KRIGOPT_OK
    );
    unsafe { *t }
}

fn text(buf: &[u8]) -> &str {
    CStr::from_bytes_until_nul(buf).unwrap().to_str().unwrap()
}

#[test]
fn table_fields() {
    let t = table();
    assert_eq!(t.struct_size as usize, KRIGOPT_PLUGIN_V1_1_SIZE);
    assert_eq!(
        (t.abi_major, t.abi_minor, t.flags),
        (1, 1, KRIGOPT_FLAG_INSTANCE_SEND)
    );
    // Toy switches on neither 1.1 entry: the host loops over evaluate, as for a 1.0 plugin.
    assert!(t.evaluate_batch.is_none() && t.trace.is_none());
    // A 1.0 host gets the 1.0 table: its size and minor, and no appended entries.
    for old in [
        KrigoptHost::with_minor(0),
        // A host struct too short to have abi_minor is a 1.0 host.
        KrigoptHost {
            struct_size: 8,
            abi_major: 1,
            abi_minor: 99,
        },
    ] {
        let t0 = table_for(old);
        assert_eq!(t0.struct_size as usize, KRIGOPT_PLUGIN_V1_0_SIZE);
        assert_eq!((t0.abi_major, t0.abi_minor), (1, 0));
        assert!(t0.evaluate_batch.is_none() && t0.trace.is_none());
        assert_eq!(unsafe { CStr::from_ptr(t0.name) }, c"toy");
    }
    assert_eq!(unsafe { CStr::from_ptr(t.name) }, c"toy");
    assert_eq!(
        unsafe { CStr::from_ptr(t.version) }.to_str().unwrap(),
        env!("CARGO_PKG_VERSION")
    );
    let future = KrigoptHost {
        struct_size: 16,
        abi_major: 1,
        abi_minor: 7,
    };
    let mut p: *const KrigoptPluginV1 = std::ptr::null();
    assert_eq!(
        unsafe { krigopt_plugin_entry_v1(&future, &mut p) },
        KRIGOPT_OK
    );
    assert_eq!(
        unsafe { (*p).abi_minor },
        1,
        "a newer host gets the newest table"
    );
    let old = KrigoptHost {
        struct_size: 12,
        abi_major: 0,
        abi_minor: 9,
    };
    assert_eq!(
        unsafe { krigopt_plugin_entry_v1(&old, &mut p) },
        KRIGOPT_INCOMPATIBLE
    );
    assert_eq!(
        unsafe { krigopt_plugin_entry_v1(&old, std::ptr::null_mut()) },
        KRIGOPT_BAD_ARGUMENT
    );
}

#[test]
fn describe_size_protocol_and_errors() {
    let describe = table().describe.unwrap();
    let needed = unsafe { describe(c"".as_ptr(), std::ptr::null_mut(), 0) };
    let mut buf = vec![0u8; needed as usize];
    assert_eq!(
        unsafe { describe(c"{}".as_ptr(), buf.as_mut_ptr().cast(), needed) },
        needed
    );
    let v: serde_json::Value = serde_json::from_str(text(&buf)).unwrap();
    assert_eq!(v["outputs"][1]["name"], "calls");

    // Invalid config: negative, -(bytes needed for the whole message); truncated in a small buffer.
    let mut small = [0x55u8; 12];
    let n = unsafe { describe(c"{\"x\":1}".as_ptr(), small.as_mut_ptr().cast(), 12) };
    assert!(n < -12, "{n}");
    assert_eq!(text(&small), "unknown con");
    let mut big = vec![0u8; (-n) as usize];
    let n2 = unsafe { describe(c"{\"x\":1}".as_ptr(), big.as_mut_ptr().cast(), -n) };
    assert_eq!(n2, n);
    assert_eq!(text(&big), "unknown config key `x`; known keys: boom");

    // A panic in describe is caught; its message is truncated on a UTF-8 boundary.
    let mut buf = [0x55u8; 32];
    let n = unsafe { describe(c"{\"boom\":true}".as_ptr(), buf.as_mut_ptr().cast(), 32) };
    assert!(n < 0);
    let m = text(&buf);
    assert!(m.starts_with("panic in describe: describe"), "{m}");
    assert!(m.len() <= 31);
    assert!(unsafe { describe(std::ptr::null(), buf.as_mut_ptr().cast(), 32) } < 0);
    assert_eq!(text(&buf), "config is NULL");
    let invalid_utf8 = b"\xff\0";
    assert!(unsafe { describe(invalid_utf8.as_ptr().cast(), buf.as_mut_ptr().cast(), 32) } < 0);
}

#[test]
fn evaluate_codes_and_poisoning() {
    let t = table();
    let (create, evaluate, destroy) = (t.create.unwrap(), t.evaluate.unwrap(), t.destroy.unwrap());
    let mut inst: *mut KrigoptInstance = std::ptr::null_mut();
    let mut err = vec![0u8; 64];
    let (ep, cap) = (err.as_mut_ptr().cast::<c_char>(), 64i64);
    assert_eq!(
        unsafe { create(c"".as_ptr(), 9, &mut inst, ep, cap) },
        KRIGOPT_OK
    );
    let x = [0.25, 0.5];
    let mut y = [f64::NAN; 2];
    let call = |seed: u64, n_in: i32, n_out: i32, y: &mut [f64; 2]| unsafe {
        evaluate(inst, x.as_ptr(), n_in, seed, y.as_mut_ptr(), n_out, ep, cap)
    };
    assert_eq!(call(0, 2, 2, &mut y), KRIGOPT_OK);
    assert_eq!(y, [0.75, 1.0]);
    assert_eq!(call(0, 2, 1, &mut y), KRIGOPT_BAD_ARGUMENT);
    assert_eq!(call(0, -1, 2, &mut y), KRIGOPT_BAD_ARGUMENT);
    assert_eq!(call(1, 2, 2, &mut y), KRIGOPT_EVAL_FAILED);
    assert_eq!(text(&err), "no value here");
    assert_eq!(
        call(0, 2, 2, &mut y),
        KRIGOPT_OK,
        "EVAL_FAILED leaves the instance usable"
    );
    assert_eq!(call(3, 2, 2, &mut y), KRIGOPT_FATAL);
    assert_eq!(text(&err), "panic in evaluate: ééé panic");
    assert_eq!(
        call(0, 2, 2, &mut y),
        KRIGOPT_FATAL,
        "a panicked instance is refused"
    );
    assert!(text(&err).starts_with("instance unusable after an earlier error: panic"));
    unsafe { destroy(inst) };

    assert_eq!(
        unsafe { create(c"".as_ptr(), 9, &mut inst, ep, cap) },
        KRIGOPT_OK
    );
    let mut y = [f64::NAN; 2];
    let code = unsafe { evaluate(inst, x.as_ptr(), 2, 2, y.as_mut_ptr(), 2, ep, cap) };
    assert_eq!(code, KRIGOPT_FATAL);
    assert_eq!(text(&err), "broken");
    // err_cap 0 and a NULL err are both fine.
    let code = unsafe {
        evaluate(
            inst,
            x.as_ptr(),
            2,
            0,
            y.as_mut_ptr(),
            2,
            std::ptr::null_mut(),
            0,
        )
    };
    assert_eq!(code, KRIGOPT_FATAL);
    unsafe { destroy(inst) };
    let code = unsafe { create(c"{\"nope\":1}".as_ptr(), 0, &mut inst, ep, cap) };
    assert_eq!(code, KRIGOPT_BAD_ARGUMENT);
    assert!(inst.is_null());
    assert!(text(&err).contains("`nope`"));
}

/// The trait's default batch, as a plugin that sets `BATCH` without overriding it gets: the
/// loop over `evaluate`, stopping at the first fatal job.
#[test]
fn default_batch_is_the_single_call_loop_up_to_a_fatal_job() {
    use krigopt_plugin::Job;
    let mut toy = Toy::create("", 0).unwrap();
    // Seeds: 0 ok, 1 failed, 0 ok, 2 fatal, 0 (not run after the fatal one).
    let seeds = [0u64, 1, 0, 2, 0];
    let xs: Vec<[f64; 2]> = (0..5).map(|j| [0.1 * j as f64, 1.0]).collect();
    let mut ys = [[f64::NAN; 2]; 5];
    let mut jobs: Vec<Job<'_>> = xs
        .iter()
        .zip(&seeds)
        .zip(ys.iter_mut())
        .map(|((x, &seed), y)| Job { x, seed, y })
        .collect();
    let r = toy.evaluate_batch(&mut jobs);
    assert_eq!(
        r,
        [
            Ok(()),
            Err(EvalFailure::Failed("no value here".into())),
            Ok(()),
            Err(EvalFailure::Fatal("broken".into())),
            Err(EvalFailure::Fatal(
                "not run: the instance became unusable at job 3 of this batch".into()
            )),
        ]
    );
    // The ok jobs hold what evaluate gives: x0 + x1 and the call count at that point.
    assert_eq!(ys[0], [1.0, 1.0]);
    assert_eq!(ys[2], [1.2, 3.0]);
    assert!(ys[4][0].is_nan(), "a job not run keeps its NaN");
    assert_eq!(toy.calls, 4, "the job after the fatal one did not run");
    // The default trace says there are none.
    let mut never = |_: &[f64]| -> bool { panic!("no row expected") };
    let mut sink = krigopt_plugin::TraceSink::new(0, &mut never);
    let mut y = [f64::NAN; 2];
    assert_eq!(
        toy.trace(&[0.0, 0.0], 0, 1, &mut sink, &mut y),
        Err(EvalFailure::Failed("plugin toy records no traces".into()))
    );
}
