//! Step schedules Γ_w(t), Γ_s(t), S_L(t): sums of right-continuous Heaviside steps a·h(t − t0)
//! (eqs. 6–8). h(0) = 1, so everything is on at t = 0.

/// A sum of steps, sorted by time, with cumulative values.
#[derive(Clone, Debug, Default)]
pub struct Schedule {
    times: Vec<f64>,
    cumulative: Vec<f64>,
}

impl Schedule {
    /// From `[time, amplitude]` pairs (any order; equal times add up).
    pub fn new(steps: &[[f64; 2]]) -> Self {
        let mut s: Vec<[f64; 2]> = steps.to_vec();
        s.sort_by(|a, b| a[0].total_cmp(&b[0]));
        let mut acc = 0.0;
        let mut times = Vec::with_capacity(s.len());
        let mut cumulative = Vec::with_capacity(s.len());
        for [t, a] in s {
            acc += a;
            times.push(t);
            cumulative.push(acc);
        }
        Schedule { times, cumulative }
    }

    /// The value at time t, counting a step at t0 as on when t ≥ t0 − tol (so a step placed on
    /// a grid point is seen at that grid point despite rounding of n·dt).
    pub fn value_at(&self, t: f64, tol: f64) -> f64 {
        let k = self.times.partition_point(|&t0| t0 <= t + tol);
        if k == 0 {
            0.0
        } else {
            self.cumulative[k - 1]
        }
    }

    /// A cursor for a forward sweep over the grid.
    pub fn cursor(&self) -> Cursor<'_> {
        Cursor { s: self, next: 0 }
    }
}

/// Forward-only evaluation: O(1) per step instead of a search.
pub struct Cursor<'a> {
    s: &'a Schedule,
    next: usize,
}

impl Cursor<'_> {
    /// Values at t + c·dt for the three Runge–Kutta nodes c ∈ {0, ½, ¾}. Steps only ever move
    /// forward in t.
    #[inline]
    pub fn stage_values(&mut self, t: f64, dt: f64, tol: f64) -> [f64; 3] {
        let times = &self.s.times;
        while self.next < times.len() && times[self.next] <= t + tol {
            self.next += 1;
        }
        let v0 = if self.next == 0 {
            0.0
        } else {
            self.s.cumulative[self.next - 1]
        };
        if self.next < times.len() && times[self.next] <= t + 0.75 * dt + tol {
            // A step falls inside this step (only when step times are not grid points).
            let c = crate::ode3::NODES;
            [
                v0,
                self.s.value_at(t + c[1] * dt, tol),
                self.s.value_at(t + c[2] * dt, tol),
            ]
        } else {
            [v0; 3]
        }
    }
}
