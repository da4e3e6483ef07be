"""The ECDF figure: fraction of (problem, target) pairs reached against evaluations / d."""

from __future__ import annotations

from typing import Dict, Sequence

import numpy as np

from problems import BUDGET_PER_DIM, Key
from results import Record
from score import ecdf_curve

STYLE = {
    "krigopt": ("#d62728", "-"),
    "egobox": ("#1f77b4", "-"),
    "pysot": ("#2ca02c", "--"),
    "optuna": ("#9467bd", "-."),
    "random": ("#7f7f7f", ":"),
}


BASE_STYLE = ("#d62728", "-")
BASELINE_STYLE = ("#ff9896", "--")


def ecdf_figure(runs: Dict[str, Dict[Key, Record]], methods: Sequence[str], keys: Sequence[Key],
                title: str, paths: Sequence[str], base: str = "krigopt") -> None:
    """Writes one line per method to each of `paths` (the format follows the extension).

    `base` (the krigopt results under test) is drawn thick red; the committed "krigopt"
    baseline, when it is shown beside another label, light red and dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # Reproducible SVG: fixed ids, no date.
    matplotlib.rcParams["svg.hashsalt"] = "bbob"
    x = np.geomspace(1.0 / max(k.dim for k in keys), BUDGET_PER_DIM, 300)
    fig, ax = plt.subplots(figsize=(7.0, 4.6))
    top = 0.0
    for m in methods:
        if m == base:
            color, ls = BASE_STYLE
        elif m == "krigopt":
            color, ls = BASELINE_STYLE
        else:
            color, ls = STYLE.get(m, (None, "-"))
        curve = ecdf_curve([runs[m][k] for k in keys], x)
        top = max(top, max(curve))
        ax.step(x, curve, where="post", label=m, color=color, linestyle=ls,
                linewidth=2.0 if m == base else 1.5)
    ax.set_xscale("log")
    ax.set_xlim(1.0 / max(k.dim for k in keys), BUDGET_PER_DIM)
    # The curves end far below 1 at 30·d evaluations; a 0..1 axis would flatten them.
    ax.set_ylim(0.0, min(1.0, np.ceil(top * 12.0) / 10.0))
    ax.set_xlabel("evaluations / d")
    ax.set_ylabel("fraction of (problem, target) pairs reached")
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="upper left")
    fig.tight_layout()
    for p in paths:
        fig.savefig(p, metadata={"Date": None} if p.endswith(".svg") else None)
    plt.close(fig)
