//! The right-hand side of the model for all lanes: controller, disturbances, plant, limiters and
//! the swing equation, with the signals of the accepted point kept for the cost and the traces.

use super::limiter::limiter_v;
use super::model::Model;
use super::slots::*;
use crate::lanes::V;
use crate::ode3::Rhs;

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
pub(super) struct StepInputs<'a, const L: usize> {
    /// Schedule values [Γ_w, Γ_s, S_L] per stage.
    pub(super) sched: [[f64; 3]; 3],
    pub(super) phi: &'a [[f64; L]; 3],
    pub(super) ymem: &'a [[f64; L]; 4],
    pub(super) gate_in: &'a [f64; L],
    pub(super) gate_out: &'a [f64; L],
}

/// The model's right-hand side as an [`Rhs`], forced inline into the step loop.
pub(super) struct StageRhs<'a, 'b, const L: usize> {
    pub(super) m: &'a Model,
    pub(super) inp: &'a StepInputs<'b, L>,
    pub(super) aux: &'a mut Aux<L>,
}

impl<const L: usize> Rhs<L, NMAX> for StageRhs<'_, '_, L> {
    #[inline(always)]
    fn eval(&mut self, stage: usize, c: f64, x: &[[f64; L]; NMAX], dx: &mut [[f64; L]; NMAX]) {
        rhs(self.m, stage, c, self.inp, x, dx, self.aux)
    }
}

/// The right-hand side f(t + c·dt, x) for all lanes (docs/microgrid-notes.md §A.2). Stage 0's
/// signals (the values at the accepted point) are written to `aux`.
#[inline(always)]
pub(super) fn rhs<const L: usize>(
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
