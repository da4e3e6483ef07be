"""One krigopt run on one BBOB problem, trial by trial, with the strategy's own account of it.

    /work/venv-peers/bin/python bench/bbob/trace_run.py FID IID DIM [--krigopt PATH] [--csv OUT]
        [-- EXTRA SERVE FLAGS]

The run is the benchmark's own (`methods.run_krigopt`'s problem, seed, budget and box; `serve`
driven through the Python client, asked one point at a time), with `--out` added so that
`serve` writes its journal. Each row joins a trial's f − f_opt and best-so-far gap with the
diagnostics the candidate strategy records for it: the weight of the step, the step scale,
the local phase's trust radius (local steps only), ln EI (late-phase steps only), the cycle,
the correlation family and theta. A per-problem score says that a run lost targets; this says
at which trial and in which phase, which is where a change to the strategy starts.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import tempfile
from typing import Dict, Iterable, List, Optional

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import methods  # noqa: E402
import problems  # noqa: E402
from problems import Key  # noqa: E402

COLUMNS = ["trial", "origin", "gap", "best_gap", "weight", "step_scale", "local_radius",
           "late_log_ei", "cycle", "correlation", "theta"]


def rows_from_journal(lines: Iterable[str], f_opt: float) -> List[Dict[str, object]]:
    """The trace rows of a `serve` journal (JSON lines): one per told trial, in trial order.

    Lines that are not a told trial (the header, the recommendation, re-evaluations: no
    `origin`) are skipped; a trial without diagnostics (the initial design) or without a value
    (a failure) leaves those cells None.
    """
    rows = []
    for line in lines:
        line = line.strip()
        if not line:
            continue
        record = json.loads(line)
        if "trial" not in record or "origin" not in record:
            continue
        diag = record.get("diagnostics") or {}
        y, best = record.get("y"), record.get("best_y")
        rows.append({
            "trial": record["trial"],
            "origin": record["origin"],
            "gap": None if y is None else y - f_opt,
            "best_gap": None if best is None else best - f_opt,
            "weight": diag.get("weight"),
            "step_scale": diag.get("sigma_scale"),
            "local_radius": diag.get("local_radius"),
            "late_log_ei": diag.get("late_log_ei"),
            "cycle": diag.get("cycle"),
            "correlation": diag.get("correlation"),
            "theta": diag.get("theta"),
        })
    rows.sort(key=lambda r: r["trial"])
    return rows


def format_row(row: Dict[str, object]) -> str:
    """One row as a fixed-width line (blank cells where the trial has no such value)."""
    def num(v: Optional[float], fmt: str) -> str:
        return "" if v is None else format(v, fmt)
    theta = row["theta"]
    return (f"{row['trial']:>4} {row['origin']:<9} {num(row['gap'], '10.3e'):>10} "
            f"{num(row['best_gap'], '9.2e'):>9} {num(row['weight'], '4.2f'):>4} "
            f"{num(row['step_scale'], '8.5f'):>8} {num(row['local_radius'], '8.2e'):>8} "
            f"{num(row['late_log_ei'], '7.2f'):>7} "
            f"{'' if row['cycle'] is None else row['cycle']:>3} "
            f"{row['correlation'] or '':<9} "
            + ("" if not theta else " ".join(format(t, ".3g") for t in theta)))


HEADER = (f"{'trial':>4} {'origin':<9} {'f-f_opt':>10} {'best':>9} {'w':>4} {'scale':>8} "
          f"{'radius':>8} {'ln EI':>7} {'cyc':>3} {'corr':<9} theta")


def run(key: Key, f_opt: float, binary: str, extra: List[str]) -> List[Dict[str, object]]:
    """The benchmark's run of krigopt on `key` (optimum `f_opt`), with its journal read
    back."""
    from krigopt_client import Client

    with tempfile.TemporaryDirectory(prefix="bbob-trace-") as tmp:
        space = methods.write_space(key, tmp)
        out = os.path.join(tmp, "out")
        args = ["--space", space, "--budget", str(key.budget), "--seed", str(key.seed),
                "--out", out] + extra
        problem = problems.problem(key)
        with Client.start(args, binary=binary, cwd=tmp) as k:
            k.initialize()
            while True:
                batch = k.ask(1)
                for t in batch.trials:
                    k.tell(t, float(problem(t.x)))
                if batch.done:
                    break
            status = k.close()
        if status != 0:
            raise RuntimeError(f"{key}: krigopt serve exited with status {status}")
        with open(os.path.join(out, "journal.jsonl")) as fh:
            return rows_from_journal(fh, f_opt)


def main(argv: Optional[List[str]] = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    extra: List[str] = []
    if "--" in argv:
        cut = argv.index("--")
        argv, extra = argv[:cut], argv[cut + 1:]
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("fid", type=int, help="BBOB function, 1-24")
    parser.add_argument("iid", type=int, help="instance, as the benchmark numbers them")
    parser.add_argument("dim", type=int, help="dimension")
    parser.add_argument("--krigopt", default=os.path.join(HERE, "..", "..", "target", "release",
                                                          "krigopt"),
                        help="the krigopt binary (default: target/release/krigopt)")
    parser.add_argument("--csv", help="also write the rows to this CSV file")
    a = parser.parse_args(argv)
    # Checked before the run, as run.py does: cocoex would fail mid-way.
    for name, value, known in (("FID", a.fid, problems.FUNCTIONS),
                               ("IID", a.iid, problems.SUITE_INSTANCES),
                               ("DIM", a.dim, problems.SUITE_DIMENSIONS)):
        if value not in known:
            parser.error(f"{name} {value} is not in the bbob suite, which holds "
                         f"{', '.join(map(str, known))}")
    key = Key(a.fid, a.iid, a.dim)
    # cocoex gives f_opt only through a file written in a scratch directory: asked once.
    f_opt = problems.f_opt(key)
    rows = run(key, f_opt, a.krigopt, extra)
    print(f"{key}: f_opt {f_opt!r}, budget {key.budget}, seed {key.seed}")
    print(HEADER)
    for r in rows:
        print(format_row(r))
    if a.csv:
        with open(a.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=COLUMNS)
            w.writeheader()
            for r in rows:
                w.writerow({**r, "theta": " ".join(repr(t) for t in (r["theta"] or []))})
    return 0


if __name__ == "__main__":
    sys.exit(main())
