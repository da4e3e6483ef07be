#!/usr/bin/env python3
"""The noise benchmarks of issue 16 (docs/benchmarks.md, "Noise").

1. branin: the built-in branin with Gaussian noise of sd SIGMA per evaluation
   (`--builtin branin --set noise_sd=SIGMA`, seeded by the evaluation's seed; the built-in
   returns the noise-free value as the output `y_true`), `--repeats 3`, a budget of BUDGET
   trials, seeds 1..N, with the strategies' noise model `jitter` (the default preset's for
   single draws), `dace` and `replicates` (the default for these means of 3 draws). For each
   run: the true (noise-free) branin value at `best_observed`
   (summary.best) and at `best_predicted` (the evaluated point with the lowest kriging mean),
   their medians, and in how many runs best_predicted is truly better / equal / worse.
   branin's minimum is 0.397887.

2. microgrid: `--repeats 3 --budget 500 --nugget replicates` against `--repeats 10 --budget 150`
   (the paper's protocol), once with `--nugget jitter` and once with `--nugget replicates`:
   1500 simulations each, `--workers 2`, every recommendation re-evaluated with 100 fresh seeds
   (`--reevaluate-best 100`); the mean J of the 100 re-evaluations per run, and the wall time.
   Runs are alternated seed by seed, so a cut-short benchmark has all three sides on the same
   seeds; finished run folders are reused, so the command can be run again to complete it.

Usage:
  python3 bench/noise/run.py branin [--seeds 30] [--sigma 3] [--budget 60]
  python3 bench/noise/run.py microgrid [--seeds 30] [--first-seed 1] [--until HH:MM]
Folders under bench/noise/runs/ (not committed); the tables are printed.
"""

import argparse
import csv
import datetime
import json
import os
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
RUNS = os.path.join(HERE, "runs")
BIN = os.environ.get("KRIGOPT_BIN") or os.path.join(ROOT, "target", "release", "krigopt")


def run(args, out):
    """Runs krigopt into `out` unless a finished run is there; returns (summary, wall s)."""
    summary = os.path.join(out, "summary.json")
    timing = os.path.join(out, "bench_wall_time")
    if os.path.exists(summary) and os.path.exists(timing):
        with open(summary) as f, open(timing) as t:
            return json.load(f), float(t.read())
    if os.path.exists(out):
        subprocess.run(["rm", "-rf", out], check=True)
    t0 = time.time()
    p = subprocess.run([BIN, "run", *args, "--out", out, "--quiet", "--no-trace"],
                       stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wall = time.time() - t0
    if p.returncode != 0:
        sys.exit(f"krigopt run {' '.join(args)} failed ({p.returncode}):\n{p.stderr}")
    with open(timing, "w") as t:
        t.write(str(wall))
    with open(summary) as f:
        return json.load(f), wall


def true_value(out, trial):
    """y_true of `trial` from the run's trials.csv (the built-in's noise-free output)."""
    with open(os.path.join(out, "trials.csv")) as f:
        for row in csv.DictReader(f):
            if int(row["trial"]) == trial:
                return float(row["y_true"])
    raise KeyError(trial)


def branin(a):
    # Every model named: with --repeats 3 of a stochastic evaluator the run's default is
    # `replicates`; `jitter` is the default preset's model for single draws.
    modes = ["jitter", "dace", "replicates"]
    rows = {m: [] for m in modes}
    t0 = time.time()
    for seed in range(1, a.seeds + 1):
        for m in modes:
            out = os.path.join(RUNS, f"branin-s{a.sigma:g}-b{a.budget}-{m}-seed{seed}")
            args = ["--builtin", "branin", "--set", f"noise_sd={a.sigma}", "--repeats", "3",
                    "--budget", str(a.budget), "--seed", str(seed), "--workers", "1"]
            args += ["--nugget", m]
            s, _ = run(args, out)
            observed = s["best"]["outputs"]["y_true"]
            predicted = true_value(out, s["best_predicted"]["trial"])
            rows[m].append((observed, predicted))
    print(f"\nbranin + N(0, {a.sigma}^2) noise, --repeats 3, budget {a.budget} trials "
          f"({3 * a.budget} evaluations), seeds 1-{a.seeds} ({time.time() - t0:.0f} s)\n")
    print("| noise model in the search | true f at best_observed, median [q1, q3] "
          "| true f at best_predicted, median [q1, q3] | predicted better / equal / worse |")
    print("|---|---|---|---|")
    for m in modes:
        obs = [r[0] for r in rows[m]]
        pre = [r[1] for r in rows[m]]
        better = sum(p < o for o, p in rows[m])
        equal = sum(p == o for o, p in rows[m])
        print(f"| {m} | {fmt(obs)} | {fmt(pre)} | {better} / {equal} / "
              f"{len(obs) - better - equal} |")
    for m in ["jitter", "dace"]:
        pairs = list(zip(rows["replicates"], rows[m]))
        wins = sum(r[1] < o[1] for r, o in pairs)
        ties = sum(r[1] == o[1] for r, o in pairs)
        print(f"\nreplicates against {m}, true f at best_predicted, paired by seed: lower on "
              f"{wins}, equal on {ties}, higher on {len(pairs) - wins - ties} of {len(pairs)}")


def fmt(v):
    q = statistics.quantiles(v, n=4) if len(v) > 1 else [v[0]] * 3
    return f"{statistics.median(v):.4g} [{q[0]:.4g}, {q[2]:.4g}]"


def microgrid(a):
    sides = {
        "repeats 3, budget 500, --nugget replicates":
            ["--repeats", "3", "--budget", "500", "--nugget", "replicates"],
        "repeats 10, budget 150, --nugget jitter":
            ["--repeats", "10", "--budget", "150", "--nugget", "jitter"],
        "repeats 10, budget 150, --nugget replicates":
            ["--repeats", "10", "--budget", "150", "--nugget", "replicates"],
    }
    until = None
    if a.until:
        h, m = map(int, a.until.split(":"))
        now = datetime.datetime.now(datetime.timezone.utc)
        until = now.replace(hour=h, minute=m, second=0, microsecond=0)
    res = {k: [] for k in sides}
    for seed in range(a.first_seed, a.first_seed + a.seeds):
        if until and datetime.datetime.now(datetime.timezone.utc) >= until:
            print(f"stopped at --until {a.until} before seed {seed}", file=sys.stderr)
            break
        for k, extra in sides.items():
            tag = ("r3b500" if "500" in k else "r10b150") + ("-rep" if "10," in k and
                                                             "replicates" in k else "")
            out = os.path.join(RUNS, f"microgrid-{tag}-seed{seed}")
            s, wall = run(["--plugin", "microgrid", "--workers", "2", "--seed", str(seed),
                           "--reevaluate-best", "100", *extra], out)
            r = s["reevaluation"]
            res[k].append((seed, r["mean"], r["std"], s["best"]["y"], wall,
                           r["recommended_by"]))
            print(f"seed {seed} {tag}: re-evaluated J {r['mean']:.6g} (sd {r['std']:.3g}, "
                  f"{r['recommended_by']}), best observed {s['best']['y']:.6g}, "
                  f"{wall:.0f} s", file=sys.stderr, flush=True)
    n = min(len(v) for v in res.values())
    print(f"\nmicrogrid (FOPID, the plugin's defaults), 1500 simulations per run, --workers 2, "
          f"seeds {a.first_seed}-{a.first_seed + n - 1} ({n} runs per side)\n")
    print("| protocol | re-evaluated J of the recommendation (mean of 100 fresh seeds), median "
          "[q1, q3] | its mean over the runs | worst run | best observed J, median "
          "| wall time per run, median |")
    print("|---|---|---|---|---|---|")
    for k, v in res.items():
        v = v[:n]
        j = [r[1] for r in v]
        print(f"| {k} | {fmt(j)} | {statistics.mean(j):.4g} | {max(j):.4g} | "
              f"{statistics.median([r[3] for r in v]):.4g} | "
              f"{statistics.median([r[4] for r in v]):.1f} s |")
    if n:
        cols = [[r[1] for r in v[:n]] for v in res.values()]
        names = list(res)
        for j in (1, 2):
            wins = sum(x < y for x, y in zip(cols[0], cols[j]))
            print(f"\n{names[0]}: lower re-evaluated J than {names[j]} on {wins} of {n} "
                  f"seeds (paired by seed)")


def main():
    p = argparse.ArgumentParser()
    p.add_argument("which", choices=["branin", "microgrid"])
    p.add_argument("--seeds", type=int, default=30)
    p.add_argument("--first-seed", type=int, default=1)
    p.add_argument("--sigma", type=float, default=3.0)
    p.add_argument("--budget", type=int, default=60)
    p.add_argument("--until", help="UTC time HH:MM after which no new seed is started")
    a = p.parse_args()
    os.makedirs(RUNS, exist_ok=True)
    branin(a) if a.which == "branin" else microgrid(a)


if __name__ == "__main__":
    main()
