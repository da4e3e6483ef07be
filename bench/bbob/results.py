"""The per-run results cache: one CSV file per method under bench/bbob/results/.

A row is one run: method, problem (fid, iid, dim), seed, budget, evaluations made (may exceed
the budget), wall and CPU time, f_opt, the method's version, and the best-so-far trace within
the budget.
The trace is stored as its improvements, `n:f;n:f;...` (1-based evaluation index and the new
best value, printed with repr so it reads back bit for bit): the best-so-far value at any
evaluation is the last improvement at or before it, so nothing is lost against storing all
`budget` values, at a tenth of the size.
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from typing import Dict, Iterable, List, Sequence, Tuple

from problems import Key

FIELDS = ("method", "fid", "iid", "dim", "seed", "budget", "evaluations", "wall_s", "cpu_s",
          "f_opt", "version", "trace")


@dataclass(frozen=True)
class Record:
    method: str
    key: Key
    seed: int
    budget: int
    evaluations: int
    wall_s: float
    cpu_s: float
    f_opt: float
    version: str
    # (evaluation index, best value) at each improvement, indices increasing from 1.
    trace: Tuple[Tuple[int, float], ...]

    def best_at(self, n: int) -> float:
        """The best value among the first n evaluations (inf when n < 1)."""
        best = float("inf")
        for i, f in self.trace:
            if i > n:
                break
            best = f
        return best


def improvements(values: Sequence[float]) -> Tuple[Tuple[int, float], ...]:
    """The (1-based index, value) pairs where the running minimum of `values` drops."""
    out = []
    best = float("inf")
    for i, v in enumerate(values, start=1):
        f = float(v)  # a numpy scalar would be written as np.float64(...)
        if f < best:
            best = f
            out.append((i, f))
    return tuple(out)


def encode_trace(trace: Iterable[Tuple[int, float]]) -> str:
    return ";".join(f"{i}:{f!r}" for i, f in trace)


def decode_trace(text: str, where: str) -> Tuple[Tuple[int, float], ...]:
    out = []
    for part in filter(None, text.split(";")):
        i, sep, f = part.partition(":")
        if not sep:
            raise ValueError(f"{where}: trace entry {part!r} is not INDEX:VALUE")
        out.append((int(i), float(f)))
    if any(a[0] >= b[0] or a[1] <= b[1] for a, b in zip(out, out[1:])):
        raise ValueError(f"{where}: trace is not a strictly improving sequence")
    return tuple(out)


def path(results_dir: str, method: str) -> str:
    return os.path.join(results_dir, f"{method}.csv")


def load(results_dir: str, method: str) -> Dict[Key, Record]:
    """The cached runs of one method, by problem (empty when there is no file)."""
    p = path(results_dir, method)
    if not os.path.exists(p):
        return {}
    out: Dict[Key, Record] = {}
    with open(p, newline="") as fh:
        reader = csv.DictReader(fh)
        if tuple(reader.fieldnames or ()) != FIELDS:
            raise ValueError(f"{p}: header {reader.fieldnames}, expected {list(FIELDS)}")
        for line, row in enumerate(reader, start=2):
            where = f"{p}:{line}"
            key = Key(int(row["fid"]), int(row["iid"]), int(row["dim"]))
            if row["method"] != method:
                raise ValueError(f"{where}: method {row['method']!r} in the file of {method!r}")
            out[key] = Record(
                method=method, key=key, seed=int(row["seed"]), budget=int(row["budget"]),
                evaluations=int(row["evaluations"]), wall_s=float(row["wall_s"]),
                cpu_s=float(row["cpu_s"]), f_opt=float(row["f_opt"]), version=row["version"],
                trace=decode_trace(row["trace"], where),
            )
    return out


def save(results_dir: str, method: str, records: Dict[Key, Record]) -> None:
    """Writes all runs of one method (sorted by problem), atomically."""
    os.makedirs(results_dir, exist_ok=True)
    p = path(results_dir, method)
    tmp = p + ".tmp"
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(FIELDS)
        for key in sorted(records, key=lambda k: (k.dim, k.fid, k.iid)):
            r = records[key]
            w.writerow([method, key.fid, key.iid, key.dim, r.seed, r.budget, r.evaluations,
                        f"{r.wall_s:.4f}", f"{r.cpu_s:.4f}", repr(r.f_opt), r.version,
                        encode_trace(r.trace)])
    os.replace(tmp, p)


def select(records: Dict[Key, Record], keys: Iterable[Key]) -> List[Record]:
    return [records[k] for k in keys if k in records]
