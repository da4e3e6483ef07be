"""The optimizers under comparison, each run on one problem with its budget and seed.

Every method sees the objective only through a :class:`Recorder`, which counts evaluations
and keeps the first `budget` values: a method that evaluates more (egobox's `Egor` may, see
docs/pitfalls.md) is cut at the budget when it is scored, and its true count is kept.

Settings are each package's defaults except what a benchmark has to fix (bounds, budget, seed,
serial evaluation); the choices are stated per method and in docs/benchmarks.md.
"""

from __future__ import annotations

import os
import resource
import shlex
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from typing import Callable, Dict, List

import numpy as np

import problems
from problems import LOWER, UPPER, Key

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, "..", ".."))
sys.path.insert(0, os.path.join(ROOT, "clients", "python"))

DEFAULT_KRIGOPT = os.path.join(ROOT, "target", "release", "krigopt")

# A point this far outside the box is an optimizer bug, not rounding.
BOX_SLACK = 1e-9


class Recorder:
    """The objective as every method sees it: a cocoex problem that counts and records."""

    def __init__(self, key: Key) -> None:
        self.key = key
        self._problem = problems.problem(key)
        self.values: List[float] = []
        self.calls = 0

    def __call__(self, x) -> float:
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.shape != (self.key.dim,):
            raise ValueError(f"{self.key}: x has {x.size} values, expected {self.key.dim}")
        if np.any(x < LOWER - BOX_SLACK) or np.any(x > UPPER + BOX_SLACK):
            raise ValueError(f"{self.key}: x = {x.tolist()} is outside [{LOWER}, {UPPER}]^d")
        f = float(self._problem(np.clip(x, LOWER, UPPER)))
        self.calls += 1
        if len(self.values) < self.key.budget:
            self.values.append(f)
        return f


@dataclass
class Run:
    """One method on one problem: the first `budget` objective values and the cost."""

    values: List[float]
    evaluations: int
    wall_s: float
    # CPU seconds of this process and of the children it waited for (krigopt's server), all
    # threads: less sensitive than wall time to the other load of a shared machine.
    cpu_s: float


Method = Callable[[Key, Dict[str, str]], Run]


def _timed(key: Key, body: Callable[[Recorder], None]) -> Run:
    rec = Recorder(key)
    cpu0 = _cpu_seconds()
    start = time.perf_counter()
    body(rec)
    wall = time.perf_counter() - start
    cpu = _cpu_seconds() - cpu0
    # A method may stop before the budget (egobox's Egor declares convergence when its infill
    # points fall onto existing data, e.g. at f5's optimal corner): its best value then stands
    # for the rest of the budget, and the report counts such runs.
    return Run(values=rec.values, evaluations=rec.calls, wall_s=wall, cpu_s=cpu)


def _cpu_seconds() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


# ------------------------------------------------------------------------------------------
# krigopt: `krigopt serve` driven through the Python client, default settings
# ------------------------------------------------------------------------------------------


def krigopt_version(binary: str) -> str:
    """`krigopt --version`, and, when the binary lies inside a git checkout, the last commit
    that changed the engine's sources there (a `-dirty` mark when they have uncommitted
    changes): the version number alone does not change between engine commits. The binary is
    assumed to be built from those sources (`cargo build --release -p krigopt-cli`)."""
    out = subprocess.run([binary, "--version"], capture_output=True, text=True, check=True)
    text = out.stdout.strip()
    here = os.path.dirname(os.path.realpath(binary))
    top = subprocess.run(["git", "-C", here, "rev-parse", "--show-toplevel"],
                         capture_output=True, text=True)
    if top.returncode != 0:
        return text
    root = top.stdout.strip()
    sources = ["engine", "plugins", "evaluators", "Cargo.toml", "Cargo.lock"]
    commit = subprocess.run(["git", "-C", root, "log", "-1", "--format=%h", "--abbrev=10",
                             "--", *sources], capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", root, "status", "--porcelain", "--", *sources],
                           capture_output=True, text=True).stdout.strip()
    if commit:
        text += f" (engine {commit}{'-dirty' if dirty else ''})"
    return text


def write_space(key: Key, directory: str) -> str:
    """The `--space` file of a problem (its d inputs on the benchmark's box) in `directory`;
    returns its path."""
    space = os.path.join(directory, "space.toml")
    with open(space, "w") as fh:
        fh.write("[problem]\n")
        for i in range(key.dim):
            fh.write(f'[[problem.inputs]]\nname = "x{i}"\nlower = {LOWER}\nupper = {UPPER}\n')
    return space


def run_krigopt(key: Key, opts: Dict[str, str]) -> Run:
    """One `krigopt serve --space FILE --budget B --seed S` session, asked one point at a time.

    Wall time covers the server's start and exit: that is what a user of `serve` pays.
    """
    from krigopt_client import Client

    binary = opts.get("krigopt", DEFAULT_KRIGOPT)
    with tempfile.TemporaryDirectory(prefix="bbob-krigopt-") as tmp:
        space = write_space(key, tmp)
        args = ["--space", space, "--budget", str(key.budget), "--seed", str(key.seed)]
        args += shlex.split(opts.get("krigopt_args", ""))

        def body(f: Recorder) -> None:
            with Client.start(args, binary=binary, cwd=tmp) as k:
                k.initialize()
                while True:
                    batch = k.ask(1)
                    for t in batch.trials:
                        k.tell(t, f(t.x))
                    if batch.done:
                        break
                status = k.close()
            if status != 0:
                raise RuntimeError(f"{key}: krigopt serve exited with status {status}")

        return _timed(key, body)


# ------------------------------------------------------------------------------------------
# egobox: Egor, defaults (LogEI infill, its default DOE of max(d + 1, 5) LHS points)
# ------------------------------------------------------------------------------------------


def egobox_n_doe(dim: int) -> int:
    """egobox 1.0's default initial design size when `n_doe = 0` (measured: 5 at d = 2, 6 at
    d = 5, i.e. max(d + 1, 5)); `max_iters` is set so that DOE + iterations = budget."""
    return max(dim + 1, 5)


def run_egobox(key: Key, opts: Dict[str, str]) -> Run:
    import egobox as egx

    def body(f: Recorder) -> None:
        def fun(x):
            x = np.atleast_2d(np.asarray(x, dtype=float))
            return np.array([[f(row)] for row in x])

        egor = egx.Egor([[LOWER, UPPER]] * key.dim, seed=key.seed)
        egor.minimize(fun, max_iters=key.budget - egobox_n_doe(key.dim))

    return _timed(key, body)


# ------------------------------------------------------------------------------------------
# pySOT 0.3.3: DYCORS, SLHD of 2(d + 1) points, cubic RBF with linear tail (pySOT's examples)
# ------------------------------------------------------------------------------------------


def run_pysot(key: Key, opts: Dict[str, str]) -> Run:
    import logging

    from poap.controller import SerialController
    from pySOT.experimental_design import SymmetricLatinHypercube
    from pySOT.optimization_problems import OptimizationProblem
    from pySOT.strategy import DYCORSStrategy
    from pySOT.surrogate import CubicKernel, LinearTail, RBFInterpolant

    logging.getLogger("pySOT").setLevel(logging.ERROR)
    logging.getLogger("poap").setLevel(logging.ERROR)

    class Bbob(OptimizationProblem):
        def __init__(self, f: Recorder) -> None:
            self.dim = key.dim
            self.lb = np.full(key.dim, LOWER)
            self.ub = np.full(key.dim, UPPER)
            self.int_var = np.array([])
            self.cont_var = np.arange(key.dim)
            self._f = f

        def eval(self, x):
            self.__check_input__(x)
            return self._f(x)

    def body(f: Recorder) -> None:
        # pySOT draws from numpy's global generator (SLHD, DYCORS candidates).
        np.random.seed(key.seed)
        prob = Bbob(f)
        rbf = RBFInterpolant(dim=key.dim, lb=prob.lb, ub=prob.ub, kernel=CubicKernel(),
                             tail=LinearTail(key.dim))
        slhd = SymmetricLatinHypercube(dim=key.dim, num_pts=2 * (key.dim + 1))
        controller = SerialController(objective=prob.eval)
        controller.strategy = DYCORSStrategy(
            max_evals=key.budget, opt_prob=prob, exp_design=slhd, surrogate=rbf,
            asynchronous=False, batch_size=1, num_cand=100 * key.dim,
        )
        controller.run()

    return _timed(key, body)


# ------------------------------------------------------------------------------------------
# Optuna: TPE (the default sampler), seeded
# ------------------------------------------------------------------------------------------


def run_optuna(key: Key, opts: Dict[str, str]) -> Run:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.ERROR)

    def body(f: Recorder) -> None:
        def objective(trial) -> float:
            return f([trial.suggest_float(f"x{i}", LOWER, UPPER) for i in range(key.dim)])

        study = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=key.seed))
        study.optimize(objective, n_trials=key.budget)

    return _timed(key, body)


# ------------------------------------------------------------------------------------------
# Random search: uniform on the box
# ------------------------------------------------------------------------------------------


def run_random(key: Key, opts: Dict[str, str]) -> Run:
    def body(f: Recorder) -> None:
        rng = np.random.default_rng(key.seed)
        for x in rng.uniform(LOWER, UPPER, size=(key.budget, key.dim)):
            f(x)

    return _timed(key, body)


METHODS: Dict[str, Method] = {
    "krigopt": run_krigopt,
    "egobox": run_egobox,
    "pysot": run_pysot,
    "optuna": run_optuna,
    "random": run_random,
}


def version(method: str, opts: Dict[str, str]) -> str:
    """The version of a method's package (krigopt: the binary's `--version`), for provenance."""
    from importlib.metadata import version as dist_version

    if method == "krigopt":
        binary = opts.get("krigopt", DEFAULT_KRIGOPT)
        if not os.path.exists(binary):
            raise FileNotFoundError(
                f"krigopt binary {binary} not found: `cargo build --release -p krigopt-cli`, "
                "or pass --krigopt PATH")
        return krigopt_version(binary)
    dist = {"egobox": "egobox", "pysot": "pySOT", "optuna": "optuna", "random": "numpy"}[method]
    return f"{dist} {dist_version(dist)}"
