"""COCO-style scoring: the fraction of targets reached, and the tables built from it.

The targets of a problem are f_opt + 10^k for the 51 exponents k = 2, 1.8, ..., -8 (the
"bbob" target set of COCO: Hansen et al., "COCO: Performance assessment", arXiv:1605.03560,
section 3). A run reaches a target when its best value within the evaluations considered is at
or below it. The ECDF value of a set of runs at a budget is the mean, over the runs, of the
fraction of their targets reached: each (problem, target) pair weighs the same.
"""

from __future__ import annotations

import statistics
from typing import Dict, List, Optional, Sequence

import numpy as np

from problems import GROUPS, NAMES, Key
from results import Record

TARGET_EXPONENTS = np.linspace(2.0, -8.0, 51)
TARGET_DELTAS = 10.0 ** TARGET_EXPONENTS


def fraction_reached(delta_f: float) -> float:
    """The fraction of the 51 targets that a best value f_opt + delta_f reaches."""
    if not delta_f == delta_f:  # NaN: nothing reached
        return 0.0
    return float(np.count_nonzero(max(delta_f, 0.0) <= TARGET_DELTAS)) / TARGET_DELTAS.size


def run_score(r: Record, evaluations: Optional[int] = None) -> float:
    """The fraction of targets a run reached within `evaluations` (default: its budget)."""
    n = r.budget if evaluations is None else evaluations
    return fraction_reached(r.best_at(n) - r.f_opt)


def mean_score(records: Sequence[Record]) -> float:
    return float(np.mean([run_score(r) for r in records])) if records else float("nan")


def ecdf_curve(records: Sequence[Record], evals_per_dim: Sequence[float]) -> List[float]:
    """The ECDF value of `records` after x * d evaluations, for each x in `evals_per_dim`."""
    out = []
    for x in evals_per_dim:
        out.append(float(np.mean([run_score(r, int(np.floor(x * r.key.dim + 1e-9)))
                                  for r in records])))
    return out


# ------------------------------------------------------------------------------------------
# Tables (Markdown)
# ------------------------------------------------------------------------------------------

BASE = "krigopt"
RATIO_PEERS = ("krigopt", "egobox", "pysot")  # "krigopt": the baseline beside a new label


def _fmt(v: float) -> str:
    return "–" if v != v else f"{v:.3f}"


def _ratio(a: float, b: float) -> str:
    if a != a or b != b:
        return "–"
    if b == 0:
        return "∞" if a > 0 else "–"
    return f"{a / b:.2f}×"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |",
             "|" + "|".join("---" if i == 0 else "--:" for i in range(len(header))) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def score_table(runs: Dict[str, Dict[Key, Record]], methods: Sequence[str], keys: Sequence[Key],
                base: str = BASE) -> str:
    """ECDF at the budget over `keys`: overall, per dimension, per group and per function,
    one column per method, then the ratios of `base` to egobox and to pySOT (when present)."""
    peers = [p for p in RATIO_PEERS if p in methods and p != base and base in methods]
    header = ["problems", "n"] + list(methods) + [f"{base}/{p}" for p in peers]

    def row(label: str, subset: Sequence[Key]) -> List[str]:
        means = {m: mean_score([runs[m][k] for k in subset]) for m in methods}
        return ([label, str(len(subset))] + [_fmt(means[m]) for m in methods]
                + [_ratio(means[base], means[p]) for p in peers])

    rows = [row("**all**", keys)]
    for d in sorted({k.dim for k in keys}):
        rows.append(row(f"d = {d}", [k for k in keys if k.dim == d]))
    for name, fids in GROUPS:
        rows.append(row(name, [k for k in keys if k.fid in fids]))
    for f in sorted({k.fid for k in keys}):
        rows.append(row(f"f{f} {NAMES[f]}", [k for k in keys if k.fid == f]))
    return _table(header, rows)


def _median_delta(records: Sequence[Record]) -> str:
    if not records:
        return "–"
    return f"{statistics.median(max(r.best_at(r.budget) - r.f_opt, 0.0) for r in records):.1e}"


def function_dim_table(runs: Dict[str, Dict[Key, Record]], methods: Sequence[str],
                       keys: Sequence[Key], cell: str = "ecdf") -> str:
    """Per (function, dimension): the ECDF at the budget (`cell="ecdf"`), the breakdown behind
    the per-function rows, or the median final gap f - f_opt over the instances
    (`cell="delta"`), which shows the precision reached where the ECDF saturates.

    A method that ran on only part of `keys` (egobox) is scored on the problems it ran; a cell
    where it ran on none shows a dash, and a dimension none of it ran on has no column."""
    dims = sorted({k.dim for k in keys})
    cols = [(m, d) for d in dims for m in methods
            if any(k in runs[m] for k in keys if k.dim == d)]
    header = ["function"] + [f"{m} d={d}" for m, d in cols]
    rows = []
    for f in sorted({k.fid for k in keys}):
        cells = [f"f{f}"]
        for m, d in cols:
            sub = [runs[m][k] for k in keys if k.fid == f and k.dim == d and k in runs[m]]
            cells.append(_fmt(mean_score(sub)) if cell == "ecdf" else _median_delta(sub))
        rows.append(cells)
    return _table(header, rows)


def gap_table(runs: Dict[str, Dict[Key, Record]], peer: str, keys: Sequence[Key],
              base: str = BASE) -> str:
    """The (function, dimension) cells where `base` is below `peer`, largest gap first, and
    the score of the better of the two on each problem: the ceiling of what matching the
    better method everywhere would give, so the ratio over `peer` a target asks for can be
    read against it (a target above it needs gains where `base` already leads)."""
    rows = []
    for f in sorted({k.fid for k in keys}):
        for d in sorted({k.dim for k in keys}):
            sub = [k for k in keys if k.fid == f and k.dim == d]
            if not sub:
                continue
            a = mean_score([runs[base][k] for k in sub])
            b = mean_score([runs[peer][k] for k in sub])
            if a < b:
                rows.append((b - a, f, d, a, b))
    rows.sort(key=lambda r: (-r[0], r[1], r[2]))
    body = [[f"f{f} {NAMES[f]}", str(d), _fmt(a), _fmt(b), f"{gap:.3f}"]
            for gap, f, d, a, b in rows]
    total = sum(r[0] for r in rows) / max(1, len({(k.fid, k.dim) for k in keys}))
    better = float(np.mean([max(run_score(runs[base][k]), run_score(runs[peer][k]))
                            for k in keys])) if keys else float("nan")
    peer_mean = mean_score([runs[peer][k] for k in keys])
    return (_table(["function", "d", base, peer, "gap"], body)
            + f"\n\n{len(rows)} of {len({(k.fid, k.dim) for k in keys})} (function, d) cells below"
            f" {peer}; over all cells, these gaps cost {base} {total:.3f} of its mean ECDF."
            f" The better of {base} and {peer} on each problem would score {_fmt(better)},"
            f" {_ratio(better, peer_mean)} {peer}.")


def time_table(runs: Dict[str, Dict[Key, Record]], methods: Sequence[str],
               keys: Sequence[Key], base: str = BASE) -> str:
    """Wall time per method over `keys` (total, per dimension, median per run), CPU time
    (all threads, and krigopt's server process), and each method's totals over `base`'s."""
    dims = sorted({k.dim for k in keys})
    header = (["method", "wall s"] + [f"d = {d}" for d in dims]
              + ["median per run", f"wall / {base}", "CPU s", f"CPU / {base}"])

    def total(m: str, attr: str) -> float:
        return sum(getattr(runs[m][k], attr) for k in keys) if m in methods else float("nan")

    rows = []
    for m in methods:
        walls = [runs[m][k].wall_s for k in keys]
        per_dim = [sum(runs[m][k].wall_s for k in keys if k.dim == d) for d in dims]
        rows.append([m, f"{total(m, 'wall_s'):.1f}"] + [f"{t:.1f}" for t in per_dim]
                    + [f"{statistics.median(walls):.3f}",
                       _ratio(total(m, "wall_s"), total(base, "wall_s")),
                       f"{total(m, 'cpu_s'):.1f}",
                       _ratio(total(m, "cpu_s"), total(base, "cpu_s"))])
    return _table(header, rows)


def overrun_note(runs: Dict[str, Dict[Key, Record]], methods: Sequence[str],
                 keys: Sequence[Key]) -> str:
    """Runs that evaluated past the budget (the extra values are not scored) or stopped
    before it."""
    parts = []
    for m in methods:
        over = [runs[m][k].evaluations - runs[m][k].budget for k in keys
                if runs[m][k].evaluations > runs[m][k].budget]
        if over:
            parts.append(f"{m}: {len(over)} of {len(keys)} runs evaluated past the budget "
                         f"(by {min(over)}..{max(over)}), cut at the budget")
        short = sorted(f"f{k.fid} i{k.iid} d{k.dim} after {runs[m][k].evaluations}"
                       for k in keys if runs[m][k].evaluations < runs[m][k].budget)
        if short:
            parts.append(f"{m}: {len(short)} of {len(keys)} runs stopped before the budget "
                         f"(its best value stands for the rest): {', '.join(short)}")
    return "; ".join(parts) if parts else "every run used exactly its budget"
