//! DACE's `boxmin`: a derivative-free pattern search for positive, box-bounded parameters.
//!
//! This is a step-for-step reimplementation of the search in `dacefit.m` of DACE 2.5
//! (Lophaven, Nielsen & Søndergaard, 2002, section 5.1), after Hooke & Jeeves: a start phase
//! (which only moves a start outside the box), then `kmax` rounds of an *explore* step (each free
//! coordinate multiplied or divided by its factor Δ_j) and a *pattern move* (repeat the last
//! successful change, squaring it while it helps), with the factors rotated and shrunk after each
//! round. The search works multiplicatively, so it needs `0 < lower ≤ upper`.
//!
//! The order of evaluations, the strict/non-strict comparisons and the recorded history follow
//! DACE exactly, so the evaluation history can be compared line by line with DACE's `perf`.

/// Kind of step that produced an evaluation, as in DACE's `perf` (its last row): 1 start,
/// 2 explore, 3 move. DACE negates the code when the step brought no improvement.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum StepKind {
    Start,
    Explore,
    Move,
}

/// One objective evaluation of the search.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Step {
    pub params: Vec<f64>,
    pub value: f64,
    pub kind: StepKind,
    /// Whether the step improved the best value (DACE's sign of the type code).
    pub improved: bool,
}

impl Step {
    /// DACE's signed type code: ±1, ±2, ±3.
    pub fn dace_code(&self) -> i32 {
        let c = match self.kind {
            StepKind::Start => 1,
            StepKind::Explore => 2,
            StepKind::Move => 3,
        };
        if self.improved {
            c
        } else {
            -c
        }
    }
}

/// Result of a search: the best parameters, their objective value and the whole history.
#[derive(Clone, Debug)]
pub struct BoxminResult {
    pub params: Vec<f64>,
    pub value: f64,
    pub history: Vec<Step>,
}

/// What boxmin minimises. Any `FnMut(&[f64]) -> f64` is one.
///
/// Where the search will need one of two points, or two in a row, it asks for both with
/// [`Objective::pair`] so that an implementation with two workspaces can evaluate them on two
/// cores at once (the likelihood does, for `krigopt fit`). The search then uses the values in
/// exactly the order and with exactly the comparisons of the sequential search, so the path and
/// the recorded history are DACE's whatever the objective does; a value it turns out not to need
/// is dropped.
pub trait Objective {
    /// The value at `t`, `+inf` where undefined.
    fn value(&mut self, t: &[f64]) -> f64;

    /// Whether [`Objective::pair`] evaluates concurrently (the search only asks for speculative
    /// values when it does).
    fn concurrent(&self) -> bool {
        false
    }

    /// The values at `a` and `b`.
    fn pair(&mut self, a: &[f64], b: &[f64]) -> (f64, f64) {
        (self.value(a), self.value(b))
    }
}

impl<F: FnMut(&[f64]) -> f64> Objective for F {
    fn value(&mut self, t: &[f64]) -> f64 {
        self(t)
    }
}

/// Minimises `objective` over `lower ≤ t ≤ upper` from `t0`. The objective returns `+inf` where
/// it is undefined (DACE's "bad parameter region"); the caller decides what an infinite final
/// value means.
///
/// Preconditions (checked by the caller): equal lengths, `0 < lower ≤ upper`, finite values.
pub fn boxmin<O: Objective + ?Sized>(
    t0: &[f64],
    lower: &[f64],
    upper: &[f64],
    objective: &mut O,
) -> BoxminResult {
    let mut s = Search {
        lo: lower.to_vec(),
        up: upper.to_vec(),
        delta: Vec::new(),
        free: Vec::new(),
        history: Vec::new(),
        objective,
    };
    let (mut t, mut f) = s.start(t0);
    if f.is_finite() {
        let p = t.len();
        let kmax = if p <= 2 { 2 } else { p.min(4) };
        for _ in 0..kmax {
            let th = t.clone();
            s.explore(&mut t, &mut f);
            s.pattern_move(&th, &mut t, &mut f);
        }
    }
    BoxminResult {
        params: t,
        value: f,
        history: s.history,
    }
}

struct Search<'a, F: Objective + ?Sized> {
    lo: Vec<f64>,
    up: Vec<f64>,
    /// The multiplicative step factors Δ_j (DACE's `itpar.D`).
    delta: Vec<f64>,
    /// Indices of the coordinates with Δ_j ≠ 1 at the start (DACE's `itpar.ne`); fixed for the
    /// whole search even though Δ is later rotated, exactly as in DACE.
    free: Vec<usize>,
    history: Vec<Step>,
    objective: &'a mut F,
}

impl<F: Objective + ?Sized> Search<'_, F> {
    fn eval(&mut self, t: &[f64], kind: StepKind) -> f64 {
        let v = self.objective.value(t);
        self.record(t, v, kind);
        v
    }

    /// Adds an evaluation (made now or earlier, speculatively) to the history.
    fn record(&mut self, t: &[f64], v: f64, kind: StepKind) {
        self.history.push(Step {
            params: t.to_vec(),
            value: v,
            kind,
            improved: true,
        });
    }

    fn mark_no_improvement(&mut self) {
        if let Some(last) = self.history.last_mut() {
            last.improved = false;
        }
    }

    /// DACE `start`: initial factors Δ_j = 2^(j/(p+2)), starting values outside the box moved
    /// to (lo·up⁷)^(1/8), and, when more than one was outside, a short line search for each.
    fn start(&mut self, t0: &[f64]) -> (Vec<f64>, f64) {
        let p = t0.len();
        let mut t = t0.to_vec();
        self.delta = (1..=p)
            .map(|j| 2f64.powf(j as f64 / (p as f64 + 2.0)))
            .collect();
        for j in 0..p {
            if self.up[j] == self.lo[j] {
                self.delta[j] = 1.0;
                t[j] = self.up[j];
            }
        }
        let outside: Vec<usize> = (0..p)
            .filter(|&j| t[j] < self.lo[j] || self.up[j] < t[j])
            .collect();
        for &j in &outside {
            t[j] = (self.lo[j] * self.up[j].powi(7)).powf(1.0 / 8.0);
        }
        self.free = (0..p).filter(|&j| self.delta[j] != 1.0).collect();

        let mut f = self.eval(&t, StepKind::Start);
        if !f.is_finite() {
            return (t, f);
        }

        if outside.len() > 1 {
            let (d0, d1) = (16.0f64, 2.0f64);
            let th = t.clone();
            let fh = f;
            let mut jdom = outside[0];
            for &j in &outside {
                let mut fk = fh;
                let mut tk = th.clone();
                let mut dd = vec![1.0; p];
                for &g in &outside {
                    dd[g] = 1.0 / d1;
                }
                dd[j] = 1.0 / d0;
                let alpha = outside
                    .iter()
                    .map(|&g| (self.lo[g] / th[g]).ln() / dd[g].ln())
                    .fold(f64::INFINITY, f64::min)
                    / 5.0;
                let v: Vec<f64> = dd.iter().map(|&x| x.powf(alpha)).collect();
                for _ in 0..4 {
                    let tt: Vec<f64> = tk.iter().zip(&v).map(|(a, b)| a * b).collect();
                    let ff = self.eval(&tt, StepKind::Start);
                    if ff <= fk {
                        tk = tt.clone();
                        fk = ff;
                        if ff <= f {
                            t = tt;
                            f = ff;
                            jdom = j;
                        }
                    } else {
                        self.mark_no_improvement();
                        break;
                    }
                }
            }
            if jdom > 0 {
                self.delta.swap(0, jdom);
            }
        }
        (t, f)
    }

    /// DACE `explore`: try each free coordinate up by Δ_j (or, at a bound, by √Δ_j inwards),
    /// then down by Δ_j; keep strict improvements. With a concurrent objective the down step
    /// is evaluated together with the up step and dropped if the up step succeeds.
    fn explore(&mut self, t: &mut Vec<f64>, f: &mut f64) {
        for k in 0..self.free.len() {
            let j = self.free[k];
            let mut tt = t.clone();
            let dd = self.delta[j];
            let at_bound;
            if t[j] == self.up[j] {
                at_bound = true;
                tt[j] = t[j] / dd.sqrt();
            } else if t[j] == self.lo[j] {
                at_bound = true;
                tt[j] = t[j] * dd.sqrt();
            } else {
                at_bound = false;
                tt[j] = self.up[j].min(t[j] * dd);
            }
            let down = (!at_bound).then(|| {
                let mut td = t.clone();
                td[j] = self.lo[j].max(t[j] / dd);
                td
            });
            let (ff, down_value) = match &down {
                Some(td) if self.objective.concurrent() => {
                    let (a, b) = self.objective.pair(&tt, td);
                    (a, Some(b))
                }
                _ => (self.objective.value(&tt), None),
            };
            self.record(&tt, ff, StepKind::Explore);
            if ff < *f {
                *t = tt;
                *f = ff;
            } else {
                self.mark_no_improvement();
                if let Some(td) = down {
                    let ff = match down_value {
                        Some(v) => v,
                        None => self.objective.value(&td),
                    };
                    self.record(&td, ff, StepKind::Explore);
                    if ff < *f {
                        *t = td;
                        *f = ff;
                    } else {
                        self.mark_no_improvement();
                    }
                }
            }
        }
    }

    /// DACE `move`: repeat the round's change `v = t/th`, squaring it after each success, until
    /// it fails or reaches a bound; then rotate the factors and take their fourth root (or fifth
    /// root when nothing moved). With a concurrent objective each step is evaluated together
    /// with the one that would follow it on success.
    fn pattern_move(&mut self, th: &[f64], t: &mut Vec<f64>, f: &mut f64) {
        let p = t.len();
        let mut v: Vec<f64> = t.iter().zip(th).map(|(a, b)| a / b).collect();
        if v.iter().all(|&x| x == 1.0) {
            self.rotate_delta(0.2);
            return;
        }
        let step = |s: &Self, t: &[f64], v: &[f64]| -> Vec<f64> {
            (0..p)
                .map(|j| s.up[j].min(s.lo[j].max(t[j] * v[j])))
                .collect()
        };
        let at_bound = |s: &Self, tt: &[f64]| (0..p).any(|j| tt[j] == s.lo[j] || tt[j] == s.up[j]);
        // The next step's point and value when it was evaluated ahead.
        let mut ahead: Option<(Vec<f64>, f64)> = None;
        loop {
            let tt = step(self, t, &v);
            let hit_bound = at_bound(self, &tt);
            let ff = match ahead.take() {
                Some((pt, value)) => {
                    debug_assert_eq!(pt, tt);
                    value
                }
                None if !hit_bound && self.objective.concurrent() => {
                    let v2: Vec<f64> = v.iter().map(|x| x * x).collect();
                    let next = step(self, &tt, &v2);
                    let (a, b) = self.objective.pair(&tt, &next);
                    ahead = Some((next, b));
                    a
                }
                None => self.objective.value(&tt),
            };
            self.record(&tt, ff, StepKind::Move);
            let mut again = true;
            if ff < *f {
                *t = tt;
                *f = ff;
                for x in v.iter_mut() {
                    *x *= *x;
                }
            } else {
                self.mark_no_improvement();
                again = false;
            }
            if hit_bound || !again {
                break;
            }
        }
        self.rotate_delta(0.25);
    }

    /// `D = D([2:p 1]) .^ power`
    fn rotate_delta(&mut self, power: f64) {
        self.delta.rotate_left(1);
        for d in self.delta.iter_mut() {
            *d = d.powf(power);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_minimum_of_a_log_quadratic_inside_the_box() {
        // psi(t) = Σ (ln t_j − ln c_j)²: minimum at c, inside [1e-3, 1e2].
        let c = [0.3f64, 4.0, 1.7];
        let res = boxmin(&[1.0; 3], &[1e-3; 3], &[1e2; 3], &mut |t: &[f64]| {
            t.iter()
                .zip(&c)
                .map(|(a, b)| (a.ln() - b.ln()).powi(2))
                .sum()
        });
        // boxmin is coarse: it must improve a lot on the start and stay inside the box.
        let start: f64 = c.iter().map(|b| b.ln().powi(2)).sum();
        assert!(res.value < 0.2 * start, "{} vs start {start}", res.value);
        assert!(res.params.iter().all(|&t| (1e-3..=1e2).contains(&t)));
        assert_eq!(res.history[0].kind, StepKind::Start);
        // The reported best is the minimum over the history.
        let best = res
            .history
            .iter()
            .map(|s| s.value)
            .fold(f64::INFINITY, f64::min);
        assert_eq!(best, res.value);
    }

    #[test]
    fn first_explore_step_uses_dace_factor() {
        let res = boxmin(&[1.0, 1.0], &[1e-3; 2], &[1e2; 2], &mut |t: &[f64]| {
            (t[0] - 0.5).powi(2) + (t[1] - 2.0).powi(2)
        });
        // p = 2: Δ_1 = 2^(1/4); the first explore evaluation is t_1 · Δ_1.
        assert_eq!(res.history[1].params[0], 2f64.powf(0.25));
        assert_eq!(res.history[1].kind, StepKind::Explore);
    }

    #[test]
    fn starting_values_outside_the_box_are_moved_inside() {
        let res = boxmin(
            &[1e3, 1e-6, 5.0],
            &[1e-2; 3],
            &[10.0; 3],
            &mut |t: &[f64]| t.iter().map(|x| (x.ln() - 1.0).powi(2)).sum(),
        );
        let expected = (1e-2f64 * 10f64.powi(7)).powf(1.0 / 8.0);
        assert_eq!(res.history[0].params[0], expected);
        assert_eq!(res.history[0].params[1], expected);
        assert!(res.params.iter().all(|&t| (1e-2..=10.0).contains(&t)));
    }

    /// Claims to evaluate pairs concurrently (so the search asks ahead) but just evaluates them;
    /// counts the evaluations.
    struct Ahead<F: FnMut(&[f64]) -> f64> {
        f: F,
        evaluated: usize,
    }

    impl<F: FnMut(&[f64]) -> f64> Objective for Ahead<F> {
        fn value(&mut self, t: &[f64]) -> f64 {
            self.evaluated += 1;
            (self.f)(t)
        }
        fn concurrent(&self) -> bool {
            true
        }
    }

    #[test]
    fn asking_ahead_leaves_the_path_unchanged() {
        // Objectives with interior minima, minima on the bounds, and a flat region.
        let objectives: [fn(&[f64]) -> f64; 3] = [
            |t| t.iter().map(|x| (x.ln() - 0.7).powi(2)).sum(),
            |t| {
                t.iter()
                    .enumerate()
                    .map(|(j, x)| x * (j as f64 + 1.0))
                    .sum()
            },
            |t| (t[0].ln().sin() + t[1].ln().cos() * 0.5).max(-0.4) + 0.01 * t[2],
        ];
        let mut asked_ahead = false;
        for (k, g) in objectives.iter().enumerate() {
            for t0 in [[1.0, 1.0, 1.0], [50.0, 0.002, 3.0], [1e3, 1e-6, 5.0]] {
                let (lo, up) = ([1e-3; 3], [1e2; 3]);
                let plain = boxmin(&t0, &lo, &up, &mut |t: &[f64]| g(t));
                let mut ahead = Ahead { f: g, evaluated: 0 };
                let paired = boxmin(&t0, &lo, &up, &mut ahead);
                assert_eq!(paired.history, plain.history, "objective {k} from {t0:?}");
                assert_eq!(paired.params, plain.params);
                assert!(ahead.evaluated >= plain.history.len());
                asked_ahead |= ahead.evaluated > plain.history.len();
            }
        }
        // Values were asked ahead and dropped, so the comparison above tested something.
        assert!(asked_ahead);
    }

    #[test]
    fn infinite_start_stops_at_once() {
        let res = boxmin(&[1.0, 1.0], &[0.1; 2], &[10.0; 2], &mut |_: &[f64]| {
            f64::INFINITY
        });
        assert_eq!(res.history.len(), 1);
        assert!(res.value.is_infinite());
    }
}
