#!/usr/bin/env python3
"""Mixed-integer versions of two of the five standard functions (issue 14; docs/benchmarks.md,
"Typed inputs"), krigopt against pySOT 0.3.3 (DYCORS with `int_var`) and Optuna TPE with integer
distributions, same problems, budgets and seeds.

Problems (every method sees the same integer variables and the same objective):

* hartmann6-int3: Hartmann 6-D (Dixon & Szego 1978) with x1, x2, x3 on the grid 0, 0.1, ..., 1:
  the optimizer chooses integers k1..k3 in 0..10 and the function gets x_i = k_i / 10; x4..x6
  continuous in [0, 1]. The mixed optimum is computed here (every grid triple, the three
  continuous inputs by a multi-start bounded local search), printed with the table.
* rosenbrock5-int3: Rosenbrock 5-D with x1, x2, x3 integers in -5..10 and x4, x5 continuous in
  [-5, 10]; the optimum stays f = 0 at (1, 1, 1, 1, 1).

Methods, budget 150 evaluations, seeds 1..N:

* krigopt: `serve` through the Python client's `minimize`, inputs typed `"integer"` (the default
  candidate strategy, SLHD of 2(d + 1) points, one point asked at a time);
* pySOT 0.3.3: DYCORS, SLHD of 2(d + 1) points, cubic RBF with linear tail, 100 d candidates
  (the setup of bench/bbob/methods.py), with `int_var` (pySOT rounds the design and the
  candidates, `candidate_dycors.py`); numpy's global generator seeded with the seed;
* Optuna 5.1 TPE (`TPESampler(seed=seed)`), `suggest_int` for the integer inputs.

Usage: /work/venv-peers/bin/python bench/mixed/standard.py [--seeds 20] [--krigopt PATH]
       [--budget 150] [--only krigopt,pysot,optuna]
Prints the tables and writes them to bench/mixed/standard_results.md.
"""

import argparse
import logging
import math
import os
import statistics
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "clients", "python"))
import krigopt_client  # noqa: E402

# Hartmann 6-D (Dixon & Szego 1978; the constants of Surjanovic & Bingham's library).
H_ALPHA = np.array([1.0, 1.2, 3.0, 3.2])
H_A = np.array([[10, 3, 17, 3.5, 1.7, 8],
                [0.05, 10, 17, 0.1, 8, 14],
                [3, 3.5, 1.7, 10, 17, 8],
                [17, 8, 0.05, 10, 0.1, 14]])
H_P = 1e-4 * np.array([[1312, 1696, 5569, 124, 8283, 5886],
                       [2329, 4135, 8307, 3736, 1004, 9991],
                       [2348, 1451, 3522, 2883, 3047, 6650],
                       [4047, 8828, 8732, 5743, 1091, 381]])


def hartmann6(x):
    x = np.asarray(x, dtype=float)
    return float(-np.sum(H_ALPHA * np.exp(-np.sum(H_A * (x - H_P) ** 2, axis=1))))


def rosenbrock(x):
    x = np.asarray(x, dtype=float)
    return float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))


class Problem:
    """A mixed problem in the optimizer's variables: integers first (`n_int`, in
    [int_lo, int_hi]), then continuous ones in [lo, hi]; `f` maps them to the function."""

    def __init__(self, name, n_int, int_lo, int_hi, n_cont, lo, hi, f, f_star=None):
        self.name, self.n_int, self.int_lo, self.int_hi = name, n_int, int_lo, int_hi
        self.n_cont, self.lo, self.hi, self.f, self.f_star = n_cont, lo, hi, f, f_star

    @property
    def dim(self):
        return self.n_int + self.n_cont

    def bounds(self):
        return ([self.int_lo] * self.n_int + [self.lo] * self.n_cont,
                [self.int_hi] * self.n_int + [self.hi] * self.n_cont)

    def value(self, z):
        """f at a point in the optimizer's variables; a non-integer integer variable is a bug
        in the method, so it raises."""
        for k in range(self.n_int):
            if z[k] != math.floor(z[k]) or not self.int_lo <= z[k] <= self.int_hi:
                raise ValueError(f"{self.name}: variable {k} = {z[k]} is not an integer in "
                                 f"{self.int_lo}..{self.int_hi}")
        return self.f(z)


HARTMANN = Problem("hartmann6-int3", 3, 0, 10, 3, 0.0, 1.0,
                   lambda z: hartmann6([z[0] / 10, z[1] / 10, z[2] / 10, z[3], z[4], z[5]]))
ROSENBROCK = Problem("rosenbrock5-int3", 3, -5, 10, 2, -5.0, 10.0, rosenbrock, f_star=0.0)


def hartmann6_many(x):
    """hartmann6 at each row of x (n x 6)."""
    d = x[:, None, :] - H_P[None, :, :]
    return -np.sum(H_ALPHA * np.exp(-np.sum(H_A * d * d, axis=2)), axis=1)


def hartmann_mixed_optimum():
    """min over the 11^3 grid triples of the min over the continuous x4..x6: every triple on a
    coarse 11^3 grid of x4..x6 (vectorised), then the 40 best triples refined by L-BFGS-B from
    their best coarse point and from 4 more starts."""
    from scipy.optimize import minimize as sp_min
    c = np.linspace(0, 1, 11)
    tail = np.array(np.meshgrid(c, c, c, indexing="ij")).reshape(3, -1).T
    coarse = []
    for k1 in range(11):
        for k2 in range(11):
            for k3 in range(11):
                head = np.tile([k1 / 10, k2 / 10, k3 / 10], (len(tail), 1))
                v = hartmann6_many(np.hstack([head, tail]))
                coarse.append((float(v.min()), (k1, k2, k3), tail[int(v.argmin())]))
    coarse.sort(key=lambda t: t[0])
    rng = np.random.default_rng(0)
    best = (math.inf, None)
    for _, k, start in coarse[:40]:
        head = [k[0] / 10, k[1] / 10, k[2] / 10]
        for s0 in [start] + list(rng.uniform(0, 1, size=(4, 3))):
            r = sp_min(lambda t: hartmann6(head + list(t)), s0, method="L-BFGS-B",
                       bounds=[(0, 1)] * 3)
            if r.fun < best[0]:
                best = (float(r.fun), list(k) + [float(v) for v in r.x])
    return best


# ------------------------------------------------------------------------------------------


def run_krigopt(prob, seed, budget, binary):
    space = {}
    for k in range(prob.n_int):
        space[f"z{k}"] = {"type": "integer", "lower": prob.int_lo, "upper": prob.int_hi}
    for k in range(prob.n_int, prob.dim):
        space[f"z{k}"] = (prob.lo, prob.hi)
    names = list(space)
    r = krigopt_client.minimize(lambda p: prob.value([p[n] for n in names]), space,
                                budget=budget, seed=seed, binary=binary)
    if r.y is None or len(r.trials) != budget:
        raise RuntimeError(f"krigopt {prob.name} seed {seed}: {len(r.trials)} trials, status "
                           f"{r.status}")
    return r.y


def run_pysot(prob, seed, budget):
    from poap.controller import SerialController
    from pySOT.experimental_design import SymmetricLatinHypercube
    from pySOT.optimization_problems import OptimizationProblem
    from pySOT.strategy import DYCORSStrategy
    from pySOT.surrogate import CubicKernel, LinearTail, RBFInterpolant

    logging.getLogger("pySOT").setLevel(logging.ERROR)
    logging.getLogger("poap").setLevel(logging.ERROR)
    lb, ub = prob.bounds()
    values = []

    class Mixed(OptimizationProblem):
        def __init__(self):
            self.dim = prob.dim
            self.lb = np.array(lb, dtype=float)
            self.ub = np.array(ub, dtype=float)
            self.int_var = np.arange(prob.n_int)
            self.cont_var = np.arange(prob.n_int, prob.dim)

        def eval(self, x):
            self.__check_input__(x)
            y = prob.value([float(v) for v in x])
            values.append(y)
            return y

    np.random.seed(seed)
    mp = Mixed()
    rbf = RBFInterpolant(dim=prob.dim, lb=mp.lb, ub=mp.ub, kernel=CubicKernel(),
                         tail=LinearTail(prob.dim))
    slhd = SymmetricLatinHypercube(dim=prob.dim, num_pts=2 * (prob.dim + 1))
    controller = SerialController(objective=mp.eval)
    controller.strategy = DYCORSStrategy(max_evals=budget, opt_prob=mp, exp_design=slhd,
                                         surrogate=rbf, asynchronous=False, batch_size=1,
                                         num_cand=100 * prob.dim)
    controller.run()
    return min(values[:budget])


def run_optuna(prob, seed, budget):
    import optuna
    optuna.logging.set_verbosity(optuna.logging.ERROR)

    def objective(trial):
        z = [float(trial.suggest_int(f"z{k}", prob.int_lo, prob.int_hi))
             for k in range(prob.n_int)]
        z += [trial.suggest_float(f"z{k}", prob.lo, prob.hi) for k in range(prob.n_int, prob.dim)]
        return prob.value(z)

    study = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=seed))
    study.optimize(objective, n_trials=budget)
    return float(study.best_value)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--budget", type=int, default=150)
    ap.add_argument("--krigopt", default=os.path.join(ROOT, "target", "release", "krigopt"))
    ap.add_argument("--only", default="krigopt,pysot,optuna")
    args = ap.parse_args()
    seeds = list(range(1, args.seeds + 1))
    wanted = args.only.split(",")
    methods = [("krigopt (type = integer)", "krigopt",
                lambda p, s: run_krigopt(p, s, args.budget, args.krigopt)),
               ("pySOT 0.3.3 DYCORS (int_var)", "pysot",
                lambda p, s: run_pysot(p, s, args.budget)),
               ("Optuna 5.1 TPE (suggest_int)", "optuna",
                lambda p, s: run_optuna(p, s, args.budget))]
    methods = [m for m in methods if m[1] in wanted]

    t0 = time.perf_counter()
    f_h, x_h = hartmann_mixed_optimum()
    HARTMANN.f_star = f_h
    print(f"hartmann6-int3 mixed optimum {f_h:.6f} at {x_h} "
          f"({time.perf_counter() - t0:.1f} s)", file=sys.stderr)

    out = [f"### Mixed-integer standard functions: budget {args.budget}, {len(seeds)} seeds\n",
           f"hartmann6-int3: the mixed optimum is f = {f_h:.5f} at k = {x_h[:3]}, "
           f"x4..x6 = ({', '.join(f'{v:.4f}' for v in x_h[3:])}) (the continuous optimum "
           "is -3.32237); rosenbrock5-int3: f = 0 at (1, 1, 1, 1, 1).\n",
           "| problem | method | median best f | quartiles | seeds within 1e-3 of f* "
           "| krigopt wins / ties / losses | wall time (s, all seeds) |",
           "|---|---|--:|--:|--:|--:|--:|"]
    for prob in (HARTMANN, ROSENBROCK):
        best = {}
        for label, key, run in methods:
            t = time.perf_counter()
            best[key] = [run(prob, s) for s in seeds]
            wall = time.perf_counter() - t
            v = best[key]
            q = statistics.quantiles(v, n=4)
            near = sum(1 for y in v if y - prob.f_star <= 1e-3)
            if key == "krigopt" or "krigopt" not in best:
                wins = "–"
            else:
                k = best["krigopt"]
                tie = [abs(a - b) <= 1e-9 * max(1.0, abs(a)) for a, b in zip(k, v)]
                w = sum(1 for a, b, t_ in zip(k, v, tie) if a < b and not t_)
                ties = sum(tie)
                wins = f"{w} / {ties} / {len(v) - w - ties}"
            out.append(f"| {prob.name} | {label} | {statistics.median(v):.5g} | "
                       f"{q[0]:.4g} – {q[2]:.4g} | {near}/{len(v)} | {wins} | {wall:.1f} |")
            print(out[-1], file=sys.stderr)
            print(f"  per seed: {[round(y, 6) for y in v]}", file=sys.stderr)

    text = "\n".join(out) + "\n"
    print(text)
    with open(os.path.join(HERE, "standard_results.md"), "w", encoding="utf-8") as fh:
        fh.write(text)


if __name__ == "__main__":
    main()
