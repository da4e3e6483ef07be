#!/usr/bin/env python3
"""`krigopt run --plugin microgrid --repeats 10` with the ABI 1.1 batch entry against the ABI 1.0
path, end to end, side by side in one run (docs/benchmarks.md, "The microgrid simulation").

The 1.0 path is the same binary and the same plugin file with the host switch
KRIGOPT_PLUGIN_ABI_MINOR=0 (docs/plugin-abi.md, "Host switch"): the plugin is loaded as ABI 1.0,
so each replicate is one `evaluate` call, spread over the workers; with the switch unset, a
trial's 10 replicates are one `evaluate_batch` call that the microgrid simulates in SIMD lanes.
Everything else (seed, trials, told values) is the same; the script checks that the two journals
hold the same values bit for bit.

The paths take turns within each round (the order flips every round, so a busy machine slows
them alike). Per evaluation (one realization):
  - wall: the command's wall time / evaluations (includes the optimizer's own work);
  - CPU: the command's user + system time / evaluations (less sensitive to other load);
  - eval: the journal's replicate wall times summed / evaluations (the evaluation alone; a
    batch's time is split evenly over its replicates).
Each row is the path's median over the rounds.

Usage: python3 bench/microgrid_batch/run.py [--bin target/release/krigopt] [--rounds 3]
       [--workers 1] [--scenario design|paper|both]
"""
import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

SCENARIOS = {
    # Only the initial design: evaluations dominate the wall time.
    "design": ["--budget", "40", "--initial", "40"],
    # The paper's protocol: 50 SLHD points, then 100 candidate-point steps.
    "paper": ["--budget", "150", "--initial", "50"],
}


def one_run(binary, plugin_dir, scenario, minor, workers, out):
    env = dict(os.environ)
    env["KRIGOPT_PLUGIN_PATH"] = str(plugin_dir)
    if minor is None:
        env.pop("KRIGOPT_PLUGIN_ABI_MINOR", None)
    else:
        env["KRIGOPT_PLUGIN_ABI_MINOR"] = str(minor)
    args = [str(binary), "run", "--plugin", "microgrid", "--repeats", "10", "--seed", "1",
            "--workers", str(workers), "--no-trace", "--quiet", "--progress", "never",
            "--out", str(out)] + SCENARIOS[scenario]
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    if p.returncode != 0:
        sys.exit(f"{' '.join(args)} failed ({p.returncode}):\n{p.stderr}")
    reps, values = [], {}
    for line in (out / "journal.jsonl").read_text().splitlines():
        r = json.loads(line)
        if r["kind"] == "replicate":
            reps.append(r["wall_time"])
        elif r["kind"] == "result":
            values[r["trial"]] = (r["x"], r["y"])
    return wall, cpu, reps, values


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default=str(ROOT / "target/release/krigopt"))
    ap.add_argument("--plugin-dir", default=None, help="default: the binary's folder")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--scenario", default="both", choices=["design", "paper", "both"])
    a = ap.parse_args()
    binary = Path(a.bin).resolve()
    plugin_dir = Path(a.plugin_dir).resolve() if a.plugin_dir else binary.parent
    if not (plugin_dir / "libkrigopt_microgrid.so").is_file():
        sys.exit(f"no libkrigopt_microgrid.so in {plugin_dir} "
                 "(cargo build --release -p krigopt-microgrid)")
    scenarios = ["design", "paper"] if a.scenario == "both" else [a.scenario]
    paths = [("ABI 1.1 (evaluate_batch)", None), ("ABI 1.0 (KRIGOPT_PLUGIN_ABI_MINOR=0)", 0)]
    tmp = Path(tempfile.mkdtemp(prefix="krigopt-batch-bench-"))
    try:
        print(f"krigopt run --plugin microgrid --repeats 10 --workers {a.workers}, "
              f"{a.rounds} rounds, binary {binary}")
        for sc in scenarios:
            res = {name: {"wall": [], "cpu": [], "eval": [], "n": 0} for name, _ in paths}
            ref_values = None
            for rnd in range(a.rounds):
                order = paths if rnd % 2 == 0 else paths[::-1]
                for name, minor in order:
                    out = tmp / f"{sc}-{rnd}-{minor}"
                    wall, cpu, reps, values = one_run(binary, plugin_dir, sc, minor, a.workers, out)
                    if ref_values is None:
                        ref_values = values
                    elif values != ref_values:
                        sys.exit(f"{sc}: {name} told other values than the first run")
                    n = len(reps)
                    res[name]["wall"].append(wall * 1e3 / n)
                    res[name]["cpu"].append(cpu * 1e3 / n)
                    res[name]["eval"].append(sum(reps) * 1e3 / n)
                    res[name]["n"] = n
                    shutil.rmtree(out, ignore_errors=True)
            print(f"\nscenario `{sc}` ({' '.join(SCENARIOS[sc])}), "
                  f"{res[paths[0][0]]['n']} evaluations per run:\n")
            print("| path | wall per evaluation (ms) | CPU per evaluation (ms) "
                  "| eval per evaluation (ms) |")
            print("|---|---|---|---|")
            med = {}
            for name, _ in paths:
                m = tuple(statistics.median(res[name][k]) for k in ("wall", "cpu", "eval"))
                med[name] = m
                print(f"| {name} | {m[0]:.3f} | {m[1]:.3f} | {m[2]:.3f} |")
            new, old = med[paths[0][0]], med[paths[1][0]]
            print("| ratio 1.0 / 1.1 | " + " | ".join(f"{o / n:.2f}×" for o, n in zip(old, new))
                  + " |")
            print("\n(journals of both paths identical: same trials, same values bit for bit)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
