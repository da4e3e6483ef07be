#!/usr/bin/env python3
"""Drive ``krigopt serve`` from a Dask ``distributed`` cluster: q evaluations always in flight.

The engine proposes, the cluster evaluates. The driver starts ``krigopt serve``, asks q
trials, submits each to the cluster, and every time one finishes (``distributed.as_completed``)
tells its result and asks for one replacement, so no worker waits for the slowest evaluation
of a batch; the engine keeps new proposals away from the points still pending.

Failures (every trial is told exactly once):

* the objective raised, or the simulator reported a failed evaluation: told at once as
  ``status: failed`` with the message (the same point and seed would fail again);
* the worker running it was lost (``KilledWorker``, a cancelled future, a closed connection):
  the trial is re-submitted once, with the same point and seed, under a new key; lost a
  second time, it is told as failed ("worker lost twice").

With the LocalCluster the driver sets the scheduler's ``allowed-failures`` to 0, so a lost
worker surfaces at once and the single re-submit above is the whole policy. A scheduler given
with ``--scheduler`` keeps its own setting (Dask's default re-runs a task up to 3 times
before reporting ``KilledWorker``); the driver's one re-submit comes after those.

Checkpoints: with ``--checkpoint FILE`` the engine writes its state every ``--checkpoint-every``
told results and at the end. A driver that was lost resumes with ``--resume FILE``: the engine
hands out the trials that were pending in the checkpoint again, and results in ``--log`` whose
trial, point and seed match are told from the log instead of being evaluated again.

Objectives (``--objective``): ``microgrid`` (default) runs ``krigopt eval --plugin microgrid``
on the worker, with the run seed and trial number so the simulator gets exactly the trial's
seed (checked against the ``seed`` of ``ask``); ``branin`` is a Python branin with an optional
sleep, for tests and for measuring the engine's latency.

    python3 examples/dask_cluster/driver.py --objective branin --budget 40 --q 4
    python3 examples/dask_cluster/driver.py --q 8 --checkpoint state.bin --log trials.jsonl
    python3 examples/dask_cluster/driver.py --scheduler tcp://10.0.0.5:8786 --q 64

Arguments after ``--`` go to ``krigopt serve``. Needs ``dask[distributed]``; standard
library otherwise (and ``clients/python/krigopt_client.py`` of this repository).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import math
import os
import random
import statistics
import subprocess
import sys
import time
import uuid
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Set, TextIO, Tuple

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "clients", "python"))

from krigopt_client import Client as Engine, Trial, default_binary  # noqa: E402

try:
    import dask
    from distributed import Client, Future, KilledWorker, LocalCluster, as_completed
    from distributed.comm.core import CommClosedError
except ImportError as _e:  # pragma: no cover - exercised by hand
    sys.exit(f"driver: this example needs Dask: pip install 'dask[distributed]' ({_e})")

# Exceptions of Future.result() that mean "the evaluation never finished", not "it failed".
LOST = (KilledWorker, CommClosedError, concurrent.futures.CancelledError)


# ------------------------------------------------------------------------------------------
# Objectives: top-level functions, so Dask can ship them to the workers.
# ------------------------------------------------------------------------------------------


def _where() -> str:
    """The address of the Dask worker this runs on (or the pid outside a worker)."""
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"pid {os.getpid()}"


def branin_objective(x: Sequence[float], seed: int, sleep: float) -> Dict[str, Any]:
    """Branin at ``x`` after sleeping ``sleep`` seconds times a seed-dependent factor in
    [0.5, 1.5] (so results arrive out of order); global minimum 0.397887."""
    t0 = time.perf_counter()
    if sleep > 0:
        time.sleep(sleep * random.Random(seed).uniform(0.5, 1.5))
    b, c, t = 5.1 / (4 * math.pi ** 2), 5 / math.pi, 1 / (8 * math.pi)
    y = (x[1] - b * x[0] ** 2 + c * x[0] - 6) ** 2 + 10 * (1 - t) * math.cos(x[0]) + 10
    return {"status": "ok", "y": y, "outputs": {}, "message": None, "worker": _where(),
            "wall": time.perf_counter() - t0}


def krigopt_eval_objective(x: Sequence[float], trial: int, seed: int, run_seed: int,
                           krigopt: str, plugin: str, extra: Sequence[str],
                           timeout: float) -> Dict[str, Any]:
    """Runs ``krigopt eval --plugin PLUGIN --seed RUN_SEED --trial TRIAL`` on the worker.

    ``krigopt eval`` derives replicate 0's seed from (run seed, trial) exactly as the engine
    derived the trial's ``seed``, so the evaluation is the one ``krigopt run`` would make for
    this trial, whichever worker runs it; the reported seed is checked against ``seed``. A
    failed evaluation (exit status 1 with a JSON report) is returned as data; anything else
    unexpected raises, and the driver tells the trial as failed.
    """
    t0 = time.perf_counter()
    cmd = [krigopt, "eval", "--plugin", plugin,
           "--x=" + ",".join(repr(float(v)) for v in x),
           "--seed", str(run_seed), "--trial", str(trial), *extra]
    p = subprocess.run(cmd, stdin=subprocess.DEVNULL, capture_output=True, text=True,
                       timeout=timeout)
    tail = "\n".join(p.stderr.strip().splitlines()[-5:])
    if p.returncode not in (0, 1):
        raise RuntimeError(f"krigopt eval exited with status {p.returncode}: {tail}")
    try:
        doc = json.loads(p.stdout)
    except ValueError:
        raise RuntimeError(f"krigopt eval printed no JSON (status {p.returncode}): {tail}")
    reps = doc.get("replicates") or []
    if reps and int(reps[0]["seed"]) != seed:
        raise RuntimeError(f"krigopt eval used seed {reps[0]['seed']}, the trial's is {seed}")
    ok = doc.get("status") == "ok" and doc.get("y") is not None
    return {"status": "ok" if ok else "failed", "y": doc.get("y") if ok else None,
            "outputs": doc.get("outputs") or {},
            "message": None if ok else (doc.get("message") or tail or "evaluation failed"),
            "worker": _where(), "wall": time.perf_counter() - t0}


# ------------------------------------------------------------------------------------------
# The driver
# ------------------------------------------------------------------------------------------


@dataclass
class Stats:
    """What the driver counts while it runs; printed as JSON at the end."""

    told: int = 0
    failed: int = 0
    resubmitted: List[int] = field(default_factory=list)
    replayed: List[int] = field(default_factory=list)
    killed: List[Dict[str, Any]] = field(default_factory=list)
    checkpoints: int = 0
    dispatch: List[float] = field(default_factory=list)  # result arrived -> next submitted
    ask: List[float] = field(default_factory=list)       # the ask call alone
    tell: List[float] = field(default_factory=list)      # the tell call alone
    gather: List[float] = field(default_factory=list)    # fetching a result from its worker


def _ms(values: List[float]) -> Optional[Dict[str, float]]:
    """Median, 90th percentile and maximum of durations in seconds, in milliseconds."""
    if not values:
        return None
    s = sorted(values)
    return {"n": len(s), "median_ms": round(1e3 * statistics.median(s), 3),
            "p90_ms": round(1e3 * s[min(len(s) - 1, int(0.9 * len(s)))], 3),
            "max_ms": round(1e3 * s[-1], 3)}


def load_log(path: Optional[str]) -> Dict[Tuple[int, int], Dict[str, Any]]:
    """Results of an earlier session in ``--log`` that can be told again without evaluating:
    evaluations that finished (ok, or failed inside the simulator), keyed by (trial, seed)."""
    found: Dict[Tuple[int, int], Dict[str, Any]] = {}
    if not path or not os.path.exists(path):
        return found
    with open(path, encoding="utf-8") as f:
        for line in f:
            try:
                e = json.loads(line)
            except ValueError:
                continue  # a line cut short when the driver was killed
            if e.get("cause") in ("ok", "model"):
                found[(int(e["trial"]), int(e["seed"]))] = e
    return found


class Driver:
    """Keeps ``q`` trials in flight on a Dask cluster and tells each result exactly once."""

    def __init__(self, args: argparse.Namespace, engine: Engine, dask_client: Client,
                 run_seed: int, log: Optional[TextIO]) -> None:
        self.args = args
        self.engine = engine
        self.dask = dask_client
        self.run_seed = run_seed
        self.log = log
        self.replay = load_log(args.log) if args.resume else {}
        self.token = uuid.uuid4().hex[:8]  # keys unique across drivers sharing a scheduler
        self.in_flight: Dict[str, Tuple[Trial, int]] = {}  # future key -> (trial, attempt)
        self.told: Set[int] = set()
        self.done = False
        self.stats = Stats()
        self.ac = as_completed()
        self.kill_pending = args.kill_worker_after is not None

    # -- submitting ---------------------------------------------------------------------

    def submit(self, t: Trial, attempt: int) -> None:
        """Sends one evaluation of trial ``t`` to the cluster."""
        a = self.args
        key = f"krigopt-{self.token}-trial{t.trial}-attempt{attempt}"
        if a.objective == "branin":
            fut = self.dask.submit(branin_objective, t.x, t.seed, a.sleep, key=key, pure=False)
        else:
            extra: List[str] = []
            for s in a.set:
                extra += ["--set", s]
            if a.repeats is not None:
                extra += ["--repeats", str(a.repeats)]
            fut = self.dask.submit(krigopt_eval_objective, t.x, t.trial, t.seed, self.run_seed,
                                   a.worker_krigopt or a.krigopt, a.plugin, extra,
                                   a.eval_timeout, key=key, pure=False)
        self.in_flight[key] = (t, attempt)
        self.ac.add(fut)

    def refill(self) -> None:
        """Asks for as many trials as there are free slots and submits them; trials whose
        result is in the previous session's log are told from it instead."""
        while not self.done and len(self.in_flight) < self.args.q:
            t0 = time.perf_counter()
            batch = self.engine.ask(self.args.q - len(self.in_flight))
            self.stats.ask.append(time.perf_counter() - t0)
            self.done = batch.done
            replayed = False
            for t in batch.trials:
                e = self.replay.pop((t.trial, t.seed), None)
                if e is not None and [float(v) for v in e["x"]] == t.x:
                    self.record(t, e, attempts=0, cause=e["cause"], replayed=True)
                    replayed = True
                else:
                    self.submit(t, 0)
            if not replayed:
                break

    # -- telling ------------------------------------------------------------------------

    def record(self, t: Trial, r: Dict[str, Any], attempts: int, cause: str,
               replayed: bool = False) -> None:
        """Tells one result (exactly once per trial), logs it, checkpoints every k results."""
        if t.trial in self.told:
            raise AssertionError(f"trial {t.trial} would be told twice")
        t0 = time.perf_counter()
        if r.get("status") == "ok":
            resp = self.engine.tell(t, float(r["y"]), outputs=r.get("outputs") or None)
        else:
            resp = self.engine.tell(t, failure=str(r.get("message") or "failed"))
            self.stats.failed += 1
        self.stats.tell.append(time.perf_counter() - t0)
        self.told.add(t.trial)
        self.stats.told += 1
        if replayed:
            self.stats.replayed.append(t.trial)
        entry = {"trial": t.trial, "x": t.x, "seed": t.seed, "status": r.get("status"),
                 "y": r.get("y"), "outputs": r.get("outputs") or {}, "message": r.get("message"),
                 "cause": cause, "attempts": attempts, "worker": r.get("worker"),
                 "wall": r.get("wall"), "replayed": replayed}
        if self.log is not None:
            self.log.write(json.dumps(entry, allow_nan=False, default=str) + "\n")
            self.log.flush()
        best = resp["best"]["y"] if resp.get("best") else None
        what = (f"y = {r['y']:.6g}" if r.get("status") == "ok"
                else f"failed ({cause}: {r.get('message')})")
        print(f"driver: trial {t.trial:3d} {what}{' [replayed]' if replayed else ''}; "
              f"{resp['evaluations']} evaluations, {resp['pending']} pending, best {best}",
              file=sys.stderr)
        if self.args.checkpoint and self.stats.told % self.args.checkpoint_every == 0:
            self.checkpoint()

    def checkpoint(self) -> None:
        """Has the engine write its state to ``--checkpoint`` (atomically)."""
        if self.args.checkpoint:
            self.engine.checkpoint(os.path.abspath(self.args.checkpoint))
            self.stats.checkpoints += 1

    def collect(self, fut: Future) -> None:
        """Handles one finished future: tell it, or re-submit it once if its worker was lost."""
        t, attempt = self.in_flight.pop(str(fut.key))
        lost: Optional[BaseException] = None
        t0 = time.perf_counter()
        try:
            r = fut.result(timeout=self.args.gather_timeout)
            self.stats.gather.append(time.perf_counter() - t0)
            cause = "ok" if r.get("status") == "ok" else "model"
        except LOST + (TimeoutError,) as e:
            lost = e
            r = {"status": "failed", "message": f"worker lost twice ({type(e).__name__}: {e})"}
            cause = "lost"
        except Exception as e:  # the objective raised: a failed trial, not a crash
            r = {"status": "failed", "message": f"{type(e).__name__}: {e}"}
            cause = "exception"
        finally:
            fut.release()
        if lost is not None and attempt == 0:
            print(f"driver: trial {t.trial} lost with its worker ({type(lost).__name__}); "
                  "re-submitting it once", file=sys.stderr)
            self.stats.resubmitted.append(t.trial)
            self.submit(t, attempt + 1)
            return
        self.record(t, r, attempts=attempt + 1, cause=cause)

    # -- fault injection (tests) --------------------------------------------------------

    def maybe_kill_worker(self) -> None:
        """``--kill-worker-after N``: once N results are told, ends (``os._exit``) one worker
        that is running an evaluation, to exercise the lost-worker path."""
        if not self.kill_pending or self.stats.told < self.args.kill_worker_after:
            return
        processing = {w: list(keys) for w, keys in self.dask.processing().items() if keys}
        if not processing:
            return  # nothing running right now; try again after the next result
        worker, keys = sorted(processing.items())[0]
        trials = sorted(self.in_flight[str(k)][0].trial for k in keys
                        if str(k) in self.in_flight)
        print(f"driver: killing worker {worker} (running trials {trials})", file=sys.stderr)
        self.dask.run(os._exit, 1, workers=[worker], on_error="ignore")
        self.stats.killed.append({"worker": worker, "after": self.stats.told, "trials": trials})
        self.kill_pending = False

    # -- the loop -----------------------------------------------------------------------

    def run(self) -> None:
        """Runs until the budget is spent and every trial is told."""
        self.refill()
        for fut in self.ac:
            arrived = time.perf_counter()
            self.collect(fut)
            self.maybe_kill_worker()
            before = len(self.in_flight)
            self.refill()
            if len(self.in_flight) > before:
                self.stats.dispatch.append(time.perf_counter() - arrived)
            if not self.in_flight:
                if not self.done:
                    print("driver: the engine proposed no point and none is pending; stopping",
                          file=sys.stderr)
                break
        self.checkpoint()


def parse_args(argv: List[str]) -> Tuple[argparse.Namespace, List[str]]:
    """The driver's arguments and those after ``--`` (for ``krigopt serve``)."""
    if "--" in argv:
        cut = argv.index("--")
        argv, serve_extra = argv[:cut], argv[cut + 1:]
    else:
        serve_extra = []
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--krigopt", default=default_binary(), help="the krigopt binary")
    ap.add_argument("--worker-krigopt", default=None,
                    help="the krigopt binary's path on the workers [default: --krigopt]")
    ap.add_argument("--objective", choices=["microgrid", "branin"], default="microgrid")
    ap.add_argument("--plugin", default="microgrid",
                    help="plugin for --objective microgrid (name or path)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="plugin option, for serve and eval (repeatable)")
    ap.add_argument("--repeats", type=int, default=None,
                    help="replicates per evaluation [default: the plugin's]")
    ap.add_argument("--space", default=os.path.join(HERE, "space.toml"),
                    help="problem of --objective branin")
    ap.add_argument("--sleep", type=float, default=0.0,
                    help="branin: mean seconds each evaluation sleeps")
    ap.add_argument("--budget", type=int, default=None,
                    help="evaluations [default: the engine's]")
    ap.add_argument("--q", type=int, default=4, help="evaluations in flight")
    ap.add_argument("--seed", type=int, default=1, help="the run's seed")
    ap.add_argument("--scheduler", default=None,
                    help="address of a running Dask scheduler [default: a LocalCluster]")
    ap.add_argument("--workers", type=int, default=None,
                    help="LocalCluster worker processes [default: q]")
    ap.add_argument("--out", default=None, help="krigopt serve --out: journal and summary")
    ap.add_argument("--checkpoint", default=None, help="engine checkpoint file")
    ap.add_argument("--checkpoint-every", type=int, default=10, metavar="K",
                    help="checkpoint every K told results")
    ap.add_argument("--resume", default=None, help="continue from this checkpoint")
    ap.add_argument("--log", default=None, help="append one JSON line per told trial")
    ap.add_argument("--eval-timeout", type=float, default=600.0,
                    help="seconds one krigopt eval may take")
    ap.add_argument("--gather-timeout", type=float, default=60.0,
                    help="seconds to fetch a finished result before the worker counts as lost")
    ap.add_argument("--kill-worker-after", type=int, default=None, metavar="N",
                    help="fault injection: end one busy worker after N results")
    args = ap.parse_args(argv)
    if args.q < 1:
        ap.error("--q must be at least 1")
    if args.checkpoint_every < 1:
        ap.error("--checkpoint-every must be at least 1")
    return args, serve_extra


def main(argv: List[str]) -> int:
    args, serve_extra = parse_args(argv)
    serve_args: List[str] = []
    if args.objective == "branin":
        serve_args += ["--space", os.path.abspath(args.space)]
    else:
        serve_args += ["--plugin", args.plugin]
        for s in args.set:
            serve_args += ["--set", s]
    if args.resume:
        serve_args += ["--resume", os.path.abspath(args.resume)]
    else:
        serve_args += ["--seed", str(args.seed)]
        if args.budget is not None:
            serve_args += ["--budget", str(args.budget)]
    if args.out:
        serve_args += ["--out", args.out]
    serve_args += serve_extra

    cluster: Optional[LocalCluster] = None
    if args.scheduler:
        dask_client = Client(args.scheduler)
    else:
        # A lost worker reports KilledWorker at once; the driver's re-submit is the retry.
        dask.config.set({"distributed.scheduler.allowed-failures": 0})
        cluster = LocalCluster(n_workers=args.workers or args.q, threads_per_worker=1,
                               processes=True, dashboard_address=None)
        dask_client = Client(cluster)
    log = open(args.log, "a", encoding="utf-8") if args.log else None
    try:
        with Engine.start(serve_args, binary=args.krigopt) as engine:
            info = engine.initialize(name="dask_cluster_driver")
            names = [i["name"] for i in info["problem"]["inputs"]]
            workers = len(dask_client.scheduler_info().get("workers", {}))
            print(f"driver: {info['strategy']} strategy, budget {info['budget']}, inputs "
                  f"{names}, {args.q} in flight on {workers} Dask workers "
                  f"({dask_client.scheduler.address})", file=sys.stderr)
            driver = Driver(args, engine, dask_client, int(info["seed"]), log)
            driver.run()
            best = engine.best()
            status = engine.status()
    finally:
        if log is not None:
            log.close()
        dask_client.close()
        if cluster is not None:
            cluster.close()
    s = driver.stats
    print(json.dumps({
        "best": best, "evaluations": status["evaluations"], "failed": status["failed"],
        "pending": status["pending"], "told": s.told, "resubmitted": s.resubmitted,
        "replayed": s.replayed, "killed_workers": s.killed, "checkpoints": s.checkpoints,
        "latency": {"dispatch": _ms(s.dispatch), "gather": _ms(s.gather), "tell": _ms(s.tell),
                    "ask": _ms(s.ask)},
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
