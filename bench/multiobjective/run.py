#!/usr/bin/env python3
"""Several objectives benchmarked (issue 15; docs/benchmarks.md, "Several objectives").

BraninCurrin (two minimised objectives on [0,1]^2: Branin on the rescaled square and Currin's
exponential; BoTorch's test problem, reference point (18, 6), true front's hypervolume 59.3601),
100 evaluations, 20 seeds. Every method's hypervolume is computed here, by one tool (Optuna's
`optuna._hypervolume.compute_hypervolume`) on the points each method evaluated, so the columns
are measured the same way:

- krigopt: `krigopt run --builtin branin_currin` with `[problem] objectives = ["branin",
  "currin"]` (ParEGO scalarisation on the kriging strategies), one run per strategy given;
- Optuna NSGA-II (`NSGAIISampler`, default population 50: two generations in 100 trials);
- Optuna TPE, multi-objective (`TPESampler`, default settings);
- uniform random sampling (Optuna `RandomSampler`), as the floor.

Usage: /work/venv-peers/bin/python bench/multiobjective/run.py [--seeds 20] [--budget 100]
       [--krigopt target/release/krigopt] [--strategies candidate,ei,candidate:21] [--no-peers]
(`default` runs without --strategy, EI with several objectives; `STRATEGY:N` gives that run
--initial N; krigopt's default design is 2(d+1) = 6 points,
Knowles's ParEGO uses 11d - 1 = 21.)
Prints a table and writes it to bench/multiobjective/results.md.
"""

import argparse
import csv
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
REFERENCE = np.array([18.0, 6.0])
MAX_HV = 59.36011874867746


def branin_currin(a, b):
    x1, x2 = 15.0 * a - 5.0, 15.0 * b
    branin = ((x2 - 5.1 / (4 * math.pi ** 2) * x1 ** 2 + 5 / math.pi * x1 - 6) ** 2
              + 10 * (1 - 1 / (8 * math.pi)) * math.cos(x1) + 10)
    factor = 1.0 if b == 0 else 1.0 - math.exp(-1.0 / (2.0 * b))
    currin = factor * (2300 * a ** 3 + 1900 * a ** 2 + 2092 * a + 60) / (
        100 * a ** 3 + 500 * a ** 2 + 4 * a + 20)
    return branin, currin


def hypervolume(points):
    """Optuna's exact hypervolume of the points strictly inside the reference box."""
    from optuna._hypervolume import compute_hypervolume
    p = np.array([q for q in points if q[0] < REFERENCE[0] and q[1] < REFERENCE[1]])
    if len(p) == 0:
        return 0.0
    return float(compute_hypervolume(p, REFERENCE))


def optuna_run(sampler_name, seed, budget):
    import optuna
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    if sampler_name == "nsga2":
        sampler = optuna.samplers.NSGAIISampler(seed=seed)
    elif sampler_name == "tpe":
        sampler = optuna.samplers.TPESampler(seed=seed)
    else:
        sampler = optuna.samplers.RandomSampler(seed=seed)
    study = optuna.create_study(directions=["minimize", "minimize"], sampler=sampler)
    study.optimize(lambda t: branin_currin(t.suggest_float("x1", 0.0, 1.0),
                                           t.suggest_float("x2", 0.0, 1.0)),
                   n_trials=budget)
    return [tuple(t.values) for t in study.trials if t.values is not None]


def krigopt_run(binary, strategy, seed, budget, initial):
    with tempfile.TemporaryDirectory() as tmp:
        cfg = os.path.join(tmp, "mo.toml")
        with open(cfg, "w") as f:
            f.write('[problem]\nobjectives = ["branin", "currin"]\nreference = [18.0, 6.0]\n')
        out = os.path.join(tmp, "run")
        cmd = [binary, "run", "--builtin", "branin_currin", "--config", cfg,
               "--budget", str(budget), "--seed", str(seed), "--out", out, "--quiet"]
        if strategy != "default":
            cmd += ["--strategy", strategy]
        if initial:
            cmd += ["--initial", str(initial)]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        points = []
        with open(os.path.join(out, "trials.csv")) as f:
            for row in csv.DictReader(f):
                if row["status"] != "ok":
                    continue
                first = row["branin"] if "branin" in row else row["y"]
                points.append((float(first), float(row["currin"])))
        return points


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--budget", type=int, default=100)
    ap.add_argument("--krigopt", default=os.path.join(ROOT, "target", "release", "krigopt"))
    ap.add_argument("--strategies", default="default,candidate,candidate:21,ei:21")
    ap.add_argument("--initial", type=int, default=0, help="krigopt --initial (0: its default)")
    ap.add_argument("--no-peers", action="store_true")
    ap.add_argument("--no-krigopt", action="store_true")
    args = ap.parse_args()
    seeds = list(range(1, args.seeds + 1))
    methods = []
    if not args.no_krigopt:
        # `candidate:21` runs the candidate strategy with --initial 21.
        for spec in [s for s in args.strategies.split(",") if s]:
            s, _, init = spec.partition(":")
            init = int(init) if init else args.initial
            label = ("krigopt (default: no --strategy)" if s == "default"
                     else f"krigopt --strategy {s}") + (f" --initial {init}" if init else "")
            methods.append((label + " (ParEGO)",
                            lambda seed, s=s, init=init: krigopt_run(
                                args.krigopt, s, seed, args.budget, init)))
    if not args.no_peers:
        methods.append(("Optuna NSGA-II (population 50)",
                        lambda seed: optuna_run("nsga2", seed, args.budget)))
        methods.append(("Optuna TPE (multi-objective)",
                        lambda seed: optuna_run("tpe", seed, args.budget)))
        methods.append(("random (Optuna RandomSampler)",
                        lambda seed: optuna_run("random", seed, args.budget)))
    rows = []
    for name, fn in methods:
        t0 = time.time()
        hvs = []
        for seed in seeds:
            pts = fn(seed)
            assert len(pts) <= args.budget, (name, len(pts))
            hvs.append(hypervolume(pts))
        secs = (time.time() - t0) / len(seeds)
        q = statistics.quantiles(hvs, n=4) if len(hvs) > 1 else [hvs[0]] * 3
        rows.append((name, statistics.median(hvs), q[0], q[2], min(hvs), secs))
        print(f"{name}: median {statistics.median(hvs):.3f}", file=sys.stderr)
    out = [f"BraninCurrin, {args.budget} evaluations, {len(seeds)} seeds (1..{len(seeds)}); "
           f"hypervolume w.r.t. (18, 6) by Optuna's compute_hypervolume; "
           f"true front: {MAX_HV:.3f}", "",
           "| method | median HV | quartiles | worst | median / true front | s per run |",
           "|---|---|---|---|---|---|"]
    for name, med, q1, q3, worst, secs in rows:
        out.append(f"| {name} | {med:.3f} | {q1:.3f} – {q3:.3f} | {worst:.3f} | "
                   f"{med / MAX_HV:.3f} | {secs:.2f} |")
    text = "\n".join(out)
    print(text)
    with open(os.path.join(HERE, "results.md"), "w") as f:
        f.write(text + "\n")


if __name__ == "__main__":
    main()
