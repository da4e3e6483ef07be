"""The benchmark's problems: BBOB noiseless functions from `cocoex`, their seeds and optima.

A problem is a (function, instance, dimension) triple on the box [-5, 5]^d with a budget of
30 * d evaluations. Everything here is deterministic, so a cached result can be matched to its
problem by the triple alone.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from typing import Iterable, List

import numpy as np

import cocoex

LOWER = -5.0
UPPER = 5.0
BUDGET_PER_DIM = 30

FUNCTIONS = tuple(range(1, 25))
INSTANCES = (3, 4, 5, 6, 7)
DIMENSIONS = (2, 5, 10)

# What the suite below holds (a problem outside it fails inside cocoex, mid-benchmark).
SUITE_INSTANCES = tuple(range(1, 16))
SUITE_DIMENSIONS = (2, 3, 5, 10, 20, 40)

# The function groups of the BBOB documentation (Hansen et al., "Real-parameter black-box
# optimization benchmarking 2009: noiseless functions definitions", INRIA RR-6829), and the
# "smooth group" issue 19 names: the functions where a kriging model can reach high precision.
GROUPS = (
    ("separable f1-5", (1, 2, 3, 4, 5)),
    ("moderate f6-9", (6, 7, 8, 9)),
    ("ill-conditioned f10-14", (10, 11, 12, 13, 14)),
    ("multimodal f15-19", (15, 16, 17, 18, 19)),
    ("weakly structured f20-24", (20, 21, 22, 23, 24)),
    ("smooth f1,2,5,8-12", (1, 2, 5, 8, 9, 10, 11, 12)),
)

NAMES = {
    1: "sphere", 2: "ellipsoid separable", 3: "Rastrigin separable", 4: "Bueche-Rastrigin",
    5: "linear slope", 6: "attractive sector", 7: "step ellipsoid", 8: "Rosenbrock",
    9: "Rosenbrock rotated", 10: "ellipsoid", 11: "discus", 12: "bent cigar",
    13: "sharp ridge", 14: "different powers", 15: "Rastrigin", 16: "Weierstrass",
    17: "Schaffer F7", 18: "Schaffer F7 ill-cond.", 19: "Griewank-Rosenbrock",
    20: "Schwefel", 21: "Gallagher 101 peaks", 22: "Gallagher 21 peaks", 23: "Katsuura",
    24: "Lunacek bi-Rastrigin",
}


@dataclass(frozen=True, order=True)
class Key:
    """One problem: BBOB function id, instance id, dimension."""

    fid: int
    iid: int
    dim: int

    @property
    def budget(self) -> int:
        return BUDGET_PER_DIM * self.dim

    @property
    def seed(self) -> int:
        """The one seed of this (function, instance), shared by every method and dimension.

        Fixed here so that a rerun of one method meets the same seeds as the cached peers.
        """
        return 100 * self.fid + self.iid


def keys(functions: Iterable[int], instances: Iterable[int], dims: Iterable[int]) -> List[Key]:
    """All triples, ordered by dimension, then instance, then function: cheap dimensions
    first, and a run cut short (egobox) leaves whole instances done."""
    return sorted(
        (Key(f, i, d) for d in dims for f in functions for i in instances),
        key=lambda k: (k.dim, k.iid, k.fid),
    )


def describe(ks: Iterable[Key]) -> str:
    """`d = 2: f1-24, instances 3-7; d = 5: ...` for a set of problems."""
    ks = list(ks)
    parts = []
    for d in sorted({k.dim for k in ks}):
        sub = [k for k in ks if k.dim == d]
        grid = len({k.fid for k in sub}) * len({k.iid for k in sub})
        parts.append(f"d = {d}: {_ranges(k.fid for k in sub)}, "
                     f"instances {_ranges(k.iid for k in sub).lstrip('f')}"
                     + ("" if len(sub) == grid else f" ({len(sub)} of these {grid})"))
    return "; ".join(parts)


def _ranges(values: Iterable[int]) -> str:
    vs = sorted(set(values))
    out = []
    start = prev = vs[0]
    for v in vs[1:] + [None]:
        if v is not None and v == prev + 1:
            prev = v
            continue
        out.append(f"{start}" if start == prev else f"{start}-{prev}")
        if v is not None:
            start = prev = v
    return "f" + ",".join(out)


_SUITE = None


def _suite() -> "cocoex.Suite":
    global _SUITE
    if _SUITE is None:
        # All instances and dimensions the benchmark may ask for; problems are built lazily.
        _SUITE = cocoex.Suite(
            "bbob",
            f"instances: {SUITE_INSTANCES[0]}-{SUITE_INSTANCES[-1]}",
            "dimensions: " + ",".join(str(d) for d in SUITE_DIMENSIONS))
    return _SUITE


def problem(key: Key):
    """A fresh cocoex problem (its own evaluation counter starts at 0)."""
    p = _suite().get_problem_by_function_dimension_instance(key.fid, key.dim, key.iid)
    if not (np.all(p.lower_bounds == LOWER) and np.all(p.upper_bounds == UPPER)):
        raise ValueError(f"{p.id}: bounds {p.lower_bounds}..{p.upper_bounds}, expected [-5, 5]^d")
    return p


def f_opt(key: Key) -> float:
    """The optimal value of a problem.

    cocoex exposes no f_opt (docs/pitfalls.md, "Peers for benchmarks"): the optimizer is written
    by `_best_parameter("print")` to a file in the current directory, so this runs in a scratch
    directory and evaluates a problem that no optimizer uses.
    """
    p = problem(key)
    here = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="bbob-fopt-") as tmp:
        try:
            os.chdir(tmp)
            p._best_parameter("print")
            x = np.loadtxt("._bbob_problem_best_parameter.txt", ndmin=1)
        finally:
            os.chdir(here)
    if x.shape != (key.dim,):
        raise ValueError(f"{p.id}: best parameter has shape {x.shape}, expected ({key.dim},)")
    return float(p(x))
