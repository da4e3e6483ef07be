#!/usr/bin/env python3
"""Per-seed comparison of the microgrid's ISE–ISDCO front with the w = 0.7 optimum (issue 15;
docs/microgrid.md, "The ISE–ISDCO front"): for each seed, the multi-objective run's front
member of least J = 0.7·ise + 3e-5·isu against the same seed's single-objective run on J, both
re-evaluated on 50 common realizations (`krigopt eval --seed 999 --trial 0 --repeats 50`).
microgrid_front.py compares the union of three seeds' fronts with the best of three
single-objective runs, which mixes the re-evaluation's noise with the runs' spread; the
per-seed ratios show that spread.

Usage: /work/venv-peers/bin/python bench/multiobjective/microgrid_per_seed.py
       [--controller fopid] [--seeds 6] [--budget 150] [--so-budget 150]
       [--krigopt target/release/krigopt] [--plugin target/release/libkrigopt_microgrid.so]
       [--runs DIR] [-- EXTRA RUN FLAGS FOR THE MULTI-OBJECTIVE RUNS, e.g. --strategy candidate]
Runs are kept under --runs (default: a temporary directory) and reused when present.
"""

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
W, KN = 0.7, 1e4
MO_CONFIG = ('[problem]\nobjectives = ["ise", "isu"]\n\n[[problem.constraints]]\n'
             'output = "unstable"\nupper = 0\n')


def j_of(ise, isu):
    return W * ise + (1 - W) / KN * isu


def main():
    argv = sys.argv[1:]
    extra = []
    if "--" in argv:
        extra = argv[argv.index("--") + 1:]
        argv = argv[:argv.index("--")]
    ap = argparse.ArgumentParser()
    ap.add_argument("--controller", default="fopid")
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--budget", type=int, default=150)
    ap.add_argument("--so-budget", type=int, default=150)
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--krigopt", default=os.path.join(ROOT, "target", "release", "krigopt"))
    ap.add_argument("--plugin", default=os.path.join(ROOT, "target", "release",
                                                     "libkrigopt_microgrid.so"))
    ap.add_argument("--runs", default=None)
    args = ap.parse_args(argv)
    runs = args.runs or tempfile.mkdtemp(prefix="krigopt-front-")
    cfg = os.path.join(runs, "mo.toml")
    os.makedirs(runs, exist_ok=True)
    with open(cfg, "w") as f:
        f.write(MO_CONFIG)
    ctrl = args.controller

    def run(seed, mo):
        tag = "mo" if mo else "so"
        out = os.path.join(runs, f"{tag}-{ctrl}-{seed}")
        if not os.path.exists(os.path.join(out, "summary.json")):
            cmd = [args.krigopt, "run", "--plugin", args.plugin, "--set", f"controller={ctrl}",
                   "--budget", str(args.budget if mo else args.so_budget), "--repeats",
                   str(args.repeats), "--seed", str(seed), "--out", out, "--quiet"]
            if mo:
                cmd += ["--config", cfg] + extra
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        with open(os.path.join(out, "summary.json")) as f:
            return json.load(f)

    def reevaluate(x):
        out = subprocess.run([args.krigopt, "eval", "--plugin", args.plugin, "--set",
                              f"controller={ctrl}", "--x", ",".join(repr(v) for v in x),
                              "--seed", "999", "--trial", "0", "--repeats", "50"],
                             check=True, capture_output=True, text=True)
        doc = json.loads(out.stdout)
        return [j_of(r["outputs"]["ise"], r["outputs"]["isu"]) for r in doc["replicates"]]

    seeds = list(range(1, args.seeds + 1))

    def one(seed):
        mo = run(seed, True)
        member = min(mo["pareto"], key=lambda p: j_of(p["objectives"]["ise"],
                                                      p["objectives"]["isu"]))
        so = run(seed, False)
        return reevaluate(so["best"]["x"]), reevaluate(member["x"])

    with ThreadPoolExecutor(2) as ex:
        pairs = list(ex.map(one, seeds))
    mean = lambda v: sum(v) / len(v)
    print(f"{ctrl.upper()}: multi-objective {args.budget} evaluations "
          f"{' '.join(extra) or '(default strategy)'}, single-objective {args.so_budget}")
    print("| seed | J(optimum) | J(least-J front member) | front / optimum |")
    print("|---|---|---|---|")
    logs = []
    for seed, (so, mo) in zip(seeds, pairs):
        r = mean(mo) / mean(so)
        logs.append(math.log(r))
        print(f"| {seed} | {mean(so):.5g} | {mean(mo):.5g} | {r:.4f} |")
    mu = mean(logs)
    se = math.sqrt(sum((v - mu) ** 2 for v in logs) / max(1, len(logs) - 1) / len(logs))
    ratios = sorted(math.exp(v) for v in logs)
    print(f"geometric mean {math.exp(mu):.4f} (log s.e. {se:.3f}), median "
          f"{ratios[len(ratios) // 2]:.4f}, front at or below the optimum on "
          f"{sum(1 for v in ratios if v <= 1)} of {len(ratios)} seeds")
    for k in sorted({min(3, len(seeds)), len(seeds)}):
        io = min(range(k), key=lambda i: mean(pairs[i][0]))
        im = min(range(k), key=lambda i: mean(pairs[i][1]))
        d = [a - b for a, b in zip(pairs[io][0], pairs[im][1])]
        s = math.sqrt(sum((v - mean(d)) ** 2 for v in d) / (len(d) - 1) / len(d))
        jo = mean(pairs[io][0])
        print(f"seeds 1-{k}: best optimum {jo:.5g}, best front member {mean(pairs[im][1]):.5g}, "
              f"(J(optimum) - J(front)) / J(optimum) = {mean(d) / jo * 100:+.2f} % "
              f"± {s / jo * 100:.2f} %")


if __name__ == "__main__":
    main()
