#!/usr/bin/env python3
"""Constrained search benchmarked (issue 15; docs/benchmarks.md, "Constraints").

Three constrained problems with published optima (functions/src/constrained.rs), all
`g_j(x) <= 0`:

- G24 (egobox's constrained test; CEC 2006 g24): 2 inputs, 2 constraints, f* = -5.508013 at
  (2.329520, 3.178493); 3 initial points + 20 iterations (23 evaluations).
- Gomez #3 (Gomez & Levy 1982): 2 inputs, 1 constraint, f* = -0.9711 at (0.1093, -0.6234);
  30 evaluations.
- G06 (CEC 2006 g06): 2 inputs, 2 constraints, a thin feasible crescent (0.0066 % of the box),
  f* = -6961.813876 at (14.095, 0.842961); 40 evaluations.

Methods, same budgets and seeds: krigopt `run --builtin NAME` with its default (no
`--strategy`: EI x PoF on a constrained problem), with the candidate strategy and with EI x
probability of feasibility (`--strategy ei`), each from a 3-point LHS
(`--design lhs --initial 3`), and Optuna's TPE with `constraints_func` (its default startup
trials, seeded). Reported per problem: the median over seeds of the best feasible value (a seed
without a feasible point counts as +inf), its gap to f*, and the fraction of seeds that found a
feasible point. Every best is re-checked against the constraints computed here.

Usage: /work/venv-peers/bin/python bench/constrained/run.py [--seeds 20] [--krigopt PATH]
Prints the table and writes it to bench/constrained/results.md.
"""

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))


def g24(x):
    a, b = x
    return -a - b, [-2 * a**4 + 8 * a**3 - 8 * a * a + b - 2,
                    -4 * a**4 + 32 * a**3 - 88 * a * a + 96 * a + b - 36]


def g06(x):
    a, b = x
    return (a - 10) ** 3 + (b - 20) ** 3, [-(a - 5) ** 2 - (b - 5) ** 2 + 100,
                                           (a - 6) ** 2 + (b - 5) ** 2 - 82.81]


def gomez3(x):
    a, b = x
    f = (4 - 2.1 * a * a + a**4 / 3) * a * a + a * b + (-4 + 4 * b * b) * b * b
    return f, [-math.sin(4 * math.pi * a) + 2 * math.sin(2 * math.pi * b) ** 2]


PROBLEMS = {
    # name: (function, box, budget, published minimum)
    "g24": (g24, [(0, 3), (0, 4)], 23, -5.508013271595479),
    "gomez3": (gomez3, [(-1, 1), (-1, 1)], 30, -0.9711),
    "g06": (g06, [(13, 100), (0, 100)], 40, -6961.81387558015),
}


def feasible(fn, x):
    return all(g <= 0 for g in fn(x)[1])


def run_krigopt(binary, name, seed, strategy):
    fn, _, budget, _ = PROBLEMS[name]
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "run")
        cmd = [binary, "run", "--builtin", name, "--design", "lhs",
               "--initial", "3", "--budget", str(budget), "--seed", str(seed), "--quiet",
               "--no-trace", "--out", out]
        if strategy:
            cmd += ["--strategy", strategy]
        subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        with open(os.path.join(out, "summary.json")) as f:
            s = json.load(f)
    b = s.get("best")
    if not b:
        return math.inf
    if not feasible(fn, b["x"]):
        raise SystemExit(f"krigopt reported an infeasible best for {name} seed {seed}: {b}")
    return b["y"]


def run_optuna(name, seed):
    import optuna
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    fn, box, budget, _ = PROBLEMS[name]

    def objective(trial):
        x = [trial.suggest_float(f"x{i}", lo, hi) for i, (lo, hi) in enumerate(box)]
        f, g = fn(x)
        trial.set_user_attr("g", g)
        return f

    sampler = optuna.samplers.TPESampler(
        seed=seed, constraints_func=lambda t: t.user_attrs["g"])
    study = optuna.create_study(sampler=sampler)
    study.optimize(objective, n_trials=budget)
    best = math.inf
    for t in study.trials:
        if t.value is not None and all(g <= 0 for g in t.user_attrs["g"]):
            best = min(best, t.value)
    return best


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--krigopt", default=os.path.join(ROOT, "target", "release", "krigopt"))
    args = ap.parse_args()
    methods = [
        ("krigopt default (no --strategy)", lambda n, s: run_krigopt(args.krigopt, n, s, None)),
        ("krigopt candidate", lambda n, s: run_krigopt(args.krigopt, n, s, "candidate")),
        ("krigopt ei x PoF", lambda n, s: run_krigopt(args.krigopt, n, s, "ei")),
        ("Optuna TPE (constraints_func)", run_optuna),
    ]
    rows = []
    for name, (_, _, budget, fstar) in PROBLEMS.items():
        for label, method in methods:
            t0 = time.time()
            values = [method(name, seed) for seed in range(1, args.seeds + 1)]
            wall = time.time() - t0
            found = sum(v < math.inf for v in values) / len(values)
            med = statistics.median(values)
            rows.append((name, budget, label, med, med - fstar, found, wall / len(values)))
            print(f"{name:7s} {label:30s} median {med:.6g} gap {med - fstar:.3g} "
                  f"feasible {found:.0%} ({wall / len(values):.2f} s/seed)", flush=True)
    lines = [
        f"Constrained problems, {args.seeds} seeds (1..{args.seeds}), same budgets and seeds; "
        "median best feasible value (inf: no feasible point), its gap to the published "
        "minimum, and the fraction of seeds with a feasible point.",
        "",
        "| problem (budget) | method | median best feasible | gap to f* | seeds feasible | s/seed |",
        "|---|---|---|---|---|---|",
    ]
    for name, budget, label, med, gap, found, sec in rows:
        lines.append(f"| {name} ({budget}) | {label} | {med:.6g} | {gap:.3g} | {found:.0%} | "
                     f"{sec:.2f} |")
    text = "\n".join(lines) + "\n"
    print()
    print(text)
    with open(os.path.join(HERE, "results.md"), "w") as f:
        f.write(text)


if __name__ == "__main__":
    main()
