#!/usr/bin/env python3
"""The microgrid's ISE–ISDCO front against the paper's w = 0.7 optimum (issue 15;
docs/microgrid.md, "The ISE–ISDCO front").

Pan & Das's cost (eq. 9) is a weighted sum, J = w·ISE + ((1−w)/K_n)·ISDCO with w = 0.7 and
K_n = 1e4; the plugin's outputs `ise` and `isu` are the two integrals (ISDCO = `isu`), so
J = 0.7·ise + 3e-5·isu exactly. For each controller (PID, FOPID) this script runs

- krigopt with `objectives = ["ise", "isu"]` and the constraint `unstable <= 0` (an unstable
  controller's integrals are truncated at the blow-up and would look good), the paper's budget
  of 150 evaluations of 10 realizations each, seeds 1..S; the union of their fronts is "the
  front";
- krigopt on J (the single-objective run of the reproduction's default row), same budget and
  seeds; its best trial is "the w = 0.7 optimum".

Then it re-evaluates the w = 0.7 optimum and the front's member of least J on 50 common
realizations (`krigopt eval --seed 999 --trial 0 --repeats 50`, the same noise for both) and
says whether the optimum lies on or behind the front within the noise (the standard error of
the paired J difference). Writes bench/multiobjective/microgrid_front.md and
docs/figures/microgrid-front-{pid,fopid}.svg.

Usage: /work/venv-peers/bin/python bench/multiobjective/microgrid_front.py
       [--seeds 3] [--budget 150] [--repeats 10] [--krigopt target/release/krigopt]
       [--plugin target/release/libkrigopt_microgrid.so]
"""

import argparse
import csv
import json
import math
import os
import subprocess
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
W, KN = 0.7, 1e4


def j_of(ise, isu):
    return W * ise + (1 - W) / KN * isu


def run(binary, plugin, controller, seed, budget, repeats, out, config=None, strategy=None):
    cmd = [binary, "run", "--plugin", plugin, "--set", f"controller={controller}",
           "--budget", str(budget), "--repeats", str(repeats), "--seed", str(seed),
           "--out", out, "--quiet"]
    if config:
        cmd += ["--config", config]
    if strategy:
        cmd += ["--strategy", strategy]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    with open(os.path.join(out, "summary.json")) as f:
        summary = json.load(f)
    rows = []
    with open(os.path.join(out, "trials.csv")) as f:
        for r in csv.DictReader(f):
            if r["status"] == "ok" and r.get("unstable", "0") in ("0", "0.0"):
                # trials.csv writes the first objective as `y`.
                if "ise" not in r:
                    r["ise"] = r["y"]
                rows.append(r)
    return summary, rows


def evaluate(binary, plugin, controller, x, repeats=50):
    out = subprocess.run([binary, "eval", "--plugin", plugin, "--set", f"controller={controller}",
                          "--x", ",".join(repr(v) for v in x), "--seed", "999", "--trial", "0",
                          "--repeats", str(repeats)], check=True, capture_output=True, text=True)
    doc = json.loads(out.stdout)
    reps = [(r["outputs"]["ise"], r["outputs"]["isu"]) for r in doc["replicates"]]
    return reps


def non_dominated(points):
    return [p for p in points
            if not any(q[0] <= p[0] and q[1] <= p[1] and (q[0] < p[0] or q[1] < p[1])
                       for q in points)]


def mean(v):
    return sum(v) / len(v)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--budget", type=int, default=150)
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--krigopt", default=os.path.join(ROOT, "target", "release", "krigopt"))
    ap.add_argument("--plugin", default=os.path.join(ROOT, "target", "release",
                                                     "libkrigopt_microgrid.so"))
    ap.add_argument("--mo-strategy", default=None,
                    help="--strategy for the multi-objective runs (default: krigopt's own)")
    ap.add_argument("--out-dir", default=None,
                    help="write the table and figures here instead of the repository")
    args = ap.parse_args()
    md_path = os.path.join(args.out_dir or HERE, "microgrid_front.md")
    fig_dir = args.out_dir or os.path.join(ROOT, "docs", "figures")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lines = ["# The ISE–ISDCO front against the w = 0.7 optimum", "",
             f"`bench/multiobjective/microgrid_front.py --seeds {args.seeds} --budget "
             f"{args.budget} --repeats {args.repeats}"
             + (f" --mo-strategy {args.mo_strategy}" if args.mo_strategy else "")
             + "`: objectives `ise`, `isu` (= ISDCO) with "
             "`unstable <= 0`; the w = 0.7 optimum is krigopt's best J over the same seeds. "
             "Re-evaluation: 50 common realizations (seed 999, trial 0).", "",
             "| controller | front points (union of seeds) | "
             "w = 0.7 optimum: ise, isu, J (50 realizations) | least-J front member: ise, isu, J | "
             "J(optimum) − J(front) ± s.e. | front members dominating the optimum |",
             "|---|---|---|---|---|---|"]
    os.makedirs(fig_dir, exist_ok=True)
    for controller in ["pid", "fopid"]:
        with tempfile.TemporaryDirectory() as tmp:
            cfg = os.path.join(tmp, "mo.toml")
            with open(cfg, "w") as f:
                f.write('[problem]\nobjectives = ["ise", "isu"]\n\n[[problem.constraints]]\n'
                        'output = "unstable"\nupper = 0\n')
            evaluated, front_rows, hvs, so_best = [], [], [], None
            for seed in range(1, args.seeds + 1):
                s, rows = run(args.krigopt, args.plugin, controller, seed, args.budget,
                              args.repeats, os.path.join(tmp, f"mo{seed}"), cfg,
                              args.mo_strategy)
                hvs.append(s["hypervolume"]["value"])
                for r in rows:
                    evaluated.append((float(r["ise"]), float(r["isu"])))
                on_front = {p["trial"] for p in s["pareto"]}
                front_rows += [r for r in rows if int(r["trial"]) in on_front]
                s1, _ = run(args.krigopt, args.plugin, controller, seed, args.budget,
                            args.repeats, os.path.join(tmp, f"so{seed}"))
                b = s1["best"]
                if so_best is None or b["y"] < so_best["y"]:
                    so_best = b
        pts = [(float(r["ise"]), float(r["isu"]), r) for r in front_rows]
        nd = non_dominated([(p[0], p[1]) for p in pts])
        front = sorted({(p[0], p[1]): p for p in pts if (p[0], p[1]) in nd}.values())
        # The front's member of least J (as evaluated in the run), then both re-evaluated.
        inputs = [k for k in front[0][2].keys() if k in so_best["params"]]
        best_front = min(front, key=lambda p: j_of(p[0], p[1]))
        x_front = [float(best_front[2][k]) for k in inputs]
        x_opt = [so_best["params"][k] for k in inputs]
        r_opt = evaluate(args.krigopt, args.plugin, controller, x_opt)
        r_front = evaluate(args.krigopt, args.plugin, controller, x_front)
        d = [j_of(*a) - j_of(*b) for a, b in zip(r_opt, r_front)]
        se = math.sqrt(sum((v - mean(d)) ** 2 for v in d) / (len(d) - 1) / len(d))
        o_ise, o_isu = mean([r[0] for r in r_opt]), mean([r[1] for r in r_opt])
        f_ise, f_isu = mean([r[0] for r in r_front]), mean([r[1] for r in r_front])
        so_pt = (so_best["outputs"]["ise"], so_best["outputs"]["isu"])
        dominating = sum(1 for p in front if p[0] <= so_pt[0] and p[1] <= so_pt[1])
        lines.append(
            f"| {controller.upper()} | {len(front)} | "
            f"{o_ise:.4g}, {o_isu:.4g}, {j_of(o_ise, o_isu):.4g} | "
            f"{f_ise:.4g}, {f_isu:.4g}, {j_of(f_ise, f_isu):.4g} | "
            f"{mean(d):+.2g} ± {se:.2g} | {dominating} of {len(front)} |")
        fig, ax = plt.subplots(figsize=(7, 5))
        ax.scatter([p[0] for p in evaluated], [p[1] for p in evaluated], s=6, c="#9aa4ad",
                   label=f"evaluated, stable ({len(evaluated)})")
        fx, fy = [p[0] for p in front], [p[1] for p in front]
        ax.step(fx, fy, where="post", c="#1f77b4")
        ax.scatter(fx, fy, s=22, c="#1f77b4", label=f"front (union of {args.seeds} seeds)")
        ax.scatter([so_pt[0]], [so_pt[1]], marker="*", s=220, c="#d62728", zorder=5,
                   label="w = 0.7 optimum (best J)")
        jstar = j_of(*so_pt)
        # Log axes: the front spans decades in ISE, and the w = 0.7 optimum sits at its
        # low-ISE end. The iso-J line 0.7·ise + 3e-5·isu = J* is a curve here.
        x_lo = min(fx + [so_pt[0]]) * 0.7
        x_hi = max(fx + [so_pt[0]]) * 1.5
        n = 400
        xs = [x_lo * (jstar / W / x_lo) ** (i / n) for i in range(n)]
        xs = [x for x in xs if x < jstar / W]
        ax.plot(xs, [(jstar - W * x) * KN / (1 - W) for x in xs], "--", c="#d62728", lw=1,
                label=f"J = {jstar:.4g} (0.7·ise + 3e-5·isu)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlim(x_lo, x_hi)
        ax.set_ylim(min(fy + [so_pt[1]]) * 0.8, max(fy + [so_pt[1]]) * 1.3)
        ax.set_xlabel("ISE = ∫Δf² dt (log)")
        ax.set_ylabel("ISDCO = ∫Δu² dt (isu, log)")
        ax.set_title(f"{controller.upper()}: the ISE–ISDCO front, {args.budget} evaluations × "
                     f"{args.repeats} realizations")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(os.path.join(fig_dir, f"microgrid-front-{controller}.svg"))
        plt.close(fig)
    text = "\n".join(lines)
    print(text)
    with open(md_path, "w") as f:
        f.write(text + "\n")


if __name__ == "__main__":
    main()
