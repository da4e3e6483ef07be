#!/usr/bin/env python3
"""An asynchronous krigopt driver: the engine proposes, Python evaluates in parallel.

It starts ``krigopt serve --space space.toml``, asks a batch of q points, evaluates them in a
``concurrent.futures`` pool, tells each result as soon as it completes and immediately asks
for a replacement point, so the pool never idles waiting for the slowest evaluation of a
batch (the engine knows which points are still pending and keeps new proposals away from
them). It stops when the engine says the budget is spent and every pending point is told,
then prints the best point as JSON on stdout.

Standard library only; uses ``clients/python/krigopt_client.py`` from this repository.

    python3 examples/python_serve_driver/driver.py --budget 40 --q 4
    python3 examples/python_serve_driver/driver.py --krigopt target/release/krigopt -- --strategy ei

Arguments after ``--`` go to ``krigopt serve`` (strategy options, ``--out DIR``, ...).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import sys
import time
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, \
    ThreadPoolExecutor, wait
from typing import Dict, List, Sequence

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "clients", "python"))

from krigopt_client import Client, Trial, default_binary  # noqa: E402


def objective(x: Sequence[float], seed: int, max_sleep: float) -> float:
    """Branin, made to look expensive: it sleeps a seed-dependent time, so evaluations finish
    out of order, as simulations of different points do. Replace with your own code; it runs
    in a worker process, so it must be a top-level function of picklable arguments."""
    time.sleep(random.Random(seed).uniform(0.0, max_sleep))
    b, c, t = 5.1 / (4 * math.pi ** 2), 5 / math.pi, 1 / (8 * math.pi)
    return (x[1] - b * x[0] ** 2 + c * x[0] - 6) ** 2 + 10 * (1 - t) * math.cos(x[0]) + 10


def main(argv: List[str]) -> int:
    if "--" in argv:
        cut = argv.index("--")
        argv, serve_extra = argv[:cut], argv[cut + 1:]
    else:
        serve_extra = []
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--krigopt", default=default_binary(), help="the krigopt binary")
    ap.add_argument("--space", default=os.path.join(HERE, "space.toml"))
    ap.add_argument("--budget", type=int, default=40)
    ap.add_argument("--q", type=int, default=4, help="points in flight at once")
    ap.add_argument("--executor", choices=["process", "thread"], default="process")
    ap.add_argument("--max-sleep", type=float, default=0.05,
                    help="longest simulated evaluation time in seconds")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    if args.q < 1:
        ap.error("--q must be at least 1")

    serve_args = ["--space", args.space, "--budget", str(args.budget), "--seed", str(args.seed),
                  *serve_extra]
    pool: Executor = (ProcessPoolExecutor(args.q) if args.executor == "process"
                      else ThreadPoolExecutor(args.q))
    with Client.start(serve_args, binary=args.krigopt) as k, pool:
        info = k.initialize(name="python_serve_driver")
        names = [i["name"] for i in info["problem"]["inputs"]]
        print(f"driver: {info['strategy']} strategy, budget {info['budget']}, inputs {names}, "
              f"{args.q} in flight", file=sys.stderr)
        in_flight: Dict[Future, Trial] = {}
        done = False

        def refill() -> None:
            nonlocal done
            if done or len(in_flight) >= args.q:
                return
            batch = k.ask(args.q - len(in_flight))
            for t in batch.trials:
                in_flight[pool.submit(objective, t.x, t.seed, args.max_sleep)] = t
            done = batch.done

        refill()
        while in_flight:
            finished, _ = wait(list(in_flight), return_when=FIRST_COMPLETED)
            for f in finished:
                t = in_flight.pop(f)
                try:
                    r = k.tell(t, f.result())
                except Exception as e:  # the objective raised: a failed trial, not a crash
                    r = k.tell(t, failure=f"{type(e).__name__}: {e}")
                best = r["best"]["y"] if r["best"] else None
                print(f"driver: trial {t.trial:3d} told; {r['evaluations']} evaluations, "
                      f"{r['pending']} pending, best {best}", file=sys.stderr)
            refill()
            if not in_flight and not done:
                # The strategy had nothing to propose while nothing was pending (a GA between
                # generations cannot be in that state; anything else would loop forever).
                print("driver: the engine proposed no point and none is pending; stopping",
                      file=sys.stderr)
                break
        best = k.best()
        status = k.status()
    print(json.dumps({"best": best, "evaluations": status["evaluations"],
                      "failed": status["failed"]}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
