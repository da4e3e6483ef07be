//! The equilibrium start (`initial = "equilibrium"`): the noise-free linear steady state for the
//! t = 0⁺ inputs, in closed form.

use super::model::Model;
use super::slots::*;
use crate::Error;

impl Model {
    /// The noise-free linear steady state for the t = 0⁺ inputs (docs/microgrid-notes.md §F.4),
    /// solved in closed form: every lag sits at its DC gain times its input, the swing equation
    /// gives D·Δf = ΔP, and a controller with a pure integrator forces Δf = 0 (the integrator
    /// state then takes whatever value balances the power). Limiters are ignored for the solve;
    /// their memories are set to the clamped steady powers.
    pub(super) fn set_equilibrium(&mut self) -> Result<(), Error> {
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
