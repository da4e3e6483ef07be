#!/usr/bin/env python3
"""Typed inputs benchmarked (issue 14; docs/benchmarks.md, "Typed inputs").

1. Integer: egobox's xsinx, f(x) = (x - 3.5) sin((x - 3.5)/pi) on the integers 0..25
   (egobox's mixed-integer tutorial: 3 initial points, then 20 iterations), 20 seeds, for
   krigopt (`type = "integer"`, through `serve` and the Python client's `minimize`), egobox's
   Egor with `XType.INT` and Optuna TPE with `suggest_int`. The best integer is x = 19
   (f = -15.1216); x = 18 (f = -14.4320) is the runner-up.
2. Log scale: f(a, b) = (log10 a + 2.5)^2 + (log10 b - 0.5)^2 on [1e-4, 10]^2 (the good region
   spans decades), 20 seeds, budget 40: krigopt with `scale = "log"` against the same run on
   the linear scale; evaluations until f < 0.01 (i.e. both inputs within ~7% of their optimum).

Usage: /work/venv-peers/bin/python bench/mixed/run.py [--seeds 20] [--krigopt PATH]
Prints the tables and writes them to bench/mixed/results.md.
"""

import argparse
import math
import os
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "clients", "python"))
import krigopt_client  # noqa: E402


def xsinx(x):
    return (x - 3.5) * math.sin((x - 3.5) / math.pi)


BEST_X, RUNNER_UP = 19, 18


def first_at(xs):
    """The evaluation (1-based) that first hit the optimum; 24 (past the budget) if none."""
    return next((i + 1 for i, x in enumerate(xs) if x == BEST_X), 24)


def krigopt_xsinx(seed, binary):
    r = krigopt_client.minimize(
        lambda p: xsinx(p["x"]),
        {"x": {"type": "integer", "lower": 0, "upper": 25}},
        budget=23, seed=seed, binary=binary, args=["--initial", "3"])
    return r.x[0], r.y, first_at([t[1]["x"] for t in r.trials])


def egobox_xsinx(seed):
    import egobox as egx
    import numpy as np

    def f(x):
        x = np.atleast_2d(x)
        return np.array([[xsinx(v)] for v in x[:, 0]])

    egor = egx.Egor([egx.XSpec(egx.XType.INT, [0, 25])], n_doe=3, seed=seed)
    res = egor.minimize(f, max_iters=20)
    return (float(res.x_opt[0]), float(res.y_opt[0]),
            first_at([float(v) for v in res.x_doe[:, 0]]))


def optuna_xsinx(seed):
    import optuna
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=seed))
    study.optimize(lambda t: xsinx(t.suggest_int("x", 0, 25)), n_trials=23)
    return (float(study.best_params["x"]), float(study.best_value),
            first_at([float(t.params["x"]) for t in study.trials]))


def logf(a, b):
    return (math.log10(a) + 2.5) ** 2 + (math.log10(b) - 0.5) ** 2


def krigopt_log(seed, binary, scale):
    spec = {"lower": 1e-4, "upper": 10.0}
    if scale == "log":
        spec["scale"] = "log"
    r = krigopt_client.minimize(lambda p: logf(p["a"], p["b"]), {"a": spec, "b": spec},
                                budget=40, seed=seed, binary=binary)
    reached = next((i + 1 for i, (_, _, y) in enumerate(r.trials)
                    if y is not None and y < 0.01), None)
    return reached, r.y


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--krigopt", default=os.path.join(ROOT, "target", "release", "krigopt"))
    args = ap.parse_args()
    seeds = range(1, args.seeds + 1)
    out = []

    out.append(f"### Integer: xsinx on 0..25, 3 initial points + 20, {args.seeds} seeds\n")
    out.append("| method | median best x | seeds at x = 19 (the optimum) | seeds at 18 or 19 | "
               "median evaluations to x = 19 | mean | wall time (s, all seeds) |")
    out.append("|---|--:|--:|--:|--:|--:|--:|")
    runs = [("krigopt (type = integer)", lambda s: krigopt_xsinx(s, args.krigopt))]
    try:
        import egobox  # noqa: F401
        runs.append(("egobox 1.0 Egor (XType.INT)", egobox_xsinx))
    except ImportError:
        print("egobox not installed: skipped", file=sys.stderr)
    try:
        import optuna  # noqa: F401
        runs.append(("Optuna TPE (suggest_int)", optuna_xsinx))
    except ImportError:
        print("optuna not installed: skipped", file=sys.stderr)
    for name, run in runs:
        t0 = time.perf_counter()
        res = [run(s) for s in seeds]
        wall = time.perf_counter() - t0
        xs = [r[0] for r in res]
        hits = [r[2] for r in res]
        out.append(f"| {name} | {statistics.median(xs):g} | "
                   f"{sum(1 for x in xs if x == BEST_X)}/{len(xs)} | "
                   f"{sum(1 for x in xs if x in (BEST_X, RUNNER_UP))}/{len(xs)} | "
                   f"{statistics.median(hits):g} | {statistics.mean(hits):.1f} | {wall:.1f} |")
        print(out[-1], file=sys.stderr)

    out.append(f"\n### Log scale: (log10 a + 2.5)^2 + (log10 b - 0.5)^2 on [1e-4, 10]^2, "
               f"budget 40, {args.seeds} seeds\n")
    out.append("| krigopt | seeds reaching f < 0.01 | median evaluations to f < 0.01 "
               "(unreached = 41) | median best f |")
    out.append("|---|--:|--:|--:|")
    for scale in ("log", "linear"):
        res = [krigopt_log(s, args.krigopt, scale) for s in seeds]
        reached = [n for n, _ in res if n is not None]
        evals = [n if n is not None else 41 for n, _ in res]
        out.append(f"| scale = {scale} | {len(reached)}/{len(res)} | "
                   f"{statistics.median(evals):g} | {statistics.median([y for _, y in res]):.3g} |")
        print(out[-1], file=sys.stderr)

    text = "\n".join(out) + "\n"
    print(text)
    with open(os.path.join(HERE, "results.md"), "w", encoding="utf-8") as fh:
        fh.write(text)


if __name__ == "__main__":
    main()
