//! The simulation: plant (MICROGRID.md "Plant"), disturbances (eqs. 5–8), controller, fixed-step
//! ode3 with per-stage limiters, switching logic, cost J (eq. 9) and blow-up detection.
//!
//! Realizations are simulated in *lanes*: the state is `[[f64; L]; NMAX]`, one column per noise
//! realization. The realizations of one evaluation share the controller, the schedules and every
//! constant, and differ only in their noise, so every operation is the same across lanes and the
//! lane loops compile to SIMD. Each lane performs exactly the floating-point operations of a
//! single-lane run in the same order, so a lane's result is bit-identical to `simulate` with its
//! seed.
//!
//! The inner loop allocates nothing: all state is in fixed-size arrays sized for the largest
//! controller (`NMAX`), with only the first `n` slots integrated.

use crate::config::{Config, Du, Initial, LimiterOrder, LoadG, Quadrature, SwitchGate, Switching};
use crate::controller::{Controller, MAX_BRANCH};
use crate::ode3::Ode3Work;
use crate::rng::NoiseStreams;
use crate::schedule::Schedule;
use crate::{Error, Outputs};

// Plant state slots.
pub(crate) const GW: usize = 0; // wind noise filter G_w φ_w
pub(crate) const GS: usize = 1; // solar noise filter
pub(crate) const GL1: usize = 2; // load filter, first term
pub(crate) const GL2: usize = 3; // load filter, second term
pub(crate) const WTG: usize = 4;
pub(crate) const FC1: usize = 5;
pub(crate) const FC2: usize = 6;
pub(crate) const FC3: usize = 7;
pub(crate) const GOV: usize = 8;
pub(crate) const TUR: usize = 9;
pub(crate) const FE: usize = 10;
pub(crate) const BE: usize = 11;
pub(crate) const DF: usize = 12;
pub(crate) const PV1: usize = 13;
pub(crate) const PV2: usize = 14;
/// Number of plant states (the controller's follow).
pub const NP: usize = 15;
/// State slots: plant plus the largest controller.
pub const NMAX: usize = NP + 2 * MAX_BRANCH;

/// Limiter slots.
const L_FC: usize = 0;
const L_DEG: usize = 1;
const L_FESS: usize = 2;
const L_BESS: usize = 3;

/// Saturation bounds and rate bound of one unit.
#[derive(Clone, Copy, Debug)]
pub struct Limit {
    pub lo: f64,
    pub hi: f64,
    pub rate: f64,
}

/// The limiter of MICROGRID.md: `s = clamp(raw, lo, hi); y = y_prev + clamp(s − y_prev, −r·h,
/// r·h)`, with `y_prev` the output at the last accepted step and h the time since it. With
/// `sat_first = false` the saturation comes after the rate limit instead (memory unsaturated).
/// The final clamp is a no-op in the default order (y lies between y_prev and s, both in
/// bounds) and is the saturation stage of the other order.
#[inline(always)]
pub fn limiter(raw: f64, y_prev: f64, lim: &Limit, h: f64, sat_first: bool) -> f64 {
    let pre = if sat_first { raw.max(lim.lo).min(lim.hi) } else { raw };
    let rh = lim.rate * h;
    let y = y_prev + (pre - y_prev).max(-rh).min(rh);
    if sat_first {
        y
    } else {
        y.max(lim.lo).min(lim.hi)
    }
}

/// The limiter's memory after an accepted step of length dt: the (saturated) output for
/// sat→rate, the rate-limited but unsaturated signal for rate→sat.
#[inline(always)]
fn limiter_memory(raw: f64, y_prev: f64, lim: &Limit, dt: f64, sat_first: bool) -> f64 {
    let pre = if sat_first { raw.max(lim.lo).min(lim.hi) } else { raw };
    let rh = lim.rate * dt;
    y_prev + (pre - y_prev).max(-rh).min(rh)
}

/// Everything one evaluation needs, precomputed from the config and x.
#[derive(Clone, Debug)]
pub struct Model {
    pub ctrl: Controller,
    n_states: usize,
    // plant
    inv_t_wtg: f64,
    k_wtg: f64,
    inv_t_fc: f64,
    inv_t_in: f64,
    inv_t_ic: f64,
    inv_t_g: f64,
    inv_t_t: f64,
    inv_t_fess: f64,
    inv_t_bess: f64,
    k_fess: f64,
    k_bess: f64,
    droop_r: f64,
    d: f64,
    inv_2h: f64,
    a_fc: f64,
    a_deg: f64,
    pv_lags: bool,
    wtg_lo: f64,
    wtg_hi: f64,
    pv_lo: f64,
    pv_hi: f64,
    limits: [Limit; 4],
    sat_first: bool,
    // disturbances
    noise: bool,
    noise_hold: f64,
    kw: f64,
    ks: f64,
    kl: f64,
    inv_tau_gw: f64,
    inv_tau_gs: f64,
    k_gl1: f64,
    inv_tau_gl1: f64,
    inv_tau_gl2: f64,
    load_prod: f64,
    load_sum: f64,
    load_chi_gain: f64,
    wind: Schedule,
    solar: Schedule,
    load: Schedule,
    // simulation
    dt: f64,
    tol: f64,
    n_steps: usize,
    n_first: usize,
    w: f64,
    kn: f64,
    du_rate: bool,
    trapezoid: bool,
    blowup_hz: f64,
    blowup_state: f64,
    penalty: f64,
    switching: Switching,
    switch_threshold: f64,
    min_on_steps: usize,
    gate_u: bool,
    x0: [f64; NMAX],
    y0: [f64; 4],
}

impl Model {
    pub fn new(cfg: &Config, x: &[f64]) -> Result<Model, Error> {
        cfg.validate()?;
        let ctrl = Controller::new(cfg, x)?;
        let dt = cfg.dt;
        let tol = 1e-6 * dt;
        let n_steps = ((cfg.t_end / dt) - 1e-9).ceil().max(1.0) as usize;
        // First step strictly inside the cost window (t_cost, t_end].
        let n_first = ((cfg.t_cost + tol) / dt).floor() as usize + 1;
        let lim = |lo, hi, rate| Limit { lo, hi, rate };
        let (load_prod, load_sum) = match cfg.load_g {
            LoadG::Sum => (0.0, 1.0),
            LoadG::Product => (1.0, 0.0),
        };
        let min_on = match cfg.switching {
            Switching::MinOn => cfg.min_on,
            _ => 0.0,
        };
        let mut m = Model {
            ctrl,
            n_states: NP + ctrl.n_states(),
            inv_t_wtg: 1.0 / cfg.t_wtg,
            k_wtg: cfg.k_wtg,
            inv_t_fc: 1.0 / cfg.t_fc,
            inv_t_in: 1.0 / cfg.t_in,
            inv_t_ic: 1.0 / cfg.t_ic,
            inv_t_g: 1.0 / cfg.t_g,
            inv_t_t: 1.0 / cfg.t_t,
            inv_t_fess: 1.0 / cfg.t_fess,
            inv_t_bess: 1.0 / cfg.t_bess,
            k_fess: cfg.k_fess,
            k_bess: cfg.k_bess,
            droop_r: if cfg.droop { 1.0 / cfg.r } else { 0.0 },
            d: cfg.d,
            inv_2h: 1.0 / cfg.two_h,
            a_fc: cfg.a_fc,
            a_deg: cfg.a_deg,
            pv_lags: cfg.pv_lags,
            wtg_lo: cfg.wtg_min.unwrap_or(f64::NEG_INFINITY),
            wtg_hi: cfg.wtg_max.unwrap_or(f64::INFINITY),
            pv_lo: cfg.pv_min.unwrap_or(f64::NEG_INFINITY),
            pv_hi: cfg.pv_max.unwrap_or(f64::INFINITY),
            limits: [
                lim(cfg.fc_min, cfg.fc_max, cfg.fc_rate),
                lim(cfg.deg_min, cfg.deg_max, cfg.deg_rate),
                lim(cfg.fess_min, cfg.fess_max, cfg.fess_rate),
                lim(cfg.bess_min, cfg.bess_max, cfg.bess_rate),
            ],
            sat_first: cfg.limiter_order == LimiterOrder::SatRate,
            noise: cfg.noise,
            noise_hold: cfg.noise_hold,
            kw: cfg.eta_w / cfg.beta_w.sqrt(),
            ks: cfg.eta_s / cfg.beta_s.sqrt(),
            kl: cfg.eta_l / cfg.beta_l.sqrt(),
            inv_tau_gw: 1.0 / cfg.tau_gw,
            inv_tau_gs: 1.0 / cfg.tau_gs,
            k_gl1: cfg.k_gl1,
            inv_tau_gl1: 1.0 / cfg.tau_gl1,
            inv_tau_gl2: 1.0 / cfg.tau_gl2,
            load_prod,
            load_sum,
            load_chi_gain: cfg.load_chi_gain,
            wind: Schedule::new(&cfg.wind_steps),
            solar: Schedule::new(&cfg.solar_steps),
            load: Schedule::new(&cfg.load_steps),
            dt,
            tol,
            n_steps,
            n_first,
            w: cfg.w,
            kn: cfg.kn,
            du_rate: cfg.du == Du::Rate,
            trapezoid: cfg.quadrature == Quadrature::Trapezoid,
            blowup_hz: cfg.blowup_hz,
            blowup_state: cfg.blowup_state,
            penalty: cfg.unstable_penalty,
            switching: cfg.switching,
            switch_threshold: cfg.switch_threshold,
            min_on_steps: ((min_on - tol) / dt).ceil().max(0.0) as usize,
            gate_u: cfg.switch_gate == SwitchGate::U,
            x0: [0.0; NMAX],
            y0: [0.0; 4],
        };
        match cfg.initial {
            Initial::Zero => {
                for (k, y) in m.y0.iter_mut().enumerate() {
                    *y = 0.0f64.max(m.limits[k].lo).min(m.limits[k].hi);
                }
            }
            Initial::Equilibrium => m.set_equilibrium()?,
        }
        Ok(m)
    }

    /// Number of integrated states.
    pub fn n_states(&self) -> usize {
        self.n_states
    }

    /// Number of steps of a run.
    pub fn n_steps(&self) -> usize {
        self.n_steps
    }

    /// The initial state (plant slots, then controller) and limiter memories.
    pub fn initial_state(&self) -> (&[f64], [f64; 4]) {
        (&self.x0[..self.n_states], self.y0)
    }

    /// The noise-free linear steady state for the t = 0⁺ inputs (MICROGRID_NOTES.md §F.4),
    /// solved in closed form: every lag sits at its DC gain times its input, the swing equation
    /// gives D·Δf = ΔP, and a controller with a pure integrator forces Δf = 0 (the integrator
    /// state then takes whatever value balances the power). Limiters are ignored for the solve;
    /// their memories are set to the clamped steady powers.
    fn set_equilibrium(&mut self) -> Result<(), Error> {
        let tol = self.tol;
        let gw = self.wind.value_at(0.0, tol);
        let gs = self.solar.value_at(0.0, tol);
        let sl = self.load.value_at(0.0, tol);
        let p_wtg = (self.k_wtg * gw).max(self.wtg_lo).min(self.wtg_hi);
        let p_pv = gs.max(self.pv_lo).min(self.pv_hi);
        // χ = 1 without noise.
        let p_l = sl + self.load_chi_gain;
        let p_net = p_wtg + p_pv - p_l;
        let a_u = self.a_fc + self.a_deg;
        let ctrl = self.ctrl;
        let (df, u) = if ctrl.integral.has_integrator() {
            if a_u == 0.0 {
                return Err(Error::Config(
                    "no equilibrium: a_fc + a_deg = 0 with an integrating controller; \
                     use initial = \"zero\""
                        .into(),
                ));
            }
            (0.0, -p_net / a_u)
        } else {
            let c0 = ctrl.direct + branch_dc(&ctrl.integral) + branch_dc(&ctrl.derivative);
            let den = self.d + self.droop_r + self.k_fess + self.k_bess + a_u * c0;
            let df = p_net / den;
            if !(den != 0.0 && df.is_finite()) {
                return Err(Error::Config(
                    "no equilibrium for this controller; use initial = \"zero\"".into(),
                ));
            }
            (df, -c0 * df)
        };
        let e = -df;
        let x = &mut self.x0;
        *x = [0.0; NMAX];
        x[WTG] = self.k_wtg * gw;
        x[PV1] = gs;
        x[PV2] = gs;
        x[FC1] = self.a_fc * u;
        x[FC2] = x[FC1];
        x[FC3] = x[FC1];
        x[GOV] = self.a_deg * u - self.droop_r * df;
        x[TUR] = x[GOV];
        x[FE] = -self.k_fess * df;
        x[BE] = -self.k_bess * df;
        x[DF] = df;
        // Controller states, branch by branch.
        let mut idx = NP;
        let out_d = branch_steady(&ctrl.derivative, e, None, &mut x[idx + ctrl.integral.len..]);
        let out_i_needed = u - ctrl.direct * e - out_d;
        branch_steady(&ctrl.integral, e, Some(out_i_needed), &mut x[idx..]);
        idx += ctrl.n_states();
        debug_assert_eq!(idx, self.n_states);
        let raws = [x[FC3], x[TUR], x[FE], x[BE]];
        for k in 0..4 {
            let l = self.limits[k];
            self.y0[k] = raws[k].max(l.lo).min(l.hi);
        }
        Ok(())
    }
}

/// DC gain of a branch without integrators (0 for an empty branch).
fn branch_dc(b: &crate::controller::Branch) -> f64 {
    if b.len == 0 {
        0.0
    } else {
        b.dc_gain()
    }
}

/// Steady states of one branch for a constant input e; returns the branch output. With
/// integrators the input must be 0 (Δf = 0) and `out_needed` fixes the last integrator's state:
/// everything upstream of it is zero, everything downstream sits at DC gain × its input.
fn branch_steady(
    b: &crate::controller::Branch,
    e: f64,
    out_needed: Option<f64>,
    xs: &mut [f64],
) -> f64 {
    let secs = b.sections();
    if secs.is_empty() {
        return 0.0;
    }
    let last_int = secs.iter().rposition(|s| s.is_integrator());
    let (start, mut v) = match (last_int, out_needed) {
        (Some(k), Some(out)) => {
            let down: f64 = secs[k + 1..].iter().map(|s| s.dc_gain()).product();
            for x in xs.iter_mut().take(k) {
                *x = 0.0;
            }
            let xk = out / down;
            xs[k] = xk;
            (k + 1, xk) // integrator output = its state
        }
        _ => (0, b.gain * e),
    };
    for (j, s) in secs.iter().enumerate().skip(start) {
        let xj = -s.b * v / s.a;
        xs[j] = xj;
        v = s.c * xj + s.d * v;
    }
    v
}

/// Per-lane signals computed by the right-hand side (kept from the first stage: the values at
/// the accepted point t_n).
#[derive(Clone, Copy)]
pub(crate) struct Aux<const L: usize> {
    pub u: [f64; L],
    pub dp: [f64; L],
    pub p_w_in: [f64; L],
    pub p_wtg: [f64; L],
    pub p_pv: [f64; L],
    pub p_l: [f64; L],
    pub p_fc: [f64; L],
    pub p_deg: [f64; L],
    pub p_fess: [f64; L],
    pub p_bess: [f64; L],
}

impl<const L: usize> Default for Aux<L> {
    fn default() -> Self {
        Aux {
            u: [0.0; L],
            dp: [0.0; L],
            p_w_in: [0.0; L],
            p_wtg: [0.0; L],
            p_pv: [0.0; L],
            p_l: [0.0; L],
            p_fc: [0.0; L],
            p_deg: [0.0; L],
            p_fess: [0.0; L],
            p_bess: [0.0; L],
        }
    }
}

/// The held inputs of one step, shared by its three stages.
struct StepInputs<'a, const L: usize> {
    /// Schedule values [Γ_w, Γ_s, S_L] per stage.
    sched: [[f64; 3]; 3],
    phi: &'a [[f64; L]; 3],
    ymem: &'a [[f64; L]; 4],
    gate_in: &'a [f64; L],
    gate_out: &'a [f64; L],
}

/// The right-hand side f(t + c·dt, x) for all lanes (MICROGRID_NOTES.md §A.2).
#[inline(always)]
fn rhs<const L: usize>(
    m: &Model,
    stage: usize,
    c: f64,
    inp: &StepInputs<'_, L>,
    x: &[[f64; L]; NMAX],
    dx: &mut [[f64; L]; NMAX],
    aux: &mut Aux<L>,
) {
    let h = c * m.dt;
    // Controller: u = direct·e + integral branch + derivative branch, e = −Δf.
    let mut e = [0.0; L];
    let mut u = [0.0; L];
    for l in 0..L {
        e[l] = -x[DF][l];
        u[l] = m.ctrl.direct * e[l];
    }
    let mut idx = NP;
    for br in [&m.ctrl.integral, &m.ctrl.derivative] {
        if br.len == 0 {
            continue;
        }
        let mut v = [0.0; L];
        for l in 0..L {
            v[l] = br.gain * e[l];
        }
        for s in br.sections() {
            let xi = &x[idx];
            let di = &mut dx[idx];
            for l in 0..L {
                di[l] = s.a * xi[l] + s.b * v[l];
                v[l] = s.c * xi[l] + s.d * v[l];
            }
            idx += 1;
        }
        for l in 0..L {
            u[l] += v[l];
        }
    }

    let [gam_w, gam_s, s_l] = inp.sched[stage];
    let lims = &m.limits;
    for l in 0..L {
        // Disturbances: χ = 1 + (η/√β)·(φ − Gφ), G's as states.
        let phw = inp.phi[0][l];
        let phs = inp.phi[1][l];
        let phl = inp.phi[2][l];
        let ew = phw - x[GW][l];
        dx[GW][l] = ew * m.inv_tau_gw;
        let p_w_in = (1.0 + m.kw * ew) * gam_w;
        let es = phs - x[GS][l];
        dx[GS][l] = es * m.inv_tau_gs;
        let p_pv_in = (1.0 + m.ks * es) * gam_s;
        let g1 = x[GL1][l];
        let g2 = x[GL2][l];
        dx[GL1][l] = (m.k_gl1 * phl - g1) * m.inv_tau_gl1;
        dx[GL2][l] = (m.load_prod * g1 + m.load_sum * phl - g2) * m.inv_tau_gl2;
        let g_phi = g2 + m.load_sum * g1;
        let p_l = s_l + m.load_chi_gain * (1.0 + m.kl * (phl - g_phi));

        // Renewables.
        let wtg = x[WTG][l];
        dx[WTG][l] = (m.k_wtg * p_w_in - wtg) * m.inv_t_wtg;
        let p_wtg = wtg.max(m.wtg_lo).min(m.wtg_hi);
        let pv1 = x[PV1][l];
        let pv2 = x[PV2][l];
        dx[PV1][l] = (p_pv_in - pv1) * m.inv_t_in;
        dx[PV2][l] = (pv1 - pv2) * m.inv_t_ic;
        let p_pv = if m.pv_lags { pv2 } else { p_pv_in };
        let p_pv = p_pv.max(m.pv_lo).min(m.pv_hi);

        let df = x[DF][l];
        let uu = u[l] * inp.gate_in[l];
        // Fuel cell: FC → inverter → interconnection device, then the limiter.
        let f1 = x[FC1][l];
        let f2 = x[FC2][l];
        let f3 = x[FC3][l];
        dx[FC1][l] = (m.a_fc * uu - f1) * m.inv_t_fc;
        dx[FC2][l] = (f1 - f2) * m.inv_t_in;
        dx[FC3][l] = (f2 - f3) * m.inv_t_ic;
        let p_fc = limiter(f3, inp.ymem[L_FC][l], &lims[L_FC], h, m.sat_first) * inp.gate_out[l];
        // Diesel: governor with droop, turbine, limiter.
        let xg = x[GOV][l];
        let xt = x[TUR][l];
        dx[GOV][l] = (m.a_deg * uu - m.droop_r * df - xg) * m.inv_t_g;
        dx[TUR][l] = (xg - xt) * m.inv_t_t;
        let p_deg =
            limiter(xt, inp.ymem[L_DEG][l], &lims[L_DEG], h, m.sat_first) * inp.gate_out[l];
        // Storage, fed by −Δf.
        let fe = x[FE][l];
        let be = x[BE][l];
        dx[FE][l] = (-m.k_fess * df - fe) * m.inv_t_fess;
        dx[BE][l] = (-m.k_bess * df - be) * m.inv_t_bess;
        let p_fess = limiter(fe, inp.ymem[L_FESS][l], &lims[L_FESS], h, m.sat_first);
        let p_bess = limiter(be, inp.ymem[L_BESS][l], &lims[L_BESS], h, m.sat_first);
        // Swing: 2H·Δf' + D·Δf = ΔP.
        let dp = p_wtg + p_pv + p_fc + p_deg + p_fess + p_bess - p_l;
        dx[DF][l] = (dp - m.d * df) * m.inv_2h;

        aux.u[l] = u[l];
        aux.dp[l] = dp;
        aux.p_w_in[l] = p_w_in;
        aux.p_wtg[l] = p_wtg;
        aux.p_pv[l] = p_pv;
        aux.p_l[l] = p_l;
        aux.p_fc[l] = p_fc;
        aux.p_deg[l] = p_deg;
        aux.p_fess[l] = p_fess;
        aux.p_bess[l] = p_bess;
    }
}

/// Receives the lane-0 signals at every accepted point (the traced run); the fast path uses
/// [`NoSink`], which compiles to nothing.
pub(crate) trait Sink {
    const ACTIVE: bool;
    fn record(&mut self, step: usize, t: f64, df: f64, aux: &Aux<1>, on: bool);
}

pub(crate) struct NoSink;

impl Sink for NoSink {
    const ACTIVE: bool = false;
    fn record(&mut self, _: usize, _: f64, _: f64, _: &Aux<1>, _: bool) {}
}

/// Runs L realizations (one per seed) to the end and returns their outputs.
#[inline(always)]
pub(crate) fn run_lanes<const L: usize, S: Sink>(
    m: &Model,
    seeds: &[u64; L],
    sink: &mut S,
) -> [Outputs; L] {
    let n = m.n_states;
    let dt = m.dt;
    let tol = m.tol;
    let mut x = [[0.0; L]; NMAX];
    for i in 0..n {
        x[i] = [m.x0[i]; L];
    }
    let mut ymem = [[0.0; L]; 4];
    for k in 0..4 {
        ymem[k] = [m.y0[k]; L];
    }
    let mut rngs: [NoiseStreams; L] = seeds.map(NoiseStreams::new);
    let mut phi = [[0.0; L]; 3];
    let mut next_draw: u64 = 0; // index k of the next draw time k·noise_hold
    let mut on = [true; L];
    let mut on_steps = [0usize; L];
    let mut gate_in = [1.0; L];
    let mut gate_out = [1.0; L];
    let mut alive = [true; L];
    let mut out = [Outputs::default(); L];
    let mut ise = [0.0; L];
    let mut isu = [0.0; L];
    let mut max_df = [0.0f64; L];
    let mut u_prev = [0.0; L];
    let mut first_f = [[0.0; 2]; L]; // trapezoid: (Δf², Δu²) at the window's left end
    let mut last_f = [[0.0; 2]; L];
    let mut work = Ode3Work::<L, NMAX>::default();
    let mut aux = Aux::<L>::default();
    let mut scratch = Aux::<L>::default();
    let mut c_wind = m.wind.cursor();
    let mut c_solar = m.solar.cursor();
    let mut c_load = m.load.cursor();
    let zero_state = m.x0; // dead lanes are parked at the initial state (no NaN traffic)

    for step in 0..=m.n_steps {
        let t = step as f64 * dt;

        // Blow-up detection on the accepted state x(t_n).
        let mut ok = [true; L];
        for i in 0..n {
            for l in 0..L {
                ok[l] &= x[i][l].abs() <= m.blowup_state;
            }
        }
        for l in 0..L {
            ok[l] &= x[DF][l].abs() <= m.blowup_hz;
        }
        let mut any_alive = false;
        for l in 0..L {
            if alive[l] && !ok[l] {
                alive[l] = false;
                let a = x[DF][l].abs();
                let md = if a.is_finite() {
                    max_df[l].max(a)
                } else {
                    max_df[l].max(m.blowup_hz)
                };
                out[l] = Outputs {
                    j: m.penalty,
                    ise: ise[l] * dt,
                    isu: isu[l] * dt,
                    max_abs_df: md,
                    unstable: true,
                };
                for i in 0..n {
                    x[i][l] = zero_state[i];
                }
                for k in 0..4 {
                    ymem[k][l] = m.y0[k];
                }
            }
            any_alive |= alive[l];
        }
        if !any_alive {
            return out;
        }

        // Noise: a fresh φ for each stream at t = k·noise_hold, held in between.
        if m.noise && t + tol >= next_draw as f64 * m.noise_hold {
            for l in 0..L {
                phi[0][l] = rngs[l].wind.next_sym();
                phi[1][l] = rngs[l].solar.next_sym();
                phi[2][l] = rngs[l].load.next_sym();
            }
            while next_draw as f64 * m.noise_hold <= t + tol {
                next_draw += 1;
            }
        }
        let sw = c_wind.stage_values(t, dt, tol);
        let ss = c_solar.stage_values(t, dt, tol);
        let sl = c_load.stage_values(t, dt, tol);
        let inp = StepInputs {
            sched: [
                [sw[0], ss[0], sl[0]],
                [sw[1], ss[1], sl[1]],
                [sw[2], ss[2], sl[2]],
            ],
            phi: &phi,
            ymem: &ymem,
            gate_in: &gate_in,
            gate_out: &gate_out,
        };

        work.first_stage(&x, &mut |s, c, xs, dxs| rhs(m, s, c, &inp, xs, dxs, &mut aux));

        // Cost at the accepted point t_n.
        for l in 0..L {
            let du = if m.du_rate {
                if step == 0 {
                    0.0
                } else {
                    (aux.u[l] - u_prev[l]) / dt
                }
            } else {
                aux.u[l]
            };
            u_prev[l] = aux.u[l];
            let df = x[DF][l];
            let f = [df * df, du * du];
            if step >= m.n_first {
                ise[l] += f[0];
                isu[l] += f[1];
                max_df[l] = max_df[l].max(df.abs());
                last_f[l] = f;
            } else if step + 1 == m.n_first {
                first_f[l] = f;
            }
        }
        if S::ACTIVE {
            let a1 = Aux::<1> {
                u: [aux.u[0]],
                dp: [aux.dp[0]],
                p_w_in: [aux.p_w_in[0]],
                p_wtg: [aux.p_wtg[0]],
                p_pv: [aux.p_pv[0]],
                p_l: [aux.p_l[0]],
                p_fc: [aux.p_fc[0]],
                p_deg: [aux.p_deg[0]],
                p_fess: [aux.p_fess[0]],
                p_bess: [aux.p_bess[0]],
            };
            sink.record(step, t, x[DF][0], &a1, on[0]);
        }
        if step == m.n_steps {
            break;
        }

        work.finish(&mut x, n, dt, &mut |s, c, xs, dxs| {
            rhs(m, s, c, &inp, xs, dxs, &mut scratch)
        });

        // Limiter memories at the new accepted point (h = dt).
        let raws = [FC3, TUR, FE, BE];
        for k in 0..4 {
            for l in 0..L {
                ymem[k][l] = limiter_memory(x[raws[k]][l], ymem[k][l], &m.limits[k], dt, m.sat_first);
            }
        }

        // Switching logic, once per major step on |Δf(t_{n+1})|.
        if m.switching != Switching::Off {
            for l in 0..L {
                let a = x[DF][l].abs();
                if on[l] {
                    on_steps[l] += 1;
                    if on_steps[l] >= m.min_on_steps && a < m.switch_threshold {
                        on[l] = false;
                    }
                } else if a >= m.switch_threshold {
                    on[l] = true;
                    on_steps[l] = 0;
                }
                let g = if on[l] { 1.0 } else { 0.0 };
                if m.gate_u {
                    gate_in[l] = g;
                } else {
                    gate_out[l] = g;
                }
            }
        }
    }

    for l in 0..L {
        if !alive[l] {
            continue;
        }
        let (mut s_f, mut s_u) = (ise[l], isu[l]);
        if m.trapezoid {
            s_f += 0.5 * (first_f[l][0] - last_f[l][0]);
            s_u += 0.5 * (first_f[l][1] - last_f[l][1]);
        }
        let ise_v = s_f * dt;
        let isu_v = s_u * dt;
        let j = m.w * ise_v + (1.0 - m.w) / m.kn * isu_v;
        out[l] = if j.is_finite() {
            Outputs { j, ise: ise_v, isu: isu_v, max_abs_df: max_df[l], unstable: false }
        } else {
            Outputs {
                j: m.penalty,
                ise: ise_v,
                isu: isu_v,
                max_abs_df: max_df[l],
                unstable: true,
            }
        };
    }
    out
}

/// Lane runner compiled for the baseline target and, on x86-64, for AVX2 (chosen at run time).
/// Both perform the same IEEE operations (no FMA contraction is ever emitted by rustc), so the
/// result does not depend on which one runs.
pub(crate) fn run<const L: usize, S: Sink>(m: &Model, seeds: &[u64; L], sink: &mut S) -> [Outputs; L] {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { run_avx2::<L, S>(m, seeds, sink) };
        }
    }
    run_lanes::<L, S>(m, seeds, sink)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn run_avx2<const L: usize, S: Sink>(m: &Model, seeds: &[u64; L], sink: &mut S) -> [Outputs; L] {
    run_lanes::<L, S>(m, seeds, sink)
}
