//! [`Model`]: everything one evaluation needs, precomputed from the config and x.

use super::limiter::Limit;
use super::slots::*;
use crate::config::{Config, Du, Initial, LimiterOrder, LoadG, Quadrature, SwitchGate, Switching};
use crate::controller::Controller;
use crate::schedule::Schedule;
use crate::Error;

/// Everything one evaluation needs, precomputed from the config and x.
#[derive(Clone, Debug)]
pub struct Model {
    pub ctrl: Controller,
    /// First controller slot (13, or 15 with the PV lags).
    pub(super) c0: usize,
    pub(super) n_states: usize,
    // plant
    pub(super) inv_t_wtg: f64,
    pub(super) k_wtg: f64,
    pub(super) inv_t_fc: f64,
    pub(super) inv_t_in: f64,
    pub(super) inv_t_ic: f64,
    pub(super) inv_t_g: f64,
    pub(super) inv_t_t: f64,
    pub(super) inv_t_fess: f64,
    pub(super) inv_t_bess: f64,
    pub(super) k_fess: f64,
    pub(super) k_bess: f64,
    pub(super) droop_r: f64,
    pub(super) d: f64,
    pub(super) inv_2h: f64,
    pub(super) a_fc: f64,
    pub(super) a_deg: f64,
    pub(super) pv_lags: bool,
    pub(super) wtg_lo: f64,
    pub(super) wtg_hi: f64,
    pub(super) pv_lo: f64,
    pub(super) pv_hi: f64,
    pub(super) limits: [Limit; 4],
    pub(super) sat_first: bool,
    // disturbances
    pub(super) noise: bool,
    pub(super) noise_hold: f64,
    pub(super) kw: f64,
    pub(super) ks: f64,
    pub(super) kl: f64,
    pub(super) inv_tau_gw: f64,
    pub(super) inv_tau_gs: f64,
    pub(super) k_gl1: f64,
    pub(super) inv_tau_gl1: f64,
    pub(super) inv_tau_gl2: f64,
    pub(super) load_prod: f64,
    pub(super) load_sum: f64,
    pub(super) load_chi_gain: f64,
    pub(super) wind: Schedule,
    pub(super) solar: Schedule,
    pub(super) load: Schedule,
    // simulation
    pub(super) dt: f64,
    pub(super) tol: f64,
    pub(super) n_steps: usize,
    pub(super) n_first: usize,
    pub(super) w: f64,
    pub(super) kn: f64,
    pub(super) du_rate: bool,
    pub(super) trapezoid: bool,
    pub(super) blowup_hz: f64,
    pub(super) blowup_state: f64,
    pub(super) penalty: f64,
    pub(super) switching: Switching,
    pub(super) switch_threshold: f64,
    pub(super) min_on_steps: usize,
    pub(super) gate_u: bool,
    pub(super) x0: [f64; NMAX],
    pub(super) y0: [f64; 4],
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
}
