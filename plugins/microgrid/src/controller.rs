//! The (FO)PID controller u = Kp·e + Ki·I_λ{e} + Kd·D_μ{e} as two cascades of first-order
//! sections (docs/microgrid.md, "Controller"; docs/microgrid-notes.md §E).
//!
//! Each order in [0, 2] is split into an integer part and a fractional remainder (the paper:
//! "ORA only for orders < 1; for > 1 add an integrator/differentiator in series"; FOMCON's
//! `oustapp` does the same). Chain order: integral branch = integrator(s) → ORA, derivative
//! branch = ORA → differentiator(s); for linear blocks the order does not change the transfer
//! function, it only fixes which states carry which signal.

use crate::config::{Config, ControllerKind, FoIntegral, MAX_N_ORA};
use crate::ora::{Oustaloup, Section};
use crate::Error;

/// Most sections in one branch: two integer-order blocks plus one ORA of 2·MAX_N_ORA+1 factors.
pub const MAX_BRANCH: usize = 2 * MAX_N_ORA as usize + 1 + 2;

/// One branch: input gain, then sections in series.
#[derive(Clone, Copy, Debug)]
pub struct Branch {
    /// Gain applied at the chain input (K_i or K_d times the ORA gain ω_h^α).
    pub gain: f64,
    pub len: usize,
    pub sections: [Section; MAX_BRANCH],
}

impl Branch {
    fn empty() -> Self {
        Branch {
            gain: 0.0,
            len: 0,
            sections: [Section::integrator(); MAX_BRANCH],
        }
    }

    fn push(&mut self, s: Section) {
        self.sections[self.len] = s;
        self.len += 1;
    }

    pub fn sections(&self) -> &[Section] {
        &self.sections[..self.len]
    }

    /// Whether the branch contains a pure integrator.
    pub fn has_integrator(&self) -> bool {
        self.sections().iter().any(Section::is_integrator)
    }

    /// DC gain of gain·∏sections (only without integrators).
    pub fn dc_gain(&self) -> f64 {
        self.sections()
            .iter()
            .fold(self.gain, |g, s| g * s.dc_gain())
    }
}

/// The controller: a direct gain plus the integral and derivative branches.
#[derive(Clone, Copy, Debug)]
pub struct Controller {
    /// Kp plus the branches that degenerate to gains (λ = 0: Ki, μ = 0: Kd).
    pub direct: f64,
    pub integral: Branch,
    pub derivative: Branch,
}

/// Integer part and fractional remainder of an order, snapping to integers within `tol`.
pub fn split_order(alpha: f64, tol: f64) -> (u32, f64) {
    let n = alpha.floor();
    let mut f = alpha - n;
    let mut n = n as u32;
    if f < tol {
        f = 0.0;
    } else if 1.0 - f < tol {
        n += 1;
        f = 0.0;
    }
    (n, f)
}

impl Controller {
    /// Builds the controller for inputs `x` (3 for PID, 5 for FOPID).
    pub fn new(cfg: &Config, x: &[f64]) -> Result<Self, Error> {
        let n_in = cfg.n_inputs();
        if x.len() != n_in {
            return Err(Error::Input(format!(
                "expected {n_in} inputs ({}), got {}",
                cfg.input_names().join(", "),
                x.len()
            )));
        }
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(Error::Input(format!(
                "input {} ({}) is not finite",
                i,
                cfg.input_names()[i]
            )));
        }
        let (kp, ki, kd) = (x[0], x[1], x[2]);
        let (lambda, mu) = match cfg.controller {
            ControllerKind::Pid => (1.0, 1.0),
            ControllerKind::Fopid => (x[3], x[4]),
        };
        for (name, v) in [("lambda", lambda), ("mu", mu)] {
            if !(0.0..=2.0).contains(&v) {
                return Err(Error::Input(format!(
                    "order {name} = {v} is outside the supported range [0, 2]"
                )));
            }
        }
        let ora = |alpha: f64| Oustaloup::new(alpha, cfg.n_ora, cfg.omega_b, cfg.omega_h);
        let mut direct = kp;

        // Integral branch Ki/s^λ.
        let mut integral = Branch::empty();
        let (n_i, f_i) = split_order(lambda, cfg.order_tol);
        if ki != 0.0 {
            if f_i == 0.0 {
                if n_i == 0 {
                    direct += ki;
                } else {
                    integral.gain = ki;
                    for _ in 0..n_i {
                        integral.push(Section::integrator());
                    }
                }
            } else {
                // Number of integrators and the ORA exponent of the remainder.
                let (ints, alpha) = match cfg.fo_integral {
                    // Ki·(1/s)^n·ORA(−f)
                    FoIntegral::Ora => (n_i, -f_i),
                    // Ki·(1/s)^(n+1)·ORA(1−f) (FOMCON: s^(⌈λ⌉−λ)/s^⌈λ⌉)
                    FoIntegral::IntegerTimesOra => (n_i + 1, 1.0 - f_i),
                };
                let o = ora(alpha);
                integral.gain = ki * o.gain;
                for _ in 0..ints {
                    integral.push(Section::integrator());
                }
                for s in o.sections() {
                    integral.push(s);
                }
            }
        }

        // Derivative branch Kd·s^μ.
        let mut derivative = Branch::empty();
        let (n_d, f_d) = split_order(mu, cfg.order_tol);
        if kd != 0.0 {
            if f_d == 0.0 && n_d == 0 {
                direct += kd;
            } else {
                derivative.gain = kd;
                if f_d != 0.0 {
                    let o = ora(f_d);
                    derivative.gain *= o.gain;
                    for s in o.sections() {
                        derivative.push(s);
                    }
                }
                for _ in 0..n_d {
                    derivative.push(Section::filtered_derivative(cfg.n_d));
                }
            }
        }
        Ok(Controller {
            direct,
            integral,
            derivative,
        })
    }

    /// Number of controller states.
    pub fn n_states(&self) -> usize {
        self.integral.len + self.derivative.len
    }

    /// The controller's transfer function C(jω) (for diagnostics and tests).
    pub fn response(&self, omega: f64) -> crate::ora::Complex {
        use crate::ora::Complex;
        let s = Complex::new(0.0, omega);
        let branch = |b: &Branch| {
            if b.len == 0 {
                return Complex::new(0.0, 0.0);
            }
            b.sections()
                .iter()
                .fold(Complex::new(b.gain, 0.0), |h, sec| h * sec.response(s))
        };
        Complex::new(self.direct, 0.0) + branch(&self.integral) + branch(&self.derivative)
    }
}
