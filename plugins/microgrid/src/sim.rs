//! The simulation: plant (docs/microgrid.md "Plant"), disturbances (eqs. 5–8), controller, fixed-step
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
use crate::lanes::V;
use crate::ode3::{Ode3Work, Rhs};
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
/// Number of plant slots (the controller's follow). The last two (PV1, PV2) exist only with
/// `pv_lags = true`; otherwise the controller starts at slot [`NP_NO_PV`].
pub const NP: usize = 15;
/// Plant states without the PV lags.
pub const NP_NO_PV: usize = 13;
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

/// The limiter of docs/microgrid.md: `s = clamp(raw, lo, hi); y = y_prev + clamp(s − y_prev, −r·h,
/// r·h)`, with `y_prev` the output at the last accepted step and h the time since it. With
/// `sat_first = false` the saturation comes after the rate limit instead (memory unsaturated).
/// Scalar form of the lane code the simulation runs (the same function, one lane).
pub fn limiter(raw: f64, y_prev: f64, lim: &Limit, h: f64, sat_first: bool) -> f64 {
    limiter_v(V([raw]), V([y_prev]), lim, h, sat_first, h == 0.0).0[0]
}

/// The limiter's memory after an accepted step of length dt: the (saturated) output for
/// sat→rate, the rate-limited but unsaturated signal for rate→sat. Scalar form of the lane code.
pub fn limiter_memory(raw: f64, y_prev: f64, lim: &Limit, dt: f64, sat_first: bool) -> f64 {
    limiter_memory_v(V([raw]), V([y_prev]), lim, dt, sat_first).0[0]
}

/// Everything one evaluation needs, precomputed from the config and x.
#[derive(Clone, Debug)]
pub struct Model {
    pub ctrl: Controller,
    /// First controller slot (13, or 15 with the PV lags).
    c0: usize,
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
        // t_end/dt rounded when it is an integer up to rounding (220/0.01 is 21999.999...),
        // else rounded up so the run covers t_end.
        let ratio = cfg.t_end / dt;
        let n_steps = if (ratio - ratio.round()).abs() <= 1e-6 * ratio.max(1.0) {
            ratio.round()
        } else {
            ratio.ceil()
        }
        .max(1.0) as usize;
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
            c0: if cfg.pv_lags { NP } else { NP_NO_PV },
            n_states: if cfg.pv_lags { NP } else { NP_NO_PV } + ctrl.n_states(),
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

    /// The noise-free linear steady state for the t = 0⁺ inputs (docs/microgrid-notes.md §F.4),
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
        if self.pv_lags {
            x[PV1] = gs;
            x[PV2] = gs;
        }
        x[FC1] = self.a_fc * u;
        x[FC2] = x[FC1];
        x[FC3] = x[FC1];
        x[GOV] = self.a_deg * u - self.droop_r * df;
        x[TUR] = x[GOV];
        x[FE] = -self.k_fess * df;
        x[BE] = -self.k_bess * df;
        x[DF] = df;
        // Controller states, branch by branch.
        let mut idx = self.c0;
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
        let xj = -v / s.a;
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

/// The model's right-hand side as an [`Rhs`], forced inline into the step loop.
struct StageRhs<'a, 'b, const L: usize> {
    m: &'a Model,
    inp: &'a StepInputs<'b, L>,
    aux: &'a mut Aux<L>,
}

impl<const L: usize> Rhs<L, NMAX> for StageRhs<'_, '_, L> {
    #[inline(always)]
    fn eval(&mut self, stage: usize, c: f64, x: &[[f64; L]; NMAX], dx: &mut [[f64; L]; NMAX]) {
        rhs(self.m, stage, c, self.inp, x, dx, self.aux)
    }
}

/// [`limiter_memory`] for all lanes.
#[inline(always)]
fn limiter_memory_v<const L: usize>(
    raw: V<L>,
    y_prev: V<L>,
    lim: &Limit,
    dt: f64,
    sat_first: bool,
) -> V<L> {
    let pre = if sat_first {
        raw.clamp(lim.lo, lim.hi)
    } else {
        raw
    };
    let rh = lim.rate * dt;
    pre.max_v(y_prev - rh).min_v(y_prev + rh)
}

/// The limiter of all lanes. In the default order y lies between y_prev and s, both within
/// bounds, so no final clamp is needed; the other order clamps last. At stage
/// 0 (h = 0) the rate bound is zero and the output is the memory itself, so that case skips
/// the arithmetic.
#[inline(always)]
fn limiter_v<const L: usize>(
    raw: V<L>,
    y_prev: V<L>,
    lim: &Limit,
    h: f64,
    sat_first: bool,
    stage0: bool,
) -> V<L> {
    if stage0 {
        return if sat_first {
            y_prev
        } else {
            y_prev.clamp(lim.lo, lim.hi)
        };
    }
    let pre = if sat_first {
        raw.clamp(lim.lo, lim.hi)
    } else {
        raw
    };
    let rh = lim.rate * h;
    // y_prev + clamp(s − y_prev, −r·h, r·h), written as clamp(s, y_prev − r·h, y_prev + r·h):
    // equal in exact arithmetic, and the window is known at the start of the step, so only two
    // compare-selects sit on the stage's critical path instead of a subtract, two compares and
    // an add.
    let y = pre.max_v(y_prev - rh).min_v(y_prev + rh);
    if sat_first {
        y
    } else {
        y.clamp(lim.lo, lim.hi)
    }
}

/// The right-hand side f(t + c·dt, x) for all lanes (docs/microgrid-notes.md §A.2). Stage 0's
/// signals (the values at the accepted point) are written to `aux`.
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
    let stage0 = stage == 0;
    // Controller: u = direct·e + integral branch + derivative branch, e = −Δf.
    let df = V(x[DF]);
    let e = -df;
    let mut u = e * m.ctrl.direct;
    let mut idx = m.c0;
    for br in [&m.ctrl.integral, &m.ctrl.derivative] {
        if br.len == 0 {
            continue;
        }
        let mut v = e * br.gain;
        for s in br.sections() {
            let xi = V(x[idx]);
            dx[idx] = (xi * s.a + v).0;
            // ORA factors have d = 1; v·1 is exact, so skipping it changes no bit and takes a
            // multiply off the chain that runs through all sections.
            v = if s.d == 1.0 {
                xi * s.c + v
            } else {
                xi * s.c + v * s.d
            };
            idx += 1;
        }
        u = u + v;
    }

    let [gam_w, gam_s, s_l] = inp.sched[stage];
    let lims = &m.limits;
    // Disturbances: χ = 1 + (η/√β)·(φ − Gφ), the G's as states.
    let phw = V(inp.phi[0]);
    let phs = V(inp.phi[1]);
    let phl = V(inp.phi[2]);
    let ew = phw - V(x[GW]);
    dx[GW] = (ew * m.inv_tau_gw).0;
    let p_w_in = (ew * m.kw + 1.0) * gam_w;
    let es = phs - V(x[GS]);
    dx[GS] = (es * m.inv_tau_gs).0;
    let p_pv_in = (es * m.ks + 1.0) * gam_s;
    let g1 = V(x[GL1]);
    let g2 = V(x[GL2]);
    dx[GL1] = ((phl * m.k_gl1 - g1) * m.inv_tau_gl1).0;
    dx[GL2] = ((g1 * m.load_prod + phl * m.load_sum - g2) * m.inv_tau_gl2).0;
    let g_phi = g2 + g1 * m.load_sum;
    let p_l = ((phl - g_phi) * m.kl + 1.0) * m.load_chi_gain + s_l;

    // Renewables.
    let wtg = V(x[WTG]);
    dx[WTG] = ((p_w_in * m.k_wtg - wtg) * m.inv_t_wtg).0;
    let p_wtg = wtg.clamp(m.wtg_lo, m.wtg_hi);
    let p_pv = if m.pv_lags {
        let pv1 = V(x[PV1]);
        let pv2 = V(x[PV2]);
        dx[PV1] = ((p_pv_in - pv1) * m.inv_t_in).0;
        dx[PV2] = ((pv1 - pv2) * m.inv_t_ic).0;
        pv2
    } else {
        p_pv_in
    };
    let p_pv = p_pv.clamp(m.pv_lo, m.pv_hi);

    let uu = u * V(*inp.gate_in);
    let gate_out = V(*inp.gate_out);
    // Fuel cell: FC → inverter → interconnection device, then the limiter.
    let f1 = V(x[FC1]);
    let f2 = V(x[FC2]);
    let f3 = V(x[FC3]);
    dx[FC1] = ((uu * m.a_fc - f1) * m.inv_t_fc).0;
    dx[FC2] = ((f1 - f2) * m.inv_t_in).0;
    dx[FC3] = ((f2 - f3) * m.inv_t_ic).0;
    let y = |k: usize| V(inp.ymem[k]);
    let p_fc = limiter_v(f3, y(L_FC), &lims[L_FC], h, m.sat_first, stage0) * gate_out;
    // Diesel: governor with droop, turbine, limiter.
    let xg = V(x[GOV]);
    let xt = V(x[TUR]);
    dx[GOV] = ((uu * m.a_deg - df * m.droop_r - xg) * m.inv_t_g).0;
    dx[TUR] = ((xg - xt) * m.inv_t_t).0;
    let p_deg = limiter_v(xt, y(L_DEG), &lims[L_DEG], h, m.sat_first, stage0) * gate_out;
    // Storage, fed by −Δf.
    let fe = V(x[FE]);
    let be = V(x[BE]);
    dx[FE] = ((e * m.k_fess - fe) * m.inv_t_fess).0;
    dx[BE] = ((e * m.k_bess - be) * m.inv_t_bess).0;
    let p_fess = limiter_v(fe, y(L_FESS), &lims[L_FESS], h, m.sat_first, stage0);
    let p_bess = limiter_v(be, y(L_BESS), &lims[L_BESS], h, m.sat_first, stage0);
    // Swing: 2H·Δf' + D·Δf = ΔP.
    // Summed as a tree: the limited FC/DEG/storage powers come last in the stage's dependency
    // chain, so they are added last.
    let dp = ((p_wtg + p_pv) - p_l) + ((p_fess + p_bess) + (p_fc + p_deg));
    dx[DF] = ((dp - df * m.d) * m.inv_2h).0;

    if stage0 {
        aux.u = u.0;
        aux.dp = dp.0;
        aux.p_w_in = p_w_in.0;
        aux.p_wtg = p_wtg.0;
        aux.p_pv = p_pv.0;
        aux.p_l = p_l.0;
        aux.p_fc = p_fc.0;
        aux.p_deg = p_deg.0;
        aux.p_fess = p_fess.0;
        aux.p_bess = p_bess.0;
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
///
/// A lane that blows up has its outputs frozen at that step and is parked at the initial state
/// (so no NaN or inf flows through the remaining arithmetic); the run ends when every lane is
/// done. Everything per step is whole-vector arithmetic except the noise draws (every
/// `noise_hold`) and the rare blow-up bookkeeping.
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
    let mut ise = V::<L>::splat(0.0);
    let mut isu = V::<L>::splat(0.0);
    let mut max_df = V::<L>::splat(0.0);
    let mut u_prev = V::<L>::splat(0.0);
    let mut first_f = [V::<L>::splat(0.0); 2]; // trapezoid: Δf², Δu² at the window's left end
    let mut last_f = [V::<L>::splat(0.0); 2];
    let mut work = Ode3Work::<L, NMAX>::default();
    let mut aux = Aux::<L>::default();
    let mut c_wind = m.wind.cursor();
    let mut c_solar = m.solar.cursor();
    let mut c_load = m.load.cursor();

    for step in 0..=m.n_steps {
        let t = step as f64 * dt;

        // Blow-up detection on the accepted state x(t_n): Σ|x_i| is NaN or inf as soon as one
        // state is, and bounds every state's magnitude.
        let mut norm = V::<L>::splat(0.0);
        for i in 0..n {
            norm = norm + V(x[i]).abs();
        }
        let adf = V(x[DF]).abs();
        let mut bad = [false; L];
        let mut any_bad = false;
        for l in 0..L {
            bad[l] = !(norm.0[l] <= m.blowup_state && adf.0[l] <= m.blowup_hz);
            any_bad |= bad[l];
        }
        if any_bad {
            let mut any_alive = false;
            for l in 0..L {
                if alive[l] && bad[l] {
                    alive[l] = false;
                    let a = adf.0[l];
                    let md = max_df.0[l].max(if a.is_finite() { a } else { m.blowup_hz });
                    out[l] = Outputs {
                        j: m.penalty,
                        ise: ise.0[l] * dt,
                        isu: isu.0[l] * dt,
                        max_abs_df: md,
                        unstable: true,
                    };
                }
                if !alive[l] {
                    for i in 0..n {
                        x[i][l] = m.x0[i];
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

        work.first_stage(
            &x,
            &mut StageRhs {
                m,
                inp: &inp,
                aux: &mut aux,
            },
        );

        // Cost at the accepted point t_n (dead lanes accumulate harmlessly: their outputs are
        // already frozen).
        let u = V(aux.u);
        let du = if m.du_rate {
            if step == 0 {
                V::splat(0.0)
            } else {
                (u - u_prev) * (1.0 / dt)
            }
        } else {
            u
        };
        u_prev = u;
        let df = V(x[DF]);
        let f = [df * df, du * du];
        if step >= m.n_first {
            ise = ise + f[0];
            isu = isu + f[1];
            max_df = max_df.max_v(df.abs());
            last_f = f;
        } else if step + 1 == m.n_first {
            first_f = f;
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

        work.finish(
            &mut x,
            n,
            dt,
            &mut StageRhs {
                m,
                inp: &inp,
                aux: &mut aux,
            },
        );

        // Limiter memories at the new accepted point (h = dt).
        let raws = [FC3, TUR, FE, BE];
        for k in 0..4 {
            ymem[k] = limiter_memory_v(V(x[raws[k]]), V(ymem[k]), &m.limits[k], dt, m.sat_first).0;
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
        let (mut s_f, mut s_u) = (ise.0[l], isu.0[l]);
        if m.trapezoid {
            s_f += 0.5 * (first_f[0].0[l] - last_f[0].0[l]);
            s_u += 0.5 * (first_f[1].0[l] - last_f[1].0[l]);
        }
        let ise_v = s_f * dt;
        let isu_v = s_u * dt;
        let j = m.w * ise_v + (1.0 - m.w) / m.kn * isu_v;
        out[l] = Outputs {
            j: if j.is_finite() { j } else { m.penalty },
            ise: ise_v,
            isu: isu_v,
            max_abs_df: max_df.0[l],
            unstable: !j.is_finite(),
        };
    }
    out
}

/// Lane runner compiled for the baseline target and, on x86-64, for AVX2 (chosen at run time).
/// Both perform the same IEEE operations (no FMA contraction is ever emitted by rustc), so the
/// result does not depend on which one runs.
pub(crate) fn run<const L: usize, S: Sink>(
    m: &Model,
    seeds: &[u64; L],
    sink: &mut S,
) -> [Outputs; L] {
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
unsafe fn run_avx2<const L: usize, S: Sink>(
    m: &Model,
    seeds: &[u64; L],
    sink: &mut S,
) -> [Outputs; L] {
    run_lanes::<L, S>(m, seeds, sink)
}
