//! The step loop: L realizations to the end, blow-up detection, noise draws, cost accumulation,
//! limiter memories and switching; and the run-time choice of the AVX2 build of it.

use super::limiter::limiter_memory_v;
use super::model::Model;
use super::rhs::{Aux, StageRhs, StepInputs};
use super::sink::Sink;
use super::slots::*;
use crate::config::Switching;
use crate::lanes::V;
use crate::ode3::Ode3Work;
use crate::rng::NoiseStreams;
use crate::Outputs;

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
