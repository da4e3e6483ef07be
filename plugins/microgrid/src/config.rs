//! The configuration of the microgrid model: every parameter of docs/microgrid.md, and every uncertain
//! choice of the reconstruction (docs/microgrid-notes.md §I), is a key.
//!
//! Keys are spelled exactly as in docs/microgrid.md (`D`, `two_h`, `T_fc`, `Kn`, `N_ora`, ...). The
//! defaults are the normative ones. [`Config::from_json_str`] rejects an unknown key with a message
//! that names it and lists the known keys (docs/plugin-abi.md), then [`Config::validate`] checks ranges.

use serde::{Deserialize, Serialize};

use crate::Error;

/// PID (3 inputs: Kp, Ki, Kd; λ = μ = 1) or FOPID (5 inputs: Kp, Ki, Kd, λ, μ).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ControllerKind {
    /// Classical PID: Kp + Ki/s + Kd·s·N_d/(s+N_d).
    Pid,
    /// Fractional-order PID: Kp + Ki/s^λ + Kd·s^μ with Oustaloup approximations.
    Fopid,
}

/// How a fractional integral Ki/s^λ with non-integer λ is realised.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FoIntegral {
    /// The paper's wording (default): ORA for the fractional part of the order only, a true
    /// integrator added only above order 1. For 0 < λ < 1 this is Ki·ORA(−λ), which has a finite
    /// DC gain Ki·ω_b^(−λ) and therefore leaves a small steady-state Δf.
    Ora,
    /// FOMCON's `oustapid` convention: Ki·s^(⌈λ⌉−λ)/s^⌈λ⌉, i.e. ⌈λ⌉ true integrators times
    /// ORA(⌈λ⌉−λ). For 0 < λ < 1: Ki·(1/s)·ORA(1−λ).
    IntegerTimesOra,
}

/// Initial state of the simulation (docs/microgrid-notes.md §F.4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Initial {
    /// Noise-free linear steady state for the t = 0⁺ inputs; limiter memories at the steady
    /// powers (clamped to their bounds).
    Equilibrium,
    /// Every state zero (the paper-literal reading).
    Zero,
}

/// What Δu in the cost J is (docs/microgrid-notes.md §F.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Du {
    /// Δu is the controller output u.
    U,
    /// Δu is du/dt by a backward difference over one step.
    Rate,
}

/// The on/off switching logic of §III.C (docs/microgrid-notes.md §G).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Switching {
    /// FC and DEG always connected.
    Off,
    /// OFF→ON when |Δf| ≥ threshold, ON→OFF when |Δf| < threshold (chatters).
    Naive,
    /// As naive, but ON→OFF only after `min_on` seconds ON.
    MinOn,
}

/// Where the switching gate acts (docs/microgrid-notes.md §G).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SwitchGate {
    /// Multiplies P_FC and P_DEG after their limiters (a disconnection; default).
    Outputs,
    /// Multiplies the control signal u fed to FC and DEG (the rate limiters bleed power off).
    U,
}

/// Order of the two nonlinearities on a unit's output (docs/microgrid-notes.md §C).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LimiterOrder {
    /// Saturation, then rate limit, memory = the saturated output (no windup; default).
    SatRate,
    /// Rate limit, then saturation; the rate limiter's memory may sit outside the bounds.
    RateSat,
}

/// The load filter G(s) of eq. (8): as printed (a sum) or read as a product.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LoadG {
    /// G = k1/(τ1 s + 1) + 1/(τ2 s + 1) (as printed; default).
    Sum,
    /// G = k1/(τ1 s + 1) · 1/(τ2 s + 1).
    Product,
}

/// Quadrature of the cost integral over the accepted steps.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Quadrature {
    /// Rectangle rule over the steps in (t_cost, t_end] (default).
    Rectangle,
    /// Trapezoid rule over the grid points from the last one ≤ t_cost to t_end.
    Trapezoid,
}

/// The full model configuration. Field names (after `rename`) are the config keys.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    // ---- controller -------------------------------------------------------------------------
    /// `"pid"` (3 inputs) or `"fopid"` (5 inputs).
    pub controller: ControllerKind,
    /// Convention for 0 < λ < 1 (and 1 < λ < 2).
    pub fo_integral: FoIntegral,
    /// Oustaloup N: the filter has 2N+1 zeros and poles (paper: 2, a 5th-order filter).
    #[serde(rename = "N_ora")]
    pub n_ora: u32,
    /// Lower edge of the Oustaloup band, rad/s.
    pub omega_b: f64,
    /// Upper edge of the Oustaloup band, rad/s.
    pub omega_h: f64,
    /// Filter coefficient of the integer-order differentiator s·N_d/(s+N_d), rad/s.
    #[serde(rename = "N_d")]
    pub n_d: f64,
    /// An order within this distance of an integer is that integer.
    pub order_tol: f64,
    /// Bounds of Kp, Ki, Kd reported in the problem description.
    pub gain_bounds: [f64; 2],
    /// Bounds of λ, μ reported in the problem description (must lie within [0, 2]).
    pub order_bounds: [f64; 2],

    // ---- plant ------------------------------------------------------------------------------
    /// Damping, pu/Hz.
    #[serde(rename = "D")]
    pub d: f64,
    /// Inertia 2H, pu·s.
    pub two_h: f64,
    /// Droop of the diesel governor, Hz/pu.
    #[serde(rename = "R")]
    pub r: f64,
    /// Whether the droop −Δf/R feeds the DEG governor.
    pub droop: bool,
    #[serde(rename = "T_fc")]
    pub t_fc: f64,
    #[serde(rename = "T_in")]
    pub t_in: f64,
    #[serde(rename = "T_ic")]
    pub t_ic: f64,
    #[serde(rename = "T_g")]
    pub t_g: f64,
    #[serde(rename = "T_t")]
    pub t_t: f64,
    #[serde(rename = "T_wtg")]
    pub t_wtg: f64,
    #[serde(rename = "T_fess")]
    pub t_fess: f64,
    #[serde(rename = "T_bess")]
    pub t_bess: f64,
    #[serde(rename = "K_wtg")]
    pub k_wtg: f64,
    #[serde(rename = "K_fess")]
    pub k_fess: f64,
    #[serde(rename = "K_bess")]
    pub k_bess: f64,
    /// Gain of u into the FC chain (participation factor).
    pub a_fc: f64,
    /// Gain of u into the DEG governor (participation factor).
    pub a_deg: f64,
    /// Route the PV power through the inverter and I/C lags 1/((1+sT_in)(1+sT_ic)).
    pub pv_lags: bool,

    // ---- limiters ---------------------------------------------------------------------------
    pub fc_min: f64,
    pub fc_max: f64,
    /// |dP_FC/dt| bound, pu/s.
    pub fc_rate: f64,
    pub deg_min: f64,
    pub deg_max: f64,
    pub deg_rate: f64,
    pub fess_min: f64,
    pub fess_max: f64,
    pub fess_rate: f64,
    pub bess_min: f64,
    pub bess_max: f64,
    pub bess_rate: f64,
    pub limiter_order: LimiterOrder,
    /// Optional clipping of the WTG output (null = none).
    pub wtg_min: Option<f64>,
    pub wtg_max: Option<f64>,
    /// Optional clipping of the PV output (null = none).
    pub pv_min: Option<f64>,
    pub pv_max: Option<f64>,

    // ---- disturbances (eqs. 5–8) ------------------------------------------------------------
    /// `false` sets φ ≡ 0 (deterministic model) for analytic checks.
    pub noise: bool,
    /// Zero-order hold of each noise draw, s.
    pub noise_hold: f64,
    pub eta_w: f64,
    pub beta_w: f64,
    pub eta_s: f64,
    pub beta_s: f64,
    pub eta_l: f64,
    pub beta_l: f64,
    /// Time constant of G_w(s) = 1/(τ s + 1), s.
    pub tau_gw: f64,
    /// Time constant of G_s(s) = 1/(τ s + 1), s.
    pub tau_gs: f64,
    /// Gain k1 of the load filter's first term k1/(τ1 s + 1).
    pub k_gl1: f64,
    pub tau_gl1: f64,
    pub tau_gl2: f64,
    pub load_g: LoadG,
    /// The load's stochastic part: P_L = S_L(t) + load_chi_gain·χ_l.
    pub load_chi_gain: f64,
    /// Γ_w(t) as a list of steps `[time, amplitude]` (h(t − time) is right-continuous).
    pub wind_steps: Vec<[f64; 2]>,
    /// Γ_s(t) as steps.
    pub solar_steps: Vec<[f64; 2]>,
    /// S_L(t) as steps.
    pub load_steps: Vec<[f64; 2]>,

    // ---- simulation and cost ----------------------------------------------------------------
    pub initial: Initial,
    /// Fixed step of the Bogacki–Shampine integrator, s.
    pub dt: f64,
    pub t_end: f64,
    /// Start of the cost window (t_cost, t_end].
    pub t_cost: f64,
    pub w: f64,
    #[serde(rename = "Kn")]
    pub kn: f64,
    pub du: Du,
    pub quadrature: Quadrature,
    /// |Δf| above this (Hz) stops the run as unstable.
    pub blowup_hz: f64,
    /// The run stops as unstable when Σ|state| exceeds this (or is NaN/inf, which is the
    /// "a state is non-finite" rule of docs/microgrid.md). Not in docs/microgrid.md: it catches a
    /// diverging I/C mode hidden behind the FC limiter, which may grow for the whole run
    /// without overflowing (growth ×1.02 per step at T_I/C × 0.99). Physical states are O(1),
    /// ORA section states of order v/p (estimated ≲ 1e4 within the input bounds); 1e8 leaves
    /// a wide margin and still stops the T_I/C × 0.99 run within about 30 s.
    pub blowup_state: f64,
    /// J reported for an unstable run.
    pub unstable_penalty: f64,

    // ---- switching --------------------------------------------------------------------------
    pub switching: Switching,
    /// |Δf| threshold of the switching logic, Hz.
    pub switch_threshold: f64,
    /// Minimum ON time of `switching = "min_on"`, s.
    pub min_on: f64,
    pub switch_gate: SwitchGate,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            controller: ControllerKind::Fopid,
            fo_integral: FoIntegral::Ora,
            n_ora: 2,
            omega_b: 1e-2,
            omega_h: 1e2,
            n_d: 100.0,
            order_tol: 1e-9,
            gain_bounds: [0.0, 5.0],
            order_bounds: [0.0, 2.0],
            d: 0.015,
            two_h: 0.1667,
            r: 3.0,
            droop: true,
            t_fc: 0.26,
            t_in: 0.04,
            t_ic: 0.004,
            t_g: 0.08,
            t_t: 0.4,
            t_wtg: 1.5,
            t_fess: 0.1,
            t_bess: 0.1,
            k_wtg: 1.0,
            k_fess: 1.0,
            k_bess: 1.0,
            a_fc: 1.0,
            a_deg: 1.0,
            pv_lags: false,
            fc_min: 0.0,
            fc_max: 0.48,
            fc_rate: 1.0,
            deg_min: 0.0,
            deg_max: 0.45,
            deg_rate: 0.5,
            fess_min: -0.11,
            fess_max: 0.11,
            fess_rate: 0.05,
            bess_min: -0.11,
            bess_max: 0.11,
            bess_rate: 0.05,
            limiter_order: LimiterOrder::SatRate,
            wtg_min: None,
            wtg_max: None,
            pv_min: None,
            pv_max: None,
            noise: true,
            noise_hold: 0.1,
            eta_w: 0.8,
            beta_w: 10.0,
            eta_s: 0.1,
            beta_s: 10.0,
            eta_l: 0.9,
            beta_l: 10.0,
            tau_gw: 1e4,
            tau_gs: 1e4,
            k_gl1: 300.0,
            tau_gl1: 300.0,
            tau_gl2: 1800.0,
            load_g: LoadG::Sum,
            load_chi_gain: 0.02,
            wind_steps: vec![[0.0, 0.24], [140.0, -0.04]],
            solar_steps: vec![[0.0, 0.05], [180.0, 0.02]],
            load_steps: vec![
                [0.0, 0.9],
                [110.0, 0.03],
                [130.0, 0.03],
                [150.0, 0.03],
                [170.0, -0.15],
                [190.0, 0.1],
            ],
            initial: Initial::Equilibrium,
            dt: 0.01,
            t_end: 220.0,
            t_cost: 100.0,
            w: 0.7,
            kn: 1e4,
            du: Du::U,
            quadrature: Quadrature::Rectangle,
            blowup_hz: 50.0,
            blowup_state: 1e8,
            unstable_penalty: 1e3,
            switching: Switching::Off,
            switch_threshold: 0.05,
            min_on: 10.0,
            switch_gate: SwitchGate::Outputs,
        }
    }
}

/// Largest supported Oustaloup N (2N+1 = 11 sections per operator); fixes the state array size.
pub const MAX_N_ORA: u32 = 5;

impl Config {
    /// The config keys, in declaration order (taken from the serialized defaults, so the list
    /// cannot drift from the struct).
    pub fn known_keys() -> Vec<String> {
        match serde_json::to_value(Config::default()) {
            Ok(serde_json::Value::Object(m)) => m.keys().cloned().collect(),
            _ => Vec::new(),
        }
    }

    /// Parses a JSON object; `""`, whitespace or `"{}"` give the defaults. Unknown keys are an
    /// error naming the key and listing the known ones; the result is validated.
    pub fn from_json_str(text: &str) -> Result<Config, Error> {
        if text.trim().is_empty() {
            return Ok(Config::default());
        }
        let value: serde_json::Value = serde_json::from_str(text)
            .map_err(|e| Error::Config(format!("config is not valid JSON: {e}")))?;
        Config::from_json_value(value)
    }

    /// As [`Config::from_json_str`], from a parsed JSON value (must be an object).
    pub fn from_json_value(value: serde_json::Value) -> Result<Config, Error> {
        let serde_json::Value::Object(map) = &value else {
            return Err(Error::Config("config must be a JSON object".into()));
        };
        let known = Config::known_keys();
        let known: Vec<&str> = known.iter().map(String::as_str).collect();
        krigopt_plugin::config::reject_unknown(map, &known).map_err(Error::Config)?;
        let cfg: Config = serde_json::from_value(value.clone()).map_err(|e| {
            // serde_json does not say which key failed: find it by parsing the keys one at a
            // time (every key has a default, so a one-key object fails only on its own value).
            let culprit = map.iter().find_map(|(key, v)| {
                let one =
                    serde_json::Value::Object([(key.clone(), v.clone())].into_iter().collect());
                serde_json::from_value::<Config>(one)
                    .err()
                    .map(|e| format!("config key `{key}` = {v}: {e}"))
            });
            Error::Config(culprit.unwrap_or_else(|| format!("bad config value: {e}")))
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The effective configuration as JSON (every key, defaults filled in).
    pub fn to_json_value(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }

    /// Number of inputs x: 3 for PID, 5 for FOPID.
    pub fn n_inputs(&self) -> usize {
        match self.controller {
            ControllerKind::Pid => 3,
            ControllerKind::Fopid => 5,
        }
    }

    /// Names of the inputs, in order.
    pub fn input_names(&self) -> &'static [&'static str] {
        match self.controller {
            ControllerKind::Pid => &["Kp", "Ki", "Kd"],
            ControllerKind::Fopid => &["Kp", "Ki", "Kd", "lambda", "mu"],
        }
    }

    /// Checks that every value is in its meaningful range.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |key: &str, why: &str| Err(Error::Config(format!("config key `{key}`: {why}")));
        let positive = [
            ("omega_b", self.omega_b),
            ("omega_h", self.omega_h),
            ("N_d", self.n_d),
            ("two_h", self.two_h),
            ("R", self.r),
            ("T_fc", self.t_fc),
            ("T_in", self.t_in),
            ("T_ic", self.t_ic),
            ("T_g", self.t_g),
            ("T_t", self.t_t),
            ("T_wtg", self.t_wtg),
            ("T_fess", self.t_fess),
            ("T_bess", self.t_bess),
            ("noise_hold", self.noise_hold),
            ("beta_w", self.beta_w),
            ("beta_s", self.beta_s),
            ("beta_l", self.beta_l),
            ("tau_gw", self.tau_gw),
            ("tau_gs", self.tau_gs),
            ("tau_gl1", self.tau_gl1),
            ("tau_gl2", self.tau_gl2),
            ("dt", self.dt),
            ("t_end", self.t_end),
            ("Kn", self.kn),
            ("blowup_hz", self.blowup_hz),
            ("blowup_state", self.blowup_state),
        ];
        for (k, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(k, "must be finite and > 0");
            }
        }
        let finite = [
            ("order_tol", self.order_tol),
            ("D", self.d),
            ("K_wtg", self.k_wtg),
            ("K_fess", self.k_fess),
            ("K_bess", self.k_bess),
            ("a_fc", self.a_fc),
            ("a_deg", self.a_deg),
            ("eta_w", self.eta_w),
            ("eta_s", self.eta_s),
            ("eta_l", self.eta_l),
            ("k_gl1", self.k_gl1),
            ("load_chi_gain", self.load_chi_gain),
            ("t_cost", self.t_cost),
            ("w", self.w),
            ("unstable_penalty", self.unstable_penalty),
            ("switch_threshold", self.switch_threshold),
            ("min_on", self.min_on),
        ];
        for (k, v) in finite {
            if !v.is_finite() {
                return bad(k, "must be finite");
            }
        }
        if self.n_ora > MAX_N_ORA {
            return bad("N_ora", &format!("at most {MAX_N_ORA} is supported"));
        }
        if self.omega_b >= self.omega_h {
            return bad("omega_b", "must be below omega_h");
        }
        if !(0.0..0.5).contains(&self.order_tol) {
            return bad("order_tol", "must be in [0, 0.5)");
        }
        if !(0.0..self.t_end).contains(&self.t_cost) {
            return bad("t_cost", "must be in [0, t_end)");
        }
        if self.t_end / self.dt > 1e8 {
            return bad("dt", "more than 1e8 steps");
        }
        let limits = [
            ("fc", self.fc_min, self.fc_max, self.fc_rate),
            ("deg", self.deg_min, self.deg_max, self.deg_rate),
            ("fess", self.fess_min, self.fess_max, self.fess_rate),
            ("bess", self.bess_min, self.bess_max, self.bess_rate),
        ];
        for (k, lo, hi, rate) in limits {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return bad(
                    &format!("{k}_min"),
                    &format!("need finite {k}_min <= {k}_max"),
                );
            }
            if !(rate.is_finite() && rate >= 0.0) {
                return bad(&format!("{k}_rate"), "must be finite and >= 0");
            }
        }
        for (k, v) in [
            ("wtg_min", self.wtg_min),
            ("wtg_max", self.wtg_max),
            ("pv_min", self.pv_min),
            ("pv_max", self.pv_max),
        ] {
            if let Some(v) = v {
                if !v.is_finite() {
                    return bad(k, "must be finite or null");
                }
            }
        }
        if let (Some(lo), Some(hi)) = (self.wtg_min, self.wtg_max) {
            if lo > hi {
                return bad("wtg_min", "must be <= wtg_max");
            }
        }
        if let (Some(lo), Some(hi)) = (self.pv_min, self.pv_max) {
            if lo > hi {
                return bad("pv_min", "must be <= pv_max");
            }
        }
        for (k, steps) in [
            ("wind_steps", &self.wind_steps),
            ("solar_steps", &self.solar_steps),
            ("load_steps", &self.load_steps),
        ] {
            if steps
                .iter()
                .any(|s| !(s[0].is_finite() && s[1].is_finite()))
            {
                return bad(k, "times and amplitudes must be finite");
            }
        }
        let [glo, ghi] = self.gain_bounds;
        if !(glo.is_finite() && ghi.is_finite() && glo < ghi) {
            return bad("gain_bounds", "need finite lower < upper");
        }
        let [olo, ohi] = self.order_bounds;
        if !(olo.is_finite() && ohi.is_finite() && olo < ohi && olo >= 0.0 && ohi <= 2.0) {
            return bad("order_bounds", "need 0 <= lower < upper <= 2");
        }
        Ok(())
    }

    /// The problem description JSON of docs/plugin-abi.md: inputs with names and bounds, outputs,
    /// `stochastic`, `run_defaults` (the paper's protocol: 150 evaluations, 50 initial, 10
    /// realizations each), the effective config and (ABI 1.1) the traces of
    /// [`crate::TRACE_COLUMNS`].
    pub fn describe(&self) -> serde_json::Value {
        let inputs: Vec<serde_json::Value> = self
            .input_names()
            .iter()
            .map(|&name| {
                let [lo, hi] = if name == "lambda" || name == "mu" {
                    self.order_bounds
                } else {
                    self.gain_bounds
                };
                serde_json::json!({"name": name, "lower": lo, "upper": hi})
            })
            .collect();
        let outputs: Vec<serde_json::Value> = crate::OUTPUT_NAMES
            .iter()
            .map(|n| serde_json::json!({ "name": n }))
            .collect();
        let traces: Vec<serde_json::Value> = crate::TRACE_COLUMNS
            .iter()
            .map(|(name, unit)| match unit {
                Some(u) => serde_json::json!({"name": name, "unit": u}),
                None => serde_json::json!({ "name": name }),
            })
            .collect();
        serde_json::json!({
            "inputs": inputs,
            "outputs": outputs,
            "stochastic": self.noise,
            "run_defaults": {"budget": 150, "initial": 50, "repeats": 10},
            "config": self.to_json_value(),
            "traces": traces,
        })
    }
}
