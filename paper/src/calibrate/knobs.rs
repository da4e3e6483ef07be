//! The reconstruction's uncertain choices (docs/microgrid-notes.md) as calibration knobs: each
//! with the microgrid config keys it sets, its range, the reconstruction's literal value, and
//! the sentence of the paper (or of the notes) that bounds it.
//!
//! A knob is either **structural** (a choice between readings of the text: an ordinal input
//! whose level 0 is the literal reconstruction) or **continuous** (a number the text does not
//! pin, searched between the bounds its documentation allows). Values the text prints without
//! a documented alternative reading are listed in [`FIXED`] and not searched: the calibration
//! may not move a number the paper states.
//!
//! Every knob sets existing config keys only (docs/microgrid.md), so a calibrated model is a
//! set of config values — [`config_map`] — and nothing else.

use krigopt::space::{Dimension, Kind, Scale, Space};
use serde_json::{Map, Value};

/// Which knob (typed, so the config mapping is a `match`, not string comparisons).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KnobId {
    FoIntegral,
    Du,
    LimiterOrder,
    Droop,
    PvLags,
    Initial,
    LoadG,
    RenewableCaps,
    StorageRate,
    NoiseHold,
    BaseLoad,
    DerivativeFilter,
    Participation,
}

/// The values a knob takes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Range {
    /// One of these readings; level 0 is the literal reconstruction.
    Levels(&'static [&'static str]),
    /// A number in `[lower, upper]`, searched on a log scale when `log`.
    Continuous { lower: f64, upper: f64, log: bool },
}

/// One knob of the calibration.
#[derive(Clone, Copy, Debug)]
pub struct Knob {
    pub id: KnobId,
    /// The calibration input's name (the column of `trials.csv`).
    pub name: &'static str,
    /// The microgrid config keys it sets.
    pub keys: &'static [&'static str],
    pub range: Range,
    /// The reconstruction's value (level index for a structural knob).
    pub literal: f64,
    /// The sentence that bounds it, quoted.
    pub quote: &'static str,
    /// Where the sentence is.
    pub source: &'static str,
    /// How the range follows from it (and where the text does not bound it, what does).
    pub bounded_by: &'static str,
}

impl Knob {
    /// The range as printed in the tables.
    pub fn range_text(&self) -> String {
        match self.range {
            Range::Levels(l) => l.join(" \\| "),
            Range::Continuous { lower, upper, log } => format!(
                "[{}, {}]{}",
                crate::fmt_sig(lower),
                crate::fmt_sig(upper),
                if log { " (log)" } else { "" }
            ),
        }
    }

    /// A knob value as printed (the level's name, or the number).
    pub fn value_text(&self, v: f64) -> String {
        match self.range {
            Range::Levels(l) => l
                .get(v.round().max(0.0) as usize)
                .map_or_else(|| format!("{v}?"), |s| s.to_string()),
            Range::Continuous { .. } => crate::fmt_sig(v),
        }
    }

    /// Whether `v` is a value the knob's documentation allows.
    pub fn admits(&self, v: f64) -> bool {
        match self.range {
            Range::Levels(l) => v.fract() == 0.0 && v >= 0.0 && (v as usize) < l.len(),
            Range::Continuous { lower, upper, .. } => v >= lower && v <= upper,
        }
    }

    /// The search dimension of this knob.
    fn dimension(&self) -> Dimension {
        match self.range {
            Range::Levels(l) => Dimension {
                name: self.name.to_string(),
                lower: 0.0,
                upper: (l.len() - 1) as f64,
                kind: Kind::Ordinal {
                    levels: (0..l.len()).map(|i| i as f64).collect(),
                },
                scale: Scale::Linear,
                fixed: None,
            },
            Range::Continuous { lower, upper, log } => Dimension {
                scale: if log { Scale::Log } else { Scale::Linear },
                ..Dimension::continuous(self.name, lower, upper)
            },
        }
    }
}

/// The knobs, in the order of the calibration's inputs.
pub const KNOBS: [Knob; 13] = [
    Knob {
        id: KnobId::FoIntegral,
        name: "fo_integral",
        keys: &["fo_integral"],
        range: Range::Levels(&["ora", "integer_times_ora"]),
        literal: 0.0,
        quote: "since the ORA can only approximate FO operators less than unity. For {λ, μ} > 1 the nominal FO part is rationalized using ORA and an additional integrator/differentiator is added within the controller structure in series with the higher order rational approximation",
        source: "§III.A",
        bounded_by: "the sentence adds an integrator only above order 1 (`ora`); FOMCON's oustapid adds one below 1 too (`integer_times_ora`, notes §E.2, §I.12)",
    },
    Knob {
        id: KnobId::Du,
        name: "du",
        keys: &["du"],
        range: Range::Levels(&["u", "rate"]),
        literal: 0.0,
        quote: "minimize the frequency deviation in the microgrid (Δf), as well as the incremental control signal (Δu) … Integral of squared Deviation of Control Output - ISDCO",
        source: "§II.D, eq. (9)",
        bounded_by: "Δu read as the controller output u or as its rate du/dt; the per-step increment is ruled out by the K_n scale (notes §F.2)",
    },
    Knob {
        id: KnobId::LimiterOrder,
        name: "limiter_order",
        keys: &["limiter_order"],
        range: Range::Levels(&["sat_rate", "rate_sat"]),
        literal: 0.0,
        quote: "An upper and lower saturation limit is imposed on each energy storage element along with rate constraint nonlinearity",
        source: "§II.B",
        bounded_by: "the order of the two nonlinearities is not stated: saturation then rate, or rate then saturation (notes §C, §I.6)",
    },
    Knob {
        id: KnobId::Droop,
        name: "droop",
        keys: &["droop"],
        range: Range::Levels(&["on_deg", "none"]),
        literal: 0.0,
        quote: "R = 3 Hz/pu",
        source: "§II.B (parameter list); R is perturbed in Table 4",
        bounded_by: "where R enters is not stated: the DEG governor's droop, or nowhere (notes §I.4)",
    },
    Knob {
        id: KnobId::PvLags,
        name: "pv_lags",
        keys: &["pv_lags"],
        range: Range::Levels(&["direct", "in_ic_lags"]),
        literal: 0.0,
        quote: "T_I/C = 0.004 s, T_IN = 0.04 s … the interconnection device, FC and inverter time constants (T_I/C, T_FC, T_IN) are found to be gradually most susceptible",
        source: "§II.B, §III.B",
        bounded_by: "no T_PV is listed; the PV output is direct or passes the inverter and I/C lags (notes §A.1 block 4, §I.1–2)",
    },
    Knob {
        id: KnobId::Initial,
        name: "initial",
        keys: &["initial"],
        range: Range::Levels(&["equilibrium", "zero"]),
        literal: 0.0,
        quote: "it is considered that the microgrid was operating at 1 pu load during 0<t<100 sec",
        source: "§III.A",
        bounded_by: "a steady operating point before the cost window (equilibrium start), or every state zero at t = 0 (notes §F.4)",
    },
    Knob {
        id: KnobId::LoadG,
        name: "load_g",
        keys: &["load_g"],
        range: Range::Levels(&["sum", "product"]),
        literal: 0.0,
        quote: "G(s) = (300/(300s+1)) + (1/(1800s+1))",
        source: "§II.C, eq. (8)",
        bounded_by: "printed as a sum; a product is the other reading (notes §I.11)",
    },
    Knob {
        id: KnobId::RenewableCaps,
        name: "renewable_caps",
        keys: &["wtg_min", "wtg_max", "pv_min", "pv_max"],
        range: Range::Levels(&["none", "rated"]),
        literal: 0.0,
        quote: "The electrical load specifications of [7] are incorporated in the present model in the form of output saturation in each of the power producing components. The rated wind and solar powers are considered as 100 kW (0.244 pu) and 30 kW (0.073 pu)",
        source: "§II.B",
        bounded_by: "the saturations listed are FESS, BESS, FC and DEG only (no WTG/PV clipping), or WTG in [0, 0.244] and PV in [0, 0.073] pu (notes §C, §I.7)",
    },
    Knob {
        id: KnobId::StorageRate,
        name: "storage_rate",
        keys: &["fess_rate", "bess_rate"],
        range: Range::Continuous {
            lower: 0.05,
            upper: 0.5,
            log: true,
        },
        literal: 0.05,
        quote: "|Ṗ_FESS| < 0.05, |Ṗ_BESS| < 0.05",
        source: "§II.B",
        bounded_by: "from the printed 0.05 pu/s to the one-digit-slip reading 0.5 pu/s the notes name (notes §I.20); the text itself allows only 0.05",
    },
    Knob {
        id: KnobId::NoiseHold,
        name: "noise_hold",
        keys: &["noise_hold"],
        range: Range::Continuous {
            lower: 0.01,
            upper: 0.1,
            log: true,
        },
        literal: 0.1,
        quote: "φ ~ U(−1,1) … numerically integrated with the 3rd order accurate Bogacki-Shampine formula with a fixed step-size of 0.01 sec",
        source: "§II.C, §III.C",
        bounded_by: "not stated; bounded by the notes: from the solver step 0.01 s (an inherited sample time) to 0.1 s, the random-number block's default (notes §I.8, [MEM])",
    },
    Knob {
        id: KnobId::BaseLoad,
        name: "base_load",
        keys: &["load_steps"],
        range: Range::Continuous {
            lower: 0.9,
            upper: 0.98,
            log: false,
        },
        literal: 0.9,
        quote: "Γ = (1/χ)[0.9 h(t) + …] + 0.02 h(t) … the microgrid was operating at 1 pu load during 0<t<100 sec",
        source: "eq. (8); §III.A",
        bounded_by: "the first step of S_L(t): 0.9 as printed in eq. (8) (total load 0.92 pu) up to 0.98 (total 1 pu, the §III.A sentence)",
    },
    Knob {
        id: KnobId::DerivativeFilter,
        name: "N_d",
        keys: &["N_d"],
        range: Range::Continuous {
            lower: 100.0,
            upper: 250.0,
            log: true,
        },
        literal: 100.0,
        quote: "For {λ, μ} = 1 the controller structure (2) reduces to the classical PID controller in parallel structure",
        source: "§II.B",
        bounded_by: "not stated; bounded by the notes' two realizations: Simulink's PID block, default filter N = 100 ([MEM], notes §E.2, §I.13), up to a backward difference (a Derivative block), whose bandwidth the filtered form can only approach within ode3's stability limit N_d < 2.51/dt = 251 (notes §F.3)",
    },
    Knob {
        id: KnobId::Participation,
        name: "participation",
        keys: &["a_fc", "a_deg"],
        range: Range::Continuous {
            lower: 0.5,
            upper: 1.0,
            log: false,
        },
        literal: 1.0,
        quote: "The FOPID controller gives the control signal to the fuel cell (FC) and the diesel energy generator (DEG)",
        source: "§II.B",
        bounded_by: "the same u to both with gain 1 each, down to 0.5 u each (participation factors summing to 1) (notes §I.3)",
    },
];

/// A value the text prints, listed beside the knobs and not searched.
#[derive(Clone, Copy, Debug)]
pub struct Fixed {
    /// The config keys (as in docs/microgrid.md).
    pub keys: &'static str,
    pub value: &'static str,
    pub quote: &'static str,
    pub source: &'static str,
}

/// What the calibration may not move: the text states it (and the notes give no other reading).
pub const FIXED: [Fixed; 8] = [
    Fixed {
        keys: "fc_rate, deg_rate",
        value: "1, 0.5 pu/s",
        quote: "|Ṗ_FC| < 1, |Ṗ_DEG| < 0.5",
        source: "§II.B",
    },
    Fixed {
        keys: "fc_min, fc_max, deg_min, deg_max, fess_min/max, bess_min/max",
        value: "0–0.48, 0–0.45, ±0.11, ±0.11 pu",
        quote: "|P_FESS| < 0.11, |P_BESS| < 0.11, 0 < P_FC < 0.48, 0 < P_DEG < 0.45",
        source: "§II.B",
    },
    Fixed {
        keys: "N_ora",
        value: "2 (5th order)",
        quote: "(2N+1) is the order of the analog filter … Here, 5th order ORA is adopted",
        source: "§II.B",
    },
    Fixed {
        keys: "omega_b, omega_h",
        value: "1e-2, 1e2 rad/s",
        quote: "within a chosen frequency band ω ∈ {10^-2, 10^2} rad/sec",
        source: "§II.B",
    },
    Fixed {
        keys: "eta_*, beta_*, tau_g*, k_gl1, wind/solar steps, load_chi_gain",
        value: "as printed",
        quote: "φ ~ U(−1,1), η = 0.8, β = 10, G(s) = 1/(10^4 s + 1) … Γ = 0.24 h(t) − 0.04 h(t−140)",
        source: "§II.C, eqs. (5)–(8)",
    },
    Fixed {
        keys: "D, two_h, R, T_fc, T_g, T_t, T_ic, T_in, T_wtg, T_fess, T_bess, K_*",
        value: "as printed",
        quote: "K_WTG = K_FESS = K_BESS = 1, D = 0.015 pu/Hz, 2H = 0.1667 pu s, …, R = 3 Hz/pu",
        source: "§II.B",
    },
    Fixed {
        keys: "dt, t_end, t_cost, w, Kn",
        value: "0.01 s, 220 s, 100 s, 0.7, 1e4",
        quote: "a fixed step-size of 0.01 sec … J = ∫_100^220 [w(Δf)² + ((1−w)/K_n)(Δu)²] dt … its value is taken as 0.7. K_n = 10^4",
        source: "§III.C, eq. (9)",
    },
    Fixed {
        keys: "switching",
        value: "off",
        quote: "Next, it is assumed that the FC and DEG does not supply any power if the grid frequency deviation is within a specified limit",
        source: "§III.C (a separate experiment after Tables 2–4)",
    },
];

/// The knob vector of the literal reconstruction (docs/microgrid.md's defaults).
pub fn literal() -> Vec<f64> {
    KNOBS.iter().map(|k| k.literal).collect()
}

/// The calibration's search space: one input per knob, with the knob's range.
pub fn space() -> Result<Space, String> {
    Space::new(KNOBS.iter().map(Knob::dimension).collect()).map_err(|e| e.to_string())
}

/// Config keys that some knob sets (a `--set` of one of them would be overwritten).
pub fn controlled_keys() -> Vec<&'static str> {
    KNOBS.iter().flat_map(|k| k.keys.iter().copied()).collect()
}

/// The microgrid config entries of a knob vector, over `base` (the user's `--set` keys). A
/// value outside its knob's documented range is an error naming the knob, so no evaluation
/// can leave the bounds (the optimizer's space has the same bounds; this guards every other
/// caller, e.g. a preset read back). `defaults` is the microgrid's default config
/// ([`crate::Microgrid::defaults`]), for the knob that changes part of a key (the base load,
/// the first entry of `load_steps`).
pub fn config_map(
    defaults: &Map<String, Value>,
    base: &Map<String, Value>,
    v: &[f64],
) -> Result<Map<String, Value>, String> {
    if v.len() != KNOBS.len() {
        return Err(format!(
            "a knob vector has {} values, expected {} ({})",
            v.len(),
            KNOBS.len(),
            KNOBS.map(|k| k.name).join(", ")
        ));
    }
    let mut m = base.clone();
    for (k, &x) in KNOBS.iter().zip(v) {
        if !k.admits(x) {
            return Err(format!(
                "knob `{}` = {x} is outside its documented range {}",
                k.name,
                k.range_text()
            ));
        }
        let level = x as usize;
        let mut set = |key: &str, val: Value| {
            m.insert(key.to_string(), val);
        };
        match k.id {
            KnobId::FoIntegral
            | KnobId::Du
            | KnobId::LimiterOrder
            | KnobId::Initial
            | KnobId::LoadG => {
                if let Range::Levels(l) = k.range {
                    set(k.keys[0], Value::from(l[level]));
                }
            }
            KnobId::Droop => set("droop", Value::from(level == 0)),
            KnobId::PvLags => set("pv_lags", Value::from(level == 1)),
            KnobId::RenewableCaps => {
                let (w, p) = match level {
                    0 => (Value::Null, Value::Null),
                    _ => (Value::from(0.244), Value::from(0.073)),
                };
                let zero = if level == 0 {
                    Value::Null
                } else {
                    Value::from(0.0)
                };
                set("wtg_min", zero.clone());
                set("wtg_max", w);
                set("pv_min", zero);
                set("pv_max", p);
            }
            KnobId::StorageRate => {
                set("fess_rate", Value::from(x));
                set("bess_rate", Value::from(x));
            }
            KnobId::NoiseHold => set("noise_hold", Value::from(x)),
            KnobId::BaseLoad => {
                let mut steps: Vec<[f64; 2]> = defaults
                    .get("load_steps")
                    .and_then(|v| serde_json::from_value(v.clone()).ok())
                    .ok_or(
                        "the microgrid's default config has no `load_steps` list of [t, P] pairs",
                    )?;
                if let Some(first) = steps.first_mut() {
                    first[1] = x;
                }
                set(
                    "load_steps",
                    serde_json::to_value(steps).unwrap_or(Value::Null),
                );
            }
            KnobId::DerivativeFilter => set("N_d", Value::from(x)),
            KnobId::Participation => {
                set("a_fc", Value::from(x));
                set("a_deg", Value::from(x));
            }
        }
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use krigopt_microgrid::Config;

    /// The library's defaults (the plugin's are the same: `microgrid::tests`).
    fn defaults() -> Map<String, Value> {
        match Config::default().to_json_value() {
            Value::Object(m) => m,
            _ => Map::new(),
        }
    }

    fn config(m: &Map<String, Value>, controller: &str) -> Result<Config, String> {
        let mut m = m.clone();
        m.insert("controller".into(), controller.into());
        Config::from_json_value(Value::Object(m)).map_err(|e| e.to_string())
    }

    /// The literal knob vector is the microgrid's default model: the calibration starts from
    /// docs/microgrid.md, not from a variant of it.
    #[test]
    fn the_literal_knobs_are_the_default_config() {
        let m = config_map(&defaults(), &Map::new(), &literal()).unwrap();
        for c in ["pid", "fopid"] {
            let want = Config {
                controller: config(&Map::new(), c).unwrap().controller,
                ..Config::default()
            };
            assert_eq!(config(&m, c).unwrap(), want, "{c}");
        }
    }

    /// Every knob's documented range is a range the microgrid's own validation accepts at both
    /// ends (and at every level), each end changes the model, and a value outside it is
    /// refused by the mapping.
    #[test]
    fn knob_ranges_are_valid_configs_and_nothing_leaves_them() {
        let base = literal();
        let default = Config::default();
        for (i, k) in KNOBS.iter().enumerate() {
            let ends: Vec<f64> = match k.range {
                Range::Levels(l) => (0..l.len()).map(|j| j as f64).collect(),
                Range::Continuous { lower, upper, .. } => vec![lower, upper],
            };
            assert!(k.admits(k.literal), "{}: literal outside its range", k.name);
            let mut changed = 0;
            for e in ends {
                let mut v = base.clone();
                v[i] = e;
                let m = config_map(&defaults(), &Map::new(), &v).unwrap();
                let cfg = config(&m, "fopid").unwrap_or_else(|e| panic!("{}: {e}", k.name));
                changed += usize::from(cfg != default);
                for key in k.keys {
                    assert!(m.contains_key(*key), "{} does not set {key}", k.name);
                }
            }
            assert!(
                changed >= 1,
                "{}: no end of its range changes the model",
                k.name
            );
            let outside = match k.range {
                Range::Levels(l) => vec![l.len() as f64, -1.0, 0.5],
                Range::Continuous { lower, upper, .. } => {
                    vec![lower - 1e-9 * lower.abs().max(1.0), upper * (1.0 + 1e-9)]
                }
            };
            for o in outside {
                let mut v = base.clone();
                v[i] = o;
                let err = config_map(&defaults(), &Map::new(), &v).unwrap_err();
                assert!(err.contains(k.name), "{err}");
            }
        }
    }

    /// The search space has exactly the knobs' ranges, so the optimizer cannot propose a value
    /// the documentation does not allow.
    #[test]
    fn the_search_space_is_the_knob_table() {
        let s = space().unwrap();
        assert_eq!(s.dim(), KNOBS.len());
        for (d, k) in s.dims().iter().zip(KNOBS.iter()) {
            assert_eq!(d.name, k.name);
            match k.range {
                Range::Levels(l) => {
                    assert_eq!((d.lower, d.upper), (0.0, (l.len() - 1) as f64));
                    assert!(matches!(d.kind, Kind::Ordinal { .. }));
                }
                Range::Continuous { lower, upper, log } => {
                    assert_eq!((d.lower, d.upper), (lower, upper));
                    assert_eq!(d.scale == Scale::Log, log);
                }
            }
        }
        // Every point of the unit cube maps inside the documented ranges.
        for i in 0..=20 {
            let u = vec![i as f64 / 20.0; s.dim()];
            let x = s.from_unit(&u);
            assert!(config_map(&defaults(), &Map::new(), &x).is_ok(), "{x:?}");
        }
    }

    #[test]
    fn fixed_values_are_the_defaults() {
        let d = Config::default();
        assert_eq!((d.fc_rate, d.deg_rate), (1.0, 0.5));
        assert_eq!((d.n_ora, d.omega_b, d.omega_h), (2, 1e-2, 1e2));
        assert_eq!(
            (d.dt, d.t_end, d.t_cost, d.w, d.kn),
            (0.01, 220.0, 100.0, 0.7, 1e4)
        );
        // No fixed key is also a knob's.
        let knob_keys = controlled_keys();
        for f in FIXED {
            for key in f.keys.split(", ") {
                assert!(!knob_keys.contains(&key), "{key} is fixed and a knob");
            }
        }
    }
}
