//! Microgrid FOPID frequency-control simulator (docs/microgrid.md), the reference krigopt plugin.
//!
//! An isolated AC microgrid (wind, solar, diesel, fuel cell, battery, flywheel) whose frequency
//! is held by a PID or fractional-order PID controller, after Pan & Das, "Kriging based
//! surrogate modeling for fractional order control of microgrids" (IEEE TSG 2015). One
//! evaluation simulates 0–220 s with Bogacki–Shampine (`ode3`) at dt = 0.01 s and returns the
//! paper's cost J (eq. 9) and four observations.
//!
//! Modules:
//! - [`config`]: every parameter and every reconstruction choice as a config key, the problem
//!   description JSON.
//! - [`ora`]: Oustaloup's approximation as first-order sections.
//! - [`controller`]: the (FO)PID as two section cascades.
//! - [`lanes`]: the SIMD lane vector type.
//! - [`ode3`]: the fixed-step Bogacki–Shampine integrator, generic over lanes.
//! - [`schedule`]: the step schedules Γ_w, Γ_s, S_L.
//! - [`rng`]: SplitMix64-seeded xoshiro256++, three streams per seed.
//! - [`sim`]: the model and the lane-parallel simulation loop.
//! - [`plugin`]: the C-ABI plugin glue.
//!
//! Entry points: [`simulate`] (one seed), [`simulate_many`] (several seeds at once, in SIMD
//! lanes; bit-identical to calling [`simulate`] per seed) and [`simulate_traced`] (decimated
//! signals for the figures).
//!
//! # Choices where docs/microgrid.md leaves room (all are config keys)
//!
//! - **Random numbers.** One SplitMix64 seeded with the evaluation seed initialises three
//!   xoshiro256++ streams (wind, solar, load); φ = 2·U[0,1) − 1 from the top 53 bits. A draw
//!   happens at the first step with t ≥ k·`noise_hold` and is held over whole steps.
//! - **`fo_integral = "integer_times_ora"`** is FOMCON's ceil convention for every non-integer
//!   λ: Ki·(1/s)·ORA(1−λ) for 0 < λ < 1 (as docs/microgrid.md says) and Ki·(1/s²)·ORA(2−λ) for
//!   1 < λ < 2 (docs/microgrid.md only spells out the first case).
//! - **Blow-up.** Besides |Δf| > `blowup_hz` and non-finite states, Σ|state| >
//!   `blowup_state` (1e8) stops a run: a diverging I/C mode can hide behind the FC limiter and
//!   grow for the whole run without overflowing.
//! - **Outputs.** `ise`, `isu` and `max_abs_df` are over the cost window (t_cost, t_end]; for a
//!   blown-up run `ise`/`isu` are the sums up to the stop and `max_abs_df` includes the value
//!   that stopped it.
//! - **Switching** starts ON under both initial states (docs/microgrid.md; the notes suggest OFF
//!   under a zero start, which then switches ON at the first step anyway because |Δf| grows).
//! - **Equilibrium start** is solved in closed form (linear, limiters ignored, memories set to
//!   the clamped steady powers); a configuration without an equilibrium is an error asking for
//!   `initial = "zero"`.
//! - **Integer differentiator** is the filtered s·N_d/(s+N_d) (N_d = 100), as in the table.

pub mod config;
pub mod controller;
pub mod lanes;
pub mod ode3;
pub mod ora;
pub mod plugin;
pub mod rng;
pub mod schedule;
pub mod sim;

pub use config::Config;
pub use sim::Model;
use sim::{Aux, NoSink, Sink};

/// Names of the outputs, in order (the objective first).
pub const OUTPUT_NAMES: [&str; 5] = ["J", "ise", "isu", "max_abs_df", "unstable"];

/// The plugin's traces (ABI 1.1), in column order, with units: the fields of [`Trace`] under
/// their description names. One sample is one accepted step (dt = 0.01 s by default).
pub const TRACE_COLUMNS: [(&str, Option<&str>); 13] = [
    ("t", Some("s")),
    ("df", Some("Hz")),
    ("u", Some("pu")),
    ("p_fc", Some("pu")),
    ("p_deg", Some("pu")),
    ("p_fess", Some("pu")),
    ("p_bess", Some("pu")),
    ("switch", None),
    ("dp", Some("pu")),
    ("p_w_in", Some("pu")),
    ("p_wtg", Some("pu")),
    ("p_pv", Some("pu")),
    ("p_l", Some("pu")),
];

/// An error from config parsing or an evaluation's inputs.
#[derive(Clone, Debug, PartialEq)]
pub enum Error {
    /// The configuration is invalid (unknown key, bad value, no equilibrium).
    Config(String),
    /// The inputs x are invalid (wrong count, non-finite, order outside [0, 2]).
    Input(String),
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Error::Config(m) => write!(f, "microgrid config: {m}"),
            Error::Input(m) => write!(f, "microgrid input: {m}"),
        }
    }
}

impl std::error::Error for Error {}

/// The outputs of one realization.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Outputs {
    /// The cost J = ∫(w·Δf² + (1−w)/K_n·Δu²) dt over (t_cost, t_end], or `unstable_penalty`.
    pub j: f64,
    /// ∫Δf² dt over the cost window (up to the stop for an unstable run).
    pub ise: f64,
    /// ∫Δu² dt over the cost window (up to the stop for an unstable run).
    pub isu: f64,
    /// max |Δf| over the cost window; for an unstable run also the value that stopped it
    /// (`blowup_hz` if that was not finite).
    pub max_abs_df: f64,
    /// The run blew up (a state non-finite, Σ|state| > `blowup_state`, or |Δf| > `blowup_hz`).
    pub unstable: bool,
}

impl Outputs {
    /// The outputs in the order of [`OUTPUT_NAMES`].
    pub fn to_array(&self) -> [f64; 5] {
        [
            self.j,
            self.ise,
            self.isu,
            self.max_abs_df,
            if self.unstable { 1.0 } else { 0.0 },
        ]
    }
}

/// Simulates one realization (noise from `seed`) at controller parameters `x`
/// (Kp, Ki, Kd for PID; Kp, Ki, Kd, λ, μ for FOPID).
pub fn simulate(cfg: &Config, x: &[f64], seed: u64) -> Result<Outputs, Error> {
    let m = Model::new(cfg, x)?;
    Ok(sim::run::<1, NoSink>(&m, &[seed], &mut NoSink)[0])
}

/// Lanes per SIMD batch in [`simulate_many`] (measured in the bench: 4 lanes fill an AVX2
/// register of f64).
pub const LANES: usize = 4;

/// Simulates one realization per seed, several at a time in SIMD lanes. The realizations share
/// everything but their noise; the result for each seed is bit-identical to
/// [`simulate`]`(cfg, x, seed)`.
pub fn simulate_many(cfg: &Config, x: &[f64], seeds: &[u64]) -> Result<Vec<Outputs>, Error> {
    let m = Model::new(cfg, x)?;
    Ok(simulate_many_model(&m, seeds))
}

/// [`simulate_many`] for a prepared model.
pub fn simulate_many_model(m: &Model, seeds: &[u64]) -> Vec<Outputs> {
    let mut out = Vec::with_capacity(seeds.len());
    let mut chunks = seeds.chunks_exact(LANES);
    for c in &mut chunks {
        let s: [u64; LANES] = [c[0], c[1], c[2], c[3]];
        out.extend_from_slice(&sim::run::<LANES, NoSink>(m, &s, &mut NoSink));
    }
    let rest = chunks.remainder();
    match rest.len() {
        0 => {}
        1 => out.push(sim::run::<1, NoSink>(m, &[rest[0]], &mut NoSink)[0]),
        2 => out.extend_from_slice(&sim::run::<2, NoSink>(m, &[rest[0], rest[1]], &mut NoSink)),
        _ => {
            // Pad the last batch with a copy of its first seed; the copy is discarded.
            let mut s = [rest[0]; LANES];
            s[..rest.len()].copy_from_slice(rest);
            let r = sim::run::<LANES, NoSink>(m, &s, &mut NoSink);
            out.extend_from_slice(&r[..rest.len()]);
        }
    }
    out
}

/// [`simulate_many_model`] with an explicit lane count (any L ≥ 1; the last batch is padded
/// with copies of its first seed). For benchmarks: the results do not depend on L.
pub fn simulate_many_lanes<const L: usize>(m: &Model, seeds: &[u64]) -> Vec<Outputs> {
    let mut out = Vec::with_capacity(seeds.len());
    for c in seeds.chunks(L) {
        let mut s = [c[0]; L];
        s[..c.len()].copy_from_slice(c);
        let r = sim::run::<L, NoSink>(m, &s, &mut NoSink);
        out.extend_from_slice(&r[..c.len()]);
    }
    out
}

/// Mean of the outputs of several realizations (what the host does with `repeats`; `unstable`
/// becomes the fraction of unstable realizations).
pub fn mean_outputs(outs: &[Outputs]) -> [f64; 5] {
    let mut acc = [0.0; 5];
    for o in outs {
        for (a, v) in acc.iter_mut().zip(o.to_array()) {
            *a += v;
        }
    }
    let n = outs.len().max(1) as f64;
    acc.map(|a| a / n)
}

/// Decimated signals of one realization, for the figures.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trace {
    /// Time, s.
    pub t: Vec<f64>,
    /// Frequency deviation Δf, Hz.
    pub df: Vec<f64>,
    /// Controller output u, pu.
    pub u: Vec<f64>,
    /// Power balance ΔP (deficit < 0, excess > 0), pu.
    pub dp: Vec<f64>,
    /// Wind power before the WTG lag, χ_w·Γ_w (Fig. 4), pu.
    pub p_w_in: Vec<f64>,
    pub p_wtg: Vec<f64>,
    pub p_pv: Vec<f64>,
    pub p_l: Vec<f64>,
    /// FC and DEG powers after limiters and switching gate.
    pub p_fc: Vec<f64>,
    pub p_deg: Vec<f64>,
    pub p_fess: Vec<f64>,
    pub p_bess: Vec<f64>,
    /// Switching state (1 = FC and DEG connected).
    pub switch_on: Vec<f64>,
    /// The outputs of the run.
    pub outputs: Outputs,
}

struct TraceSink {
    every: usize,
    trace: Trace,
}

impl Sink for TraceSink {
    const ACTIVE: bool = true;
    fn record(&mut self, step: usize, t: f64, df: f64, aux: &Aux<1>, on: bool) {
        if step % self.every != 0 {
            return;
        }
        let tr = &mut self.trace;
        tr.t.push(t);
        tr.df.push(df);
        tr.u.push(aux.u[0]);
        tr.dp.push(aux.dp[0]);
        tr.p_w_in.push(aux.p_w_in[0]);
        tr.p_wtg.push(aux.p_wtg[0]);
        tr.p_pv.push(aux.p_pv[0]);
        tr.p_l.push(aux.p_l[0]);
        tr.p_fc.push(aux.p_fc[0]);
        tr.p_deg.push(aux.p_deg[0]);
        tr.p_fess.push(aux.p_fess[0]);
        tr.p_bess.push(aux.p_bess[0]);
        tr.switch_on.push(if on { 1.0 } else { 0.0 });
    }
}

/// Simulates one realization and records the signals at every `every`-th accepted step (1 =
/// every step). The outputs equal [`simulate`]'s. A run that blows up ends its trace there.
pub fn simulate_traced(cfg: &Config, x: &[f64], seed: u64, every: usize) -> Result<Trace, Error> {
    let m = Model::new(cfg, x)?;
    let mut sink = TraceSink {
        every: every.max(1),
        trace: Trace::default(),
    };
    let out = sim::run::<1, TraceSink>(&m, &[seed], &mut sink)[0];
    sink.trace.outputs = out;
    Ok(sink.trace)
}
