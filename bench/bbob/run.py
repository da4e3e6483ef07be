#!/usr/bin/env python3
"""COCO/BBOB benchmark: krigopt (through `krigopt serve` and the Python client) against egobox's
Egor, pySOT DYCORS, Optuna TPE and random search (docs/benchmarks.md, "COCO/BBOB").

    /work/venv-peers/bin/python bench/bbob/run.py                 # run what is not cached, report
    /work/venv-peers/bin/python bench/bbob/run.py --only krigopt  # rerun krigopt, cached peers
    /work/venv-peers/bin/python bench/bbob/run.py --only krigopt --krigopt PATH --label new

Runs are cached per method in bench/bbob/results/METHOD.csv (results.py); a run already there
is reused unless --rerun (or --only) says otherwise. The report (Markdown tables) goes to stdout
and to RESULTS/report.md, the ECDF plots to RESULTS/ecdf_*.svg.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Dict, List, Sequence

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import methods  # noqa: E402
import problems  # noqa: E402
import results  # noqa: E402
import score  # noqa: E402
from problems import Key  # noqa: E402

PEERS = ("egobox", "pysot", "optuna", "random")


def int_list(text: str) -> List[int]:
    """`2,5,10` or `3-7` or a mix (`1-5,8`)."""
    out: List[int] = []
    for part in filter(None, text.split(",")):
        lo, sep, hi = part.partition("-")
        try:
            out += list(range(int(lo), int(hi) + 1)) if sep else [int(lo)]
        except ValueError:
            raise argparse.ArgumentTypeError(f"{part!r} is not an integer or a range A-B")
    return sorted(set(out))


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--methods", default="krigopt," + ",".join(PEERS),
                    help="methods to run (when not cached) and report (default: all five)")
    ap.add_argument("--only", metavar="METHOD",
                    help="rerun just METHOD on all its problems; the others come from the cache")
    ap.add_argument("--rerun", action="store_true", help="ignore the cache of the methods run")
    ap.add_argument("--no-run", action="store_true", help="report from the cache only")
    ap.add_argument("--functions", type=int_list, default=list(problems.FUNCTIONS))
    ap.add_argument("--instances", type=int_list, default=list(problems.INSTANCES))
    ap.add_argument("--dims", type=int_list, default=list(problems.DIMENSIONS))
    ap.add_argument("--egobox-dims", type=int_list, default=[2, 5],
                    help="egobox is slow: the dimensions it runs on (default 2,5)")
    ap.add_argument("--egobox-instances", type=int_list, default=list(problems.INSTANCES))
    ap.add_argument("--krigopt", default=methods.DEFAULT_KRIGOPT,
                    help="the krigopt binary (default: this worktree's target/release/krigopt)")
    ap.add_argument("--krigopt-args", default="", metavar="ARGS",
                    help="extra `krigopt serve` flags for krigopt's runs (e.g. \"--strategy ei\"); "
                         "give them a --label of their own so the default's cache stays")
    ap.add_argument("--label", default="krigopt",
                    help="name of the krigopt results (cache file and column); another label "
                         "keeps the committed baseline and reports the new binary in its place")
    ap.add_argument("--results", default=os.path.join(HERE, "results"),
                    help="cache and report folder (default bench/bbob/results)")
    ap.add_argument("--png", action="store_true", help="also write the plots as PNG")
    args = ap.parse_args(argv)
    args.methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    for m in args.methods + ([args.only] if args.only else []):
        if m not in methods.METHODS:
            ap.error(f"unknown method {m!r}; known: {', '.join(methods.METHODS)}")
    # Checked before any run: a problem the suite lacks would fail inside cocoex, mid-way.
    ranges = f"{problems.FUNCTIONS[0]}-{problems.FUNCTIONS[-1]}"
    spans = f"{problems.SUITE_INSTANCES[0]}-{problems.SUITE_INSTANCES[-1]}"
    dims = "d = " + ", ".join(map(str, problems.SUITE_DIMENSIONS))
    for flag, given, known, holds in (
            ("--functions", args.functions, problems.FUNCTIONS, ranges),
            ("--instances", args.instances, problems.SUITE_INSTANCES, spans),
            ("--egobox-instances", args.egobox_instances, problems.SUITE_INSTANCES, spans),
            ("--dims", args.dims, problems.SUITE_DIMENSIONS, dims),
            ("--egobox-dims", args.egobox_dims, problems.SUITE_DIMENSIONS, dims)):
        outside = [v for v in given if v not in known]
        if outside:
            ap.error(f"{flag}: {', '.join(map(str, outside))} not in the bbob suite, which "
                     f"holds {holds}")
    return args


def method_keys(args: argparse.Namespace, method: str) -> List[Key]:
    if method == "egobox":
        dims = [d for d in args.dims if d in args.egobox_dims]
        inst = [i for i in args.instances if i in args.egobox_instances]
        return problems.keys(args.functions, inst, dims)
    return problems.keys(args.functions, args.instances, args.dims)


def run_method(args: argparse.Namespace, method: str, label: str,
               rerun: bool) -> Dict[Key, results.Record]:
    """Runs `method` on its problems that are not cached (all of them when `rerun`), saving
    after every run so that an interrupted benchmark loses at most one run."""
    cached = results.load(args.results, label)
    opts = {"krigopt": args.krigopt, "krigopt_args": args.krigopt_args}
    version = methods.version(method, opts)
    todo = [k for k in method_keys(args, method) if rerun or k not in cached]
    if not todo:
        return cached
    print(f"[{label}] {len(todo)} runs ({version})", file=sys.stderr, flush=True)
    start = time.perf_counter()
    fopt_cache: Dict[Key, float] = {}
    for n, key in enumerate(todo, start=1):
        fopt = fopt_cache.setdefault(key, problems.f_opt(key))
        run = methods.METHODS[method](key, opts)
        trace = results.improvements(run.values)
        cached[key] = results.Record(
            method=label, key=key, seed=key.seed, budget=key.budget, evaluations=run.evaluations,
            wall_s=run.wall_s, cpu_s=run.cpu_s, f_opt=fopt, version=version, trace=trace)
        results.save(args.results, label, cached)
        best = trace[-1][1] if trace else float("nan")
        print(f"[{label}] {n}/{len(todo)} f{key.fid} i{key.iid} d{key.dim}: "
              f"df={best - fopt:.3g} ecdf={score.run_score(cached[key]):.3f} "
              f"evals={run.evaluations} {run.wall_s:.2f}s cpu {run.cpu_s:.2f}s "
              f"(elapsed {time.perf_counter() - start:.0f}s)", file=sys.stderr, flush=True)
    return cached


def report(args: argparse.Namespace, runs: Dict[str, Dict[Key, results.Record]]) -> str:
    """The Markdown report: one section on the full problem set (without egobox), one on the
    egobox subset with every method, then the loss tables and wall times."""
    from plot import ecdf_figure

    base = args.label
    order = [base, "krigopt"] + list(PEERS)
    shown = sorted((m for m in runs if runs[m]), key=lambda m: order.index(m) if m in order
                   else len(order))
    full = problems.keys(args.functions, args.instances, args.dims)
    out: List[str] = []

    def complete(ms: Sequence[str], keys: Sequence[Key]) -> List[str]:
        return [m for m in ms if all(k in runs[m] for k in keys)]

    def section(title: str, ms: List[str], keys: List[Key], plot_name: str) -> None:
        if base not in ms or not keys:
            return
        out.append(f"### {title}\n")
        out.append(f"{len(keys)} problems ({problems.describe(keys)}), budget 30·d. ECDF at "
                   "the budget: the mean fraction of the 51 targets reached.\n")
        out.append(score.score_table(runs, ms, keys, base=base) + "\n")
        out.append("Wall time (whole optimizer run, objective included):\n")
        out.append(score.time_table(runs, ms, keys, base=base) + "\n")
        out.append(score.overrun_note(runs, ms, keys) + ".\n")
        stem = plot_name if base == "krigopt" else f"{plot_name}-{base}"
        paths = [os.path.join(args.results, f"{stem}.svg")]
        if args.png:
            paths.append(os.path.join(args.results, f"{stem}.png"))
        ecdf_figure(runs, ms, keys, f"BBOB, {title}", paths, base=base)
        out.append(f"ECDF plot: `{os.path.relpath(paths[0], methods.ROOT)}`.\n")

    cheap = complete([m for m in shown if m != "egobox"], full)
    section(f"all problems, {len(cheap)} methods (egobox not run on all)", cheap, full, "ecdf_all")

    if "egobox" in runs and runs["egobox"]:
        sub = [k for k in full if k in runs["egobox"]]
        every = complete(shown, sub)
        section("the egobox subset, every method", every, sub, "ecdf_egobox_subset")
        if base in every:
            out.append("### Where krigopt is below egobox (egobox subset)\n")
            out.append(score.gap_table(runs, "egobox", sub, base=base) + "\n")
    if "pysot" in cheap and base in cheap:
        out.append("### Where krigopt is below pySOT (all problems)\n")
        out.append(score.gap_table(runs, "pysot", full, base=base) + "\n")
    if base in cheap:
        out.append("### ECDF per function and dimension (egobox where it ran)\n")
        out.append(score.function_dim_table(runs, shown, full) + "\n")
        out.append("### Median final f - f_opt per function and dimension (over the instances)\n")
        out.append(score.function_dim_table(runs, shown, full, cell="delta") + "\n")
    versions = sorted({f"{m}: {r.version}" for m in shown for r in runs[m].values()})
    out.append("Versions: " + "; ".join(versions) + ".\n")
    return "\n".join(out)


def main(argv: Sequence[str]) -> int:
    args = parse_args(argv)
    if args.only:
        run_set = [args.only]
        report_set = list(dict.fromkeys([args.only] + args.methods))
    else:
        run_set = [] if args.no_run else list(args.methods)
        report_set = list(args.methods)
    # Cheap methods first, so that their tables exist while egobox is still running.
    run_set.sort(key=lambda m: m == "egobox")
    runs: Dict[str, Dict[Key, results.Record]] = {}
    for m in report_set:
        label = args.label if m == "krigopt" else m
        if m in run_set:
            runs[label] = run_method(args, m, label, rerun=args.rerun or m == args.only)
        else:
            runs[label] = results.load(args.results, label)
    if args.label != "krigopt" and "krigopt" in report_set:
        # A new engine build under its own label is reported beside the committed baseline.
        runs["krigopt"] = results.load(args.results, "krigopt")
    text = report(args, runs)
    print(text)
    with open(os.path.join(args.results, "report.md" if args.label == "krigopt"
                           else f"report-{args.label}.md"), "w") as fh:
        fh.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
