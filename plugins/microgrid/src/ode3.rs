//! Bogacki–Shampine 3(2) explicit Runge–Kutta, used at a fixed step as Simulink's `ode3`
//! (Bogacki & Shampine, "A 3(2) pair of Runge–Kutta formulas", Appl. Math. Lett. 2(4), 1989):
//!
//! ```text
//! k1 = f(t, x)
//! k2 = f(t + dt/2,  x + dt/2·k1)
//! k3 = f(t + 3dt/4, x + 3dt/4·k2)
//! x⁺ = x + dt·(2/9·k1 + 1/3·k2 + 4/9·k3)
//! ```
//!
//! Its stability function is R(z) = 1 + z + z²/2 + z³/6 (a 3-stage, 3rd-order method), real
//! stability limit z ≈ −2.5127: the paper's T_I/C = 0.004 s sits at z = −2.5 (docs/pitfalls.md).
//!
//! The state is `[[f64; L]; M]`: M state slots (only the first `n` are used) of L independent
//! lanes (realizations), so the lane loops vectorise. The right-hand side receives the stage
//! index and its node c (0, ½, ¾); it must compute everything it needs (limiters with h = c·dt,
//! stage time t + c·dt) from those.

/// A right-hand side f evaluated at stage `stage` with node c: writes dx = f(t + c·dt, x).
///
/// A trait rather than a closure so the simulation's right-hand side can be forced inline
/// (`#[inline(always)]` on the impl) into the target-feature-specialised step loop; closures
/// are separate functions that the inliner may leave out of line, compiled without AVX2.
pub trait Rhs<const L: usize, const M: usize> {
    fn eval(&mut self, stage: usize, c: f64, x: &[[f64; L]; M], dx: &mut [[f64; L]; M]);
}

/// Adapter for closures (tests, baselines).
pub struct FnRhs<F>(pub F);

impl<const L: usize, const M: usize, F> Rhs<L, M> for FnRhs<F>
where
    F: FnMut(usize, f64, &[[f64; L]; M], &mut [[f64; L]; M]),
{
    #[inline(always)]
    fn eval(&mut self, stage: usize, c: f64, x: &[[f64; L]; M], dx: &mut [[f64; L]; M]) {
        (self.0)(stage, c, x, dx)
    }
}

/// Node c of each stage.
pub const NODES: [f64; 3] = [0.0, 0.5, 0.75];

/// Scratch space for one step; allocate once per run.
#[derive(Clone)]
pub struct Ode3Work<const L: usize, const M: usize> {
    pub k1: [[f64; L]; M],
    k2: [[f64; L]; M],
    k3: [[f64; L]; M],
    xs: [[f64; L]; M],
}

impl<const L: usize, const M: usize> Default for Ode3Work<L, M> {
    fn default() -> Self {
        Ode3Work {
            k1: [[0.0; L]; M],
            k2: [[0.0; L]; M],
            k3: [[0.0; L]; M],
            xs: [[0.0; L]; M],
        }
    }
}

impl<const L: usize, const M: usize> Ode3Work<L, M> {
    /// Evaluates k1 = f(t, x) into `self.k1` (stage 0, c = 0). Split from [`Self::finish`] so
    /// the caller can read the outputs of the first stage (u at the accepted point t).
    #[inline(always)]
    pub fn first_stage<F: Rhs<L, M>>(&mut self, x: &[[f64; L]; M], f: &mut F) {
        f.eval(0, NODES[0], x, &mut self.k1);
    }

    /// Completes the step from k1 (already in `self.k1`): stages 2 and 3 and the update of the
    /// first `n` slots of `x`.
    #[inline(always)]
    pub fn finish<F: Rhs<L, M>>(&mut self, x: &mut [[f64; L]; M], n: usize, dt: f64, f: &mut F) {
        let n = n.min(M);
        let a21 = 0.5 * dt;
        let a32 = 0.75 * dt;
        for i in 0..n {
            for l in 0..L {
                self.xs[i][l] = x[i][l] + a21 * self.k1[i][l];
            }
        }
        f.eval(1, NODES[1], &self.xs, &mut self.k2);
        for i in 0..n {
            for l in 0..L {
                self.xs[i][l] = x[i][l] + a32 * self.k2[i][l];
            }
        }
        f.eval(2, NODES[2], &self.xs, &mut self.k3);
        let b1 = dt * (2.0 / 9.0);
        let b2 = dt * (1.0 / 3.0);
        let b3 = dt * (4.0 / 9.0);
        for i in 0..n {
            for l in 0..L {
                x[i][l] += b1 * self.k1[i][l] + b2 * self.k2[i][l] + b3 * self.k3[i][l];
            }
        }
    }

    /// One full step: [`Self::first_stage`] then [`Self::finish`].
    #[inline(always)]
    pub fn step<F: Rhs<L, M>>(&mut self, x: &mut [[f64; L]; M], n: usize, dt: f64, f: &mut F) {
        self.first_stage(x, f);
        self.finish(x, n, dt, f);
    }
}

/// The stability function R(z) of the method (the amplification of one step on x' = λx with
/// z = λ·dt).
pub fn stability_function(z: f64) -> f64 {
    1.0 + z + z * z / 2.0 + z * z * z / 6.0
}
