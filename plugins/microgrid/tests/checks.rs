//! The "Checks the implementation must pass" of docs/microgrid.md, plus the T_I/C and ode3
//! stability checks of docs/pitfalls.md. Every expected value is an independent formula (analytic
//! solutions, the Oustaloup identities, Cardano's root of the stability polynomial) — never a
//! number copied from this crate's own output.

use krigopt_microgrid::config::{ControllerKind, FoIntegral, Initial, Switching};
use krigopt_microgrid::ode3::{stability_function, FnRhs, Ode3Work};
use krigopt_microgrid::ora::{Oustaloup, Section};
use krigopt_microgrid::sim::{limiter, limiter_memory, Limit};
use krigopt_microgrid::{simulate, simulate_many, simulate_traced, Config, OUTPUT_NAMES};

const PID: [f64; 3] = [3.712, 1.391, 0.333];
const FOPID: [f64; 5] = [0.950, 4.350, 1.250, 0.660, 0.700];

fn pid_cfg() -> Config {
    Config {
        controller: ControllerKind::Pid,
        ..Config::default()
    }
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

// ---------------------------------------------------------------------------------------------
// Oustaloup

const ALPHAS: [f64; 9] = [-1.0, -0.66, -0.3, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0];

#[test]
fn ora_unit_gain_at_one_rad_per_s() {
    for a in ALPHAS {
        let h = Oustaloup::new(a, 2, 1e-2, 1e2).response(1.0);
        assert!(
            (h.abs() - 1.0).abs() < 1e-12,
            "alpha {a}: |H(j1)| = {}",
            h.abs()
        );
    }
}

#[test]
fn ora_dc_and_high_frequency_gains() {
    for a in ALPHAS {
        let o = Oustaloup::new(a, 2, 1e-2, 1e2);
        let dc = o.response(1e-9).abs();
        let hf = o.response(1e11).abs();
        assert!(rel(dc, 1e-2f64.powf(a)) < 1e-6, "alpha {a}: DC {dc}");
        assert!(rel(hf, 1e2f64.powf(a)) < 1e-6, "alpha {a}: HF {hf}");
    }
}

#[test]
fn ora_of_minus_alpha_inverts_ora_of_alpha() {
    for a in ALPHAS {
        let p = Oustaloup::new(a, 2, 1e-2, 1e2);
        let m = Oustaloup::new(-a, 2, 1e-2, 1e2);
        for k in -40..=40 {
            let w = 10f64.powf(k as f64 / 8.0);
            let prod = p.response(w) * m.response(w);
            assert!(
                (prod.re - 1.0).abs() < 1e-12 && prod.im.abs() < 1e-12,
                "{a} {w}"
            );
        }
    }
}

#[test]
fn ora_phase_within_4_degrees_of_alpha_times_90() {
    // docs/microgrid.md states this for the ORA in general; it holds for |α| ≤ 0.7 (3.77°; the paper's
    // optimum has 0.66 and 0.70). The edge error grows with |α|: at 0.1 rad/s it is about
    // 4.1° for α = 0.75, 5.1° for α = 0.9 and 5.77° for α = 1, where ORA telescopes to ω_h(s+ω_b)/(s+ω_h) whose
    // phase atan(10) − atan(0.001) = 84.23° is analytic (checked below).
    for a in [-0.7, -0.66, -0.5, -0.3, 0.1, 0.3, 0.5, 0.66, 0.7] {
        let o = Oustaloup::new(a, 2, 1e-2, 1e2);
        for k in 0..=40 {
            let w = 10f64.powf(-1.0 + k as f64 / 20.0); // 0.1 .. 10 rad/s
            let phase = o.response(w).arg().to_degrees();
            assert!(
                (phase - 90.0 * a).abs() < 4.0,
                "alpha {a} w {w}: phase {phase}"
            );
        }
    }
    let edge = Oustaloup::new(1.0, 2, 1e-2, 1e2)
        .response(0.1)
        .arg()
        .to_degrees();
    let exact = (10.0f64.atan() - 0.001f64.atan()).to_degrees();
    assert!((edge - exact).abs() < 1e-9);
}

#[test]
fn ora_alpha_zero_is_identity() {
    let o = Oustaloup::new(0.0, 2, 1e-2, 1e2);
    assert_eq!(o.gain, 1.0);
    for (z, p) in o.zeros.iter().zip(&o.poles) {
        assert_eq!(z, p);
    }
    for k in -10..=10 {
        let h = o.response(10f64.powi(k));
        assert!((h.re - 1.0).abs() < 1e-15 && h.im.abs() < 1e-15);
    }
}

#[test]
fn ora_alpha_one_telescopes_to_a_lead() {
    // α = 1: K∏(s+ω'_k)/(s+ω_k) telescopes to ω_h (s + ω_b)/(s + ω_h).
    let o = Oustaloup::new(1.0, 2, 1e-2, 1e2);
    for k in -20..=20 {
        let w = 10f64.powf(k as f64 / 5.0);
        let h = o.response(w);
        let num = krigopt_microgrid::ora::Complex::new(1e-2, w);
        let den = krigopt_microgrid::ora::Complex::new(1e2, w);
        let t = num / den * krigopt_microgrid::ora::Complex::new(1e2, 0.0);
        assert!(rel(h.abs(), t.abs()) < 1e-12 && (h.arg() - t.arg()).abs() < 1e-12);
    }
}

#[test]
fn ora_matches_the_notes_table_for_the_paper_fopid() {
    // docs/microgrid-notes.md §E.1 (computed there independently).
    let i = Oustaloup::new(-0.66, 2, 1e-2, 1e2);
    let want_z = [0.046132, 0.29107, 1.8365, 11.588, 73.114];
    let want_p = [0.013677, 0.086298, 0.54450, 3.4356, 21.677];
    assert!(rel(i.gain, 0.047863) < 1e-4);
    for k in 0..5 {
        assert!(rel(i.zeros[k], want_z[k]) < 1e-4 && rel(i.poles[k], want_p[k]) < 1e-4);
    }
    let d = Oustaloup::new(0.70, 2, 1e-2, 1e2);
    let want_z = [0.013183, 0.083176, 0.52481, 3.3113, 20.893];
    let want_p = [0.047863, 0.30200, 1.9055, 12.023, 75.858];
    assert!(rel(d.gain, 25.1189) < 1e-4);
    for k in 0..5 {
        assert!(rel(d.zeros[k], want_z[k]) < 1e-4 && rel(d.poles[k], want_p[k]) < 1e-4);
    }
}

// ---------------------------------------------------------------------------------------------
// First-order blocks

/// Step response (input 1 from t = 0, zero state) of one controller section, by ode3.
fn section_step(s: Section, dt: f64, t_end: f64) -> Vec<(f64, f64)> {
    let mut w = Ode3Work::<1, 1>::default();
    let mut x = [[0.0]];
    let n = (t_end / dt).round() as usize;
    let mut out = Vec::new();
    for k in 0..=n {
        out.push((k as f64 * dt, s.c * x[0][0] + s.d));
        w.step(
            &mut x,
            1,
            dt,
            &mut FnRhs(|_, _, xs: &[[f64; 1]; 1], d: &mut [[f64; 1]; 1]| {
                d[0][0] = s.a * xs[0][0] + 1.0
            }),
        );
    }
    out
}

#[test]
fn section_step_responses_match_analytic() {
    let (z, p) = (0.29107, 0.086298);
    for (t, y) in section_step(Section::zero_pole(z, p), 1e-3, 30.0) {
        let exact = z / p + (1.0 - z / p) * (-p * t).exp();
        assert!((y - exact).abs() < 1e-9, "lead-lag at {t}: {y} vs {exact}");
    }
    for (t, y) in section_step(Section::integrator(), 1e-2, 10.0) {
        assert!((y - t).abs() < 1e-10, "integrator at {t}");
    }
    let n = 100.0;
    for (t, y) in section_step(Section::filtered_derivative(n), 1e-5, 0.05) {
        let exact = n * (-n * t).exp();
        assert!(
            (y - exact).abs() < 1e-6 * n,
            "derivative at {t}: {y} vs {exact}"
        );
    }
}

/// A deterministic, open-loop configuration: no noise, zero controller, zero start.
fn quiet() -> Config {
    Config {
        noise: false,
        controller: ControllerKind::Pid,
        initial: Initial::Zero,
        ..Config::default()
    }
}

#[test]
fn wtg_lag_step_response_is_one_minus_exp() {
    // Wind 0.24·h(t) through K/(1 + s·T_WTG) from zero: 0.24·(1 − e^{−t/T}) (before 140 s).
    let cfg = Config {
        t_end: 100.0,
        t_cost: 0.0,
        blowup_hz: 1e9,
        ..quiet()
    };
    let tr = simulate_traced(&cfg, &[0.0, 0.0, 0.0], 0, 1).unwrap();
    for (t, p) in tr.t.iter().zip(&tr.p_wtg) {
        let exact = 0.24 * (1.0 - (-t / 1.5).exp());
        assert!((p - exact).abs() < 1e-8, "t {t}: {p} vs {exact}");
    }
}

#[test]
fn pv_inverter_and_ic_lags_match_two_lag_response() {
    // P_PV through 1/((1+sT_in)(1+sT_ic)) (option pv_lags): 1 − (T1 e^{−t/T1} − T2 e^{−t/T2})/(T1 − T2).
    let cfg = Config {
        pv_lags: true,
        dt: 1e-4,
        t_end: 0.5,
        t_cost: 0.0,
        blowup_hz: 1e9,
        ..quiet()
    };
    let tr = simulate_traced(&cfg, &[0.0, 0.0, 0.0], 0, 1).unwrap();
    let (t1, t2) = (0.04, 0.004);
    for (t, p) in tr.t.iter().zip(&tr.p_pv) {
        let s = 1.0 - (t1 * (-t / t1).exp() - t2 * (-t / t2).exp()) / (t1 - t2);
        assert!((p - 0.05 * s).abs() < 1e-8, "t {t}: {p} vs {}", 0.05 * s);
    }
}

// ---------------------------------------------------------------------------------------------
// ode3

/// Global error at t = 2 of ode3 on x'' = −x (x = cos t) and on x' = cos t (x = sin t, which
/// exercises the stage times t + c·dt).
fn ode3_errors(dt: f64) -> (f64, f64) {
    let n = (2.0 / dt).round() as usize;
    let mut w = Ode3Work::<1, 2>::default();
    let mut x = [[1.0], [0.0]];
    for _ in 0..n {
        w.step(
            &mut x,
            2,
            dt,
            &mut FnRhs(|_, _, xs: &[[f64; 1]; 2], d: &mut [[f64; 1]; 2]| {
                d[0][0] = xs[1][0];
                d[1][0] = -xs[0][0];
            }),
        );
    }
    let e1 = (x[0][0] - 2f64.cos()).abs();
    let mut w = Ode3Work::<1, 1>::default();
    let mut y = [[0.0]];
    for k in 0..n {
        let t = k as f64 * dt;
        w.step(
            &mut y,
            1,
            dt,
            &mut FnRhs(|_, c: f64, _: &[[f64; 1]; 1], d: &mut [[f64; 1]; 1]| {
                d[0][0] = (t + c * dt).cos()
            }),
        );
    }
    (e1, (y[0][0] - 2f64.sin()).abs())
}

#[test]
fn ode3_is_third_order() {
    let (a1, b1) = ode3_errors(0.02);
    let (a2, b2) = ode3_errors(0.01);
    let (oa, ob) = ((a1 / a2).log2(), (b1 / b2).log2());
    assert!((2.8..3.2).contains(&oa), "oscillator order {oa}");
    assert!((2.8..3.2).contains(&ob), "quadrature order {ob}");
}

#[test]
fn ode3_stability_limit_of_a_first_order_block() {
    // R(z) = −1 ⇔ z³ + 3z² + 6z + 12 = 0; with z = y − 1: y³ + 3y + 8 = 0 (Cardano).
    let q = 17f64.sqrt();
    let z_star = -1.0 + (-4.0 + q).cbrt() + (-4.0 - q).cbrt();
    assert!((z_star + 2.5127).abs() < 1e-3, "{z_star}");
    assert!((stability_function(z_star) + 1.0).abs() < 1e-12);
    // x' = −x/T stepped at dt with z = −dt/T just inside and just outside.
    let run = |z: f64| {
        let dt = 0.01;
        let inv_t = -z / dt;
        let mut w = Ode3Work::<1, 1>::default();
        let mut x = [[1.0]];
        for _ in 0..20_000 {
            w.step(
                &mut x,
                1,
                dt,
                &mut FnRhs(|_, _, xs: &[[f64; 1]; 1], d: &mut [[f64; 1]; 1]| {
                    d[0][0] = -xs[0][0] * inv_t
                }),
            );
        }
        x[0][0].abs()
    };
    assert!(run(z_star * 0.999) < 1e-3, "stable just inside");
    assert!(run(z_star * 1.001) > 1e3, "unstable just outside");
    // The paper's T_I/C = 0.004 at dt = 0.01 is z = −2.5: inside.
    assert!(stability_function(-2.5).abs() < 1.0);
}

#[test]
fn t_ic_minus_half_percent_stays_stable_at_the_paper_points() {
    for (cfg, x) in [(pid_cfg(), &PID[..]), (Config::default(), &FOPID[..])] {
        let nominal = simulate(&cfg, x, 3).unwrap();
        let cfg = Config {
            t_ic: 0.004 * 0.995,
            ..cfg
        };
        let o = simulate(&cfg, x, 3).unwrap();
        assert!(!o.unstable && !nominal.unstable);
        // Physically a 0.5% change is negligible (docs/microgrid-notes.md §H).
        assert!(rel(o.j, nominal.j) < 0.05, "{} vs {}", o.j, nominal.j);
    }
}

#[test]
fn t_ic_minus_one_percent_is_unstable_under_ode3() {
    // z = −dt/T = −2.525 lies outside the stability interval.
    let cfg = Config {
        t_ic: 0.004 * 0.99,
        ..pid_cfg()
    };
    let o = simulate(&cfg, &PID, 3).unwrap();
    assert!(o.unstable);
    assert_eq!(o.j, cfg.unstable_penalty);
}

// ---------------------------------------------------------------------------------------------
// Limiters

#[test]
fn limiter_never_exceeds_bounds_or_rate() {
    let lim = Limit {
        lo: -0.11,
        hi: 0.11,
        rate: 0.05,
    };
    let mut rng = krigopt_microgrid::rng::NoiseStreams::new(11).wind;
    for sat_first in [true, false] {
        let mut y = 0.0;
        for _ in 0..100_000 {
            let raw = 0.5 * rng.next_sym();
            for c in [0.0, 0.5, 0.75, 1.0] {
                let h = c * 0.01;
                let out = limiter(raw, y, &lim, h, sat_first);
                assert!((lim.lo..=lim.hi).contains(&out));
                if sat_first {
                    assert!((out - y).abs() <= lim.rate * h * (1.0 + 1e-12) + 1e-15);
                }
            }
            let next = limiter_memory(raw, y, &lim, 0.01, sat_first);
            assert!((next - y).abs() <= lim.rate * 0.01 * (1.0 + 1e-12));
            if sat_first {
                assert!((lim.lo..=lim.hi).contains(&next));
            }
            y = next;
        }
    }
}

#[test]
fn limited_powers_respect_bounds_and_rates_in_a_full_run() {
    // The paper-literal zero start drives the paper's PID into the rate-limit cycle, so the
    // limiters are active for most of the run.
    let cfg = Config {
        initial: Initial::Zero,
        ..pid_cfg()
    };
    let tr = simulate_traced(&cfg, &PID, 5, 1).unwrap();
    let dt = cfg.dt;
    let checks = [
        (&tr.p_fc, cfg.fc_min, cfg.fc_max, cfg.fc_rate),
        (&tr.p_deg, cfg.deg_min, cfg.deg_max, cfg.deg_rate),
        (&tr.p_fess, cfg.fess_min, cfg.fess_max, cfg.fess_rate),
        (&tr.p_bess, cfg.bess_min, cfg.bess_max, cfg.bess_rate),
    ];
    let mut active = 0;
    for (p, lo, hi, rate) in checks {
        for w in p.windows(2) {
            assert!((lo..=hi).contains(&w[1]));
            let d = (w[1] - w[0]).abs();
            assert!(
                d <= rate * dt * (1.0 + 1e-9) + 1e-15,
                "rate {d} > {}",
                rate * dt
            );
            if d >= rate * dt * (1.0 - 1e-9) {
                active += 1;
            }
        }
    }
    assert!(
        active > 1000,
        "the limiters should be active in this run ({active})"
    );
}

// ---------------------------------------------------------------------------------------------
// Reproducibility and lanes

#[test]
fn same_seed_same_j_bit_for_bit_and_different_seeds_differ() {
    let cfg = Config::default();
    let a = simulate(&cfg, &FOPID, 42).unwrap();
    let b = simulate(&cfg, &FOPID, 42).unwrap();
    assert_eq!(a.j.to_bits(), b.j.to_bits());
    assert_eq!(a, b);
    let c = simulate(&cfg, &FOPID, 43).unwrap();
    assert_ne!(a.j, c.j);
}

#[test]
fn simulate_many_is_bit_identical_to_simulate() {
    for (cfg, x) in [(pid_cfg(), &PID[..]), (Config::default(), &FOPID[..])] {
        for count in [1usize, 2, 3, 5, 10] {
            let seeds: Vec<u64> = (0..count as u64).map(|s| s * 7919 + 1).collect();
            let many = simulate_many(&cfg, x, &seeds).unwrap();
            for (s, m) in seeds.iter().zip(&many) {
                let one = simulate(&cfg, x, *s).unwrap();
                assert_eq!(
                    one.to_array().map(f64::to_bits),
                    m.to_array().map(f64::to_bits)
                );
            }
        }
    }
    // Also with the switching logic (per-lane state) and an unstable lane mix.
    let cfg = Config {
        switching: Switching::MinOn,
        ..pid_cfg()
    };
    let seeds = [1, 2, 3, 4, 5];
    let many = simulate_many(&cfg, &PID, &seeds).unwrap();
    for (s, m) in seeds.iter().zip(&many) {
        assert_eq!(*m, simulate(&cfg, &PID, *s).unwrap());
    }
}

#[test]
fn traced_run_has_the_same_outputs() {
    let cfg = Config::default();
    let tr = simulate_traced(&cfg, &FOPID, 9, 10).unwrap();
    assert_eq!(tr.outputs, simulate(&cfg, &FOPID, 9).unwrap());
    assert_eq!(tr.t.len(), 2201);
}

// ---------------------------------------------------------------------------------------------
// Steady states and the open-loop response

#[test]
fn noise_free_pid_reaches_the_analytic_steady_state() {
    // After the last step (t = 190 s): renewables 0.20 + 0.07, load 0.94 + 0.02. With integral
    // action Δf → 0 and u covers half the deficit on each of FC and DEG; storage returns to 0.
    let cfg = Config {
        noise: false,
        t_end: 400.0,
        ..pid_cfg()
    };
    let tr = simulate_traced(&cfg, &PID, 0, 1).unwrap();
    let k = tr.t.len() - 1;
    let deficit = 0.94 + 0.02 - 0.20 - 0.07;
    assert!(tr.df[k].abs() < 1e-9, "df {}", tr.df[k]);
    assert!((tr.u[k] - deficit / 2.0).abs() < 1e-9);
    assert!((tr.p_fc[k] - deficit / 2.0).abs() < 1e-9);
    assert!((tr.p_deg[k] - deficit / 2.0).abs() < 1e-9);
    assert!(tr.p_fess[k].abs() < 1e-9 && tr.p_bess[k].abs() < 1e-9);
    assert!((tr.p_wtg[k] - 0.20).abs() < 1e-9 && (tr.p_pv[k] - 0.07).abs() < 1e-12);
    assert!(tr.dp[k].abs() < 1e-9);
}

#[test]
fn noise_free_fopid_reaches_the_analytic_offset() {
    // Paper convention: Ki·ORA(−λ) has DC gain Ki·ω_b^(−λ), Kd·ORA(μ) has Kd·ω_b^μ, so
    // C(0) = Kp + Ki·ω_b^(−λ) + Kd·ω_b^μ and the swing balance D·Δf = P_net − Δf/R − 2Δf −
    // 2·C(0)·Δf gives Δf = P_net/(D + 1/R + 2 + 2·C(0)). Checked after the slow ORA poles
    // (time constants ≤ 1/0.0137 s) have settled after a load step of +0.03 at t = 10 s.
    let [kp, ki, kd, l, m] = FOPID;
    let c0 = kp + ki * 1e-2f64.powf(-l) + kd * 1e-2f64.powf(m);
    let offset = |load: f64| (0.24 + 0.05 - load - 0.02) / (0.015 + 1.0 / 3.0 + 2.0 + 2.0 * c0);
    // The equilibrium start is the steady state for the t = 0 inputs: it must not move.
    let cfg = Config {
        noise: false,
        t_end: 50.0,
        t_cost: 10.0,
        wind_steps: vec![[0.0, 0.24]],
        solar_steps: vec![[0.0, 0.05]],
        load_steps: vec![[0.0, 0.9]],
        ..Config::default()
    };
    let tr = simulate_traced(&cfg, &FOPID, 0, 1).unwrap();
    for d in &tr.df {
        assert!(rel(*d, offset(0.9)) < 1e-9, "{d} vs {}", offset(0.9));
    }
    // A load step moves it to the new analytic offset.
    let cfg = Config {
        t_end: 3000.0,
        t_cost: 2900.0,
        load_steps: vec![[0.0, 0.9], [10.0, 0.03]],
        ..cfg
    };
    let tr = simulate_traced(&cfg, &FOPID, 0, 100).unwrap();
    let last = *tr.df.last().unwrap();
    assert!(rel(last, offset(0.93)) < 1e-6, "{last} vs {}", offset(0.93));
}

#[test]
fn zero_gains_without_noise_follow_the_open_loop_response() {
    // u ≡ 0, storage gains 0 and no droop: 2H·Δf' + D·Δf = P_WTG + P_PV − P_L with the step
    // schedules; by superposition, a direct step A at t0 contributes (A/D)(1 − e^{−aτ}) and a
    // step through the WTG lag contributes that minus A·b·(e^{−τ/T} − e^{−aτ})/(a − 1/T),
    // a = D/2H, b = 1/2H, τ = t − t0.
    let cfg = Config {
        k_fess: 0.0,
        k_bess: 0.0,
        droop: false,
        blowup_hz: 1e9,
        ..quiet()
    };
    let tr = simulate_traced(&cfg, &[0.0, 0.0, 0.0], 0, 1).unwrap();
    let (d, two_h, tw) = (0.015, 0.1667, 1.5);
    let (a, b) = (d / two_h, 1.0 / two_h);
    let direct = |amp: f64, tau: f64| amp / d * (1.0 - (-a * tau).exp());
    let lagged = |amp: f64, tau: f64| {
        direct(amp, tau) - amp * b * ((-tau / tw).exp() - (-a * tau).exp()) / (a - 1.0 / tw)
    };
    let mut steps: Vec<(f64, f64, bool)> = vec![(0.0, 0.24, true), (140.0, -0.04, true)];
    steps.extend([(0.0, 0.05), (180.0, 0.02)].map(|(t, a)| (t, a, false)));
    steps.extend(
        [
            (0.0, -0.92),
            (110.0, -0.03),
            (130.0, -0.03),
            (150.0, -0.03),
            (170.0, 0.15),
            (190.0, -0.1),
        ]
        .map(|(t, a)| (t, a, false)),
    );
    let mut worst: f64 = 0.0;
    for (t, df) in tr.t.iter().zip(&tr.df) {
        let exact: f64 = steps
            .iter()
            .filter(|s| *t >= s.0 - 1e-9)
            .map(|&(t0, amp, lag)| {
                if lag {
                    lagged(amp, t - t0)
                } else {
                    direct(amp, t - t0)
                }
            })
            .sum();
        worst = worst.max((df - exact).abs() / 40.0);
    }
    assert!(worst < 1e-7, "worst relative deviation {worst}");
}

// ---------------------------------------------------------------------------------------------
// Conventions, switching, config

#[test]
fn integral_conventions_differ_only_for_fractional_lambda() {
    let ora = Config::default();
    let fomcon = Config {
        fo_integral: FoIntegral::IntegerTimesOra,
        ..Config::default()
    };
    // λ = 1: identical.
    let x = [0.95, 4.35, 1.25, 1.0, 0.7];
    assert_eq!(
        simulate(&ora, &x, 1).unwrap(),
        simulate(&fomcon, &x, 1).unwrap()
    );
    // λ = 0.66: FOMCON's true integrator removes the steady offset, so the runs differ.
    assert_ne!(
        simulate(&ora, &FOPID, 1).unwrap().j,
        simulate(&fomcon, &FOPID, 1).unwrap().j
    );
}

#[test]
fn min_on_switching_keeps_units_on_for_ten_seconds() {
    let cfg = Config {
        switching: Switching::MinOn,
        ..pid_cfg()
    };
    let tr = simulate_traced(&cfg, &PID, 2, 1).unwrap();
    let mut on_since = Some(0.0);
    let mut offs = 0;
    for (t, s) in tr.t.iter().zip(&tr.switch_on) {
        match (on_since, *s == 1.0) {
            (Some(t0), false) => {
                assert!(t - t0 >= 10.0 - 1e-9, "OFF after {} s ON", t - t0);
                offs += 1;
                on_since = None;
            }
            (None, true) => on_since = Some(*t),
            _ => {}
        }
    }
    assert!(offs > 0, "the logic should switch off at least once");
    let off = Config {
        switching: Switching::Off,
        ..pid_cfg()
    };
    let tr = simulate_traced(&off, &PID, 2, 1).unwrap();
    assert!(tr.switch_on.iter().all(|&s| s == 1.0));
}

#[test]
fn unknown_config_key_is_named_and_known_keys_listed() {
    let err = Config::from_json_str(r#"{"T_fc": 0.312, "T_fcc": 1}"#).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("T_fcc") && msg.contains("T_fc") && msg.contains("noise_hold"),
        "{msg}"
    );
    let ok = Config::from_json_str(r#"{"T_fc": 0.312, "controller": "pid"}"#).unwrap();
    assert_eq!(ok.t_fc, 0.312);
    assert_eq!(Config::from_json_str("").unwrap(), Config::default());
    assert_eq!(Config::from_json_str("{}").unwrap(), Config::default());
    assert!(Config::from_json_str(r#"{"dt": -1}"#).is_err());
    assert!(Config::from_json_str(r#"{"controller": "pi"}"#).is_err());
}

#[test]
fn a_value_of_the_wrong_type_names_its_key() {
    for (text, key) in [
        (r#"{"controller": "pid", "T_fc": "abc"}"#, "`T_fc`"),
        (r#"{"T_fc": 0.3, "controller": "xyz"}"#, "`controller`"),
    ] {
        let msg = Config::from_json_str(text).unwrap_err().to_string();
        assert!(msg.contains(key), "{text}: {msg}");
    }
}

#[test]
fn describe_has_the_contract_shape() {
    let d = Config::default().describe();
    let names: Vec<&str> = d["inputs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["Kp", "Ki", "Kd", "lambda", "mu"]);
    assert_eq!(d["inputs"][0]["upper"], 5.0);
    assert_eq!(d["inputs"][3]["upper"], 2.0);
    let outs: Vec<&str> = d["outputs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["name"].as_str().unwrap())
        .collect();
    assert_eq!(outs, OUTPUT_NAMES);
    assert_eq!(outs, ["J", "ise", "isu", "max_abs_df", "unstable"]);
    assert_eq!(d["stochastic"], true);
    assert_eq!(d["run_defaults"]["budget"], 150);
    assert_eq!(d["run_defaults"]["initial"], 50);
    assert_eq!(d["run_defaults"]["repeats"], 10);
    assert_eq!(d["config"]["T_ic"], 0.004);
    let p = pid_cfg().describe();
    assert_eq!(p["inputs"].as_array().unwrap().len(), 3);
    // The effective config round-trips.
    let back = Config::from_json_value(d["config"].clone()).unwrap();
    assert_eq!(back, Config::default());
}

#[test]
fn bad_inputs_are_errors_not_panics() {
    let cfg = Config::default();
    assert!(simulate(&cfg, &[1.0, 2.0], 0).is_err());
    assert!(simulate(&cfg, &[1.0, 1.0, 1.0, 2.5, 0.5], 0).is_err());
    assert!(simulate(&cfg, &[f64::NAN, 1.0, 1.0, 0.5, 0.5], 0).is_err());
}

#[test]
fn options_run() {
    use krigopt_microgrid::config::{Du, LimiterOrder, LoadG, Quadrature, SwitchGate};
    let base = Config::default();
    let variants = [
        Config {
            du: Du::Rate,
            ..base.clone()
        },
        Config {
            quadrature: Quadrature::Trapezoid,
            ..base.clone()
        },
        Config {
            limiter_order: LimiterOrder::RateSat,
            ..base.clone()
        },
        Config {
            load_g: LoadG::Product,
            ..base.clone()
        },
        Config {
            switching: Switching::Naive,
            switch_gate: SwitchGate::U,
            ..base.clone()
        },
        Config {
            pv_lags: true,
            ..base.clone()
        },
        Config {
            wtg_min: Some(0.0),
            wtg_max: Some(0.244),
            ..base.clone()
        },
        Config {
            noise_hold: 0.01,
            ..base.clone()
        },
    ];
    for v in variants {
        let o = simulate(&v, &FOPID, 1).unwrap();
        assert!(o.j.is_finite() && o.j > 0.0);
    }
    // Trapezoid and rectangle agree closely (docs/microgrid-notes.md §I #18).
    let r = simulate(&base, &FOPID, 1).unwrap().j;
    let t = simulate(
        &Config {
            quadrature: Quadrature::Trapezoid,
            ..base
        },
        &FOPID,
        1,
    )
    .unwrap()
    .j;
    assert!(rel(t, r) < 1e-3);
}

#[test]
fn blow_up_reports_the_penalty_and_lanes_agree() {
    // Positive feedback (Kp < 0) with wide FC/DEG limits drives |Δf| past blowup_hz.
    let cfg = Config {
        fc_min: -1e3,
        fc_max: 1e3,
        fc_rate: 1e6,
        deg_min: -1e3,
        deg_max: 1e3,
        deg_rate: 1e6,
        ..pid_cfg()
    };
    let x = [-5.0, 0.0, 0.0];
    let o = simulate(&cfg, &x, 1).unwrap();
    assert!(o.unstable);
    assert_eq!(o.j, cfg.unstable_penalty);
    assert!(o.max_abs_df >= cfg.blowup_hz);
    let seeds = [1, 2, 3, 4, 5, 6];
    let many = simulate_many(&cfg, &x, &seeds).unwrap();
    for (s, m) in seeds.iter().zip(&many) {
        let one = simulate(&cfg, &x, *s).unwrap();
        assert_eq!(
            one.to_array().map(f64::to_bits),
            m.to_array().map(f64::to_bits)
        );
    }
}

#[test]
fn naive_switching_chatters_more_than_min_on() {
    let count_offs = |sw: Switching| {
        let cfg = Config {
            switching: sw,
            ..pid_cfg()
        };
        let tr = simulate_traced(&cfg, &PID, 4, 1).unwrap();
        tr.switch_on
            .windows(2)
            .filter(|w| w[0] == 1.0 && w[1] == 0.0)
            .count()
    };
    let naive = count_offs(Switching::Naive);
    let min_on = count_offs(Switching::MinOn);
    // min_on: at most one OFF per 10 s of the 220 s run.
    assert!(
        min_on <= 22 && naive > min_on,
        "naive {naive}, min_on {min_on}"
    );
}

#[test]
fn noise_off_is_deterministic_and_seed_independent() {
    let cfg = Config {
        noise: false,
        ..Config::default()
    };
    assert_eq!(
        simulate(&cfg, &FOPID, 1).unwrap(),
        simulate(&cfg, &FOPID, 2).unwrap()
    );
    assert_eq!(cfg.describe()["stochastic"], false);
}

#[test]
fn zero_gains_with_storage_follow_the_analytic_second_order_response() {
    // u ≡ 0, no wind, no droop, storage limits out of reach: with s = P_FESS + P_BESS,
    //   Δf' = (ΔP_ext + s − D·Δf)/2H,   s' = (−2Δf − s)/T_s,
    // a linear 2×2 system x' = A·x + B·ΔP_ext. A step of size A_k at t_k contributes
    // A_k·[A⁻¹(e^{Aτ} − I)B]_Δf, with the 2×2 exponential
    //   e^{Aτ} = e^{pτ}[cos(ωτ)·I + sin(ωτ)/ω·(A − p·I)], p = tr A/2, ω = √(det A − p²).
    let base = Config {
        droop: false,
        wind_steps: vec![],
        fess_min: -100.0,
        fess_max: 100.0,
        fess_rate: 1e9,
        bess_min: -100.0,
        bess_max: 100.0,
        bess_rate: 1e9,
        ..quiet()
    };
    let (d, two_h, ts): (f64, f64, f64) = (0.015, 0.1667, 0.1);
    let a = [[-d / two_h, 1.0 / two_h], [-2.0 / ts, -1.0 / ts]];
    let b = [1.0 / two_h, 0.0];
    let p = (a[0][0] + a[1][1]) / 2.0;
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    let w = (det - p * p).sqrt();
    assert!(w.is_finite() && w > 0.0, "complex pair expected");
    // A⁻¹ (e^{Aτ} − I) B, first component.
    let step = |tau: f64| {
        let (c, s) = ((w * tau).cos(), (w * tau).sin() / w);
        let e = (p * tau).exp();
        let m = [
            [e * (c + s * (a[0][0] - p)) - 1.0, e * s * a[0][1]],
            [e * s * a[1][0], e * (c + s * (a[1][1] - p)) - 1.0],
        ];
        let v = [
            m[0][0] * b[0] + m[0][1] * b[1],
            m[1][0] * b[0] + m[1][1] * b[1],
        ];
        // A⁻¹ = adj(A)/det
        (a[1][1] * v[0] - a[0][1] * v[1]) / det
    };
    let steps = [
        (0.0, 0.05),
        (180.0, 0.02),
        (0.0, -0.92),
        (110.0, -0.03),
        (130.0, -0.03),
        (150.0, -0.03),
        (170.0, 0.15),
        (190.0, -0.1),
    ];
    let worst = |dt: f64| {
        let cfg = Config { dt, ..base.clone() };
        let tr = simulate_traced(&cfg, &[0.0, 0.0, 0.0], 0, 1).unwrap();
        let mut worst: f64 = 0.0;
        for (t, df) in tr.t.iter().zip(&tr.df) {
            let exact: f64 = steps
                .iter()
                .filter(|s| *t >= s.0 - 1e-9)
                .map(|&(t0, amp)| amp * step(t - t0))
                .sum();
            worst = worst.max((df - exact).abs());
        }
        worst
    };
    // |Δf| is about 0.43 Hz; the deviation is ode3's truncation error on the eigenvalues
    // ≈ −5 ± 15i: small, and falling by 2³ when dt halves.
    let (e1, e2) = (worst(0.01), worst(0.005));
    assert!(e1 < 1e-4, "worst deviation {e1} Hz");
    let order = (e1 / e2).log2();
    assert!(
        (2.7..3.3).contains(&order),
        "observed order {order} ({e1} → {e2})"
    );
}
