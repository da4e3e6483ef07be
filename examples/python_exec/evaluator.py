#!/usr/bin/env python3
"""A krigopt `--exec` evaluator worker in plain Python (standard library only).

It speaks docs/protocol.md: JSON-RPC 2.0, one message per line on stdin/stdout, logs on stderr.
Two things every worker must get right, and this one shows how:

* flush stdout after every line: on a pipe, stdout is block-buffered, and an unflushed
  response leaves the engine waiting forever (or until --eval-timeout);
* never write anything but protocol messages to stdout; use stderr for logs.

Options (the `[evaluator]` table / `--set key=value`, sent in `initialize`):
  function        "branin" (default), "sphere", "rosenbrock"
  dim             dimension for sphere / rosenbrock (default 2)
  noise           standard deviation of Gaussian noise drawn from the seed (default 0)
  sleep           seconds to sleep per evaluation, to mimic an expensive simulator (default 0)
  max_concurrency requests this worker accepts at once; > 1 evaluates on threads (default 1)
  report_pid      add an observation "pid" (the worker's process id) to every result
  batch           declare "capabilities":{"batch":true} and answer evaluate_batch (default false)
  traces          declare problem.traces and "capabilities":{"traces":true} and answer trace:
                  the function along the segment from the box centre to x, 11 samples of
                  "s" (0..1) and "f" (noise-free value there; the last is f(x)) (default false)
  report_times    add observations "t_start" and "t_end" (wall-clock seconds) to every result
  sleep_jitter    up to this many extra seconds of sleep, drawn at random (not from the seed),
                  to vary the timing from run to run
"""
import json
import math
import os
import random
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor

NAME = "python-exec-example"
VERSION = "1.0"


def branin(x):
    x1, x2 = x
    a, b, c = 1.0, 5.1 / (4 * math.pi ** 2), 5 / math.pi
    r, s, t = 6.0, 10.0, 1 / (8 * math.pi)
    return a * (x2 - b * x1 ** 2 + c * x1 - r) ** 2 + s * (1 - t) * math.cos(x1) + s


def sphere(x):
    return sum(v * v for v in x)


def rosenbrock(x):
    return sum(100.0 * (x[i + 1] - x[i] ** 2) ** 2 + (1 - x[i]) ** 2 for i in range(len(x) - 1))


FUNCTIONS = {
    "branin": (branin, lambda d: [("x0", -5.0, 10.0), ("x1", 0.0, 15.0)]),
    "sphere": (sphere, lambda d: [("x%d" % i, -5.0, 5.0) for i in range(d)]),
    "rosenbrock": (rosenbrock, lambda d: [("x%d" % i, -5.0, 10.0) for i in range(d)]),
}

out_lock = threading.Lock()
state = {"options": {}, "func": branin, "dim": 2, "pool": None}


def finite_or_none(v):
    """JSON has no NaN/inf: the protocol writes them as null."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def send(obj):
    line = json.dumps(obj, allow_nan=False, separators=(",", ":"))
    with out_lock:
        sys.stdout.write(line + "\n")
        sys.stdout.flush()  # essential on a pipe


def reply(id_, result):
    send({"jsonrpc": "2.0", "id": id_, "result": result})


def error(id_, code, message):
    send({"jsonrpc": "2.0", "id": id_, "error": {"code": code, "message": message}})


def initialize(params):
    opts = params.get("options") or {}
    name = opts.get("function", "branin")
    if name not in FUNCTIONS:
        raise ValueError("function: expected one of %s, found %r" % (sorted(FUNCTIONS), name))
    func, inputs = FUNCTIONS[name]
    dim = 2 if name == "branin" else int(opts.get("dim", 2))
    state.update(options=opts, func=func, dim=dim)
    conc = max(1, int(opts.get("max_concurrency", 1)))
    if conc > 1:
        state["pool"] = ThreadPoolExecutor(max_workers=conc)
    outputs = [{"name": "f"}]
    if opts.get("report_pid"):
        outputs.append({"name": "pid"})
    state["bounds"] = [(lo, hi) for _, lo, hi in inputs(dim)]
    if opts.get("report_times"):
        outputs += [{"name": "t_start"}, {"name": "t_end"}]
    print("%s: initialized %s in %d-D, max_concurrency %d" % (NAME, name, dim, conc), file=sys.stderr)
    problem = {
        "inputs": [{"name": n, "lower": lo, "upper": hi} for n, lo, hi in inputs(dim)],
        "outputs": outputs,
        "stochastic": float(opts.get("noise", 0)) > 0,
    }
    capabilities = {"max_concurrency": conc}
    if opts.get("batch"):
        capabilities["batch"] = True
    if opts.get("traces"):
        problem["traces"] = [{"name": "s"}, {"name": "f"}]
        capabilities["traces"] = True
    return {
        "protocol": {"version": 1},
        "evaluator": {"name": NAME, "version": VERSION},
        "problem": problem,
        "capabilities": capabilities,
    }


def check_x(id_, x, what="x"):
    """The x of a request as floats, or None after answering with INVALID_PARAMS."""
    if not isinstance(x, list) or len(x) != state["dim"]:
        n = len(x) if isinstance(x, list) else 0
        error(id_, -32602, "%s has %d values, the problem has %d inputs" % (what, n, state["dim"]))
        return None
    return [float("nan") if v is None else float(v) for v in x]


def result_for(x, seed):
    """The evaluate result for one point (a model failure is data)."""
    opts = state["options"]
    started = time.time()
    delay = float(opts.get("sleep", 0)) + random.random() * float(opts.get("sleep_jitter", 0))
    if delay > 0:
        time.sleep(delay)
    try:
        y = state["func"](x)
    except Exception as e:
        return {"status": "failed", "message": "%s: %s" % (type(e).__name__, e)}
    noise = float(opts.get("noise", 0))
    if noise > 0:
        y += random.Random(int(seed)).gauss(0.0, noise)
    outputs = {}
    if opts.get("report_pid"):
        outputs["pid"] = os.getpid()
    if opts.get("report_times"):
        outputs.update(t_start=started, t_end=time.time())
    return {"status": "ok", "y": finite_or_none(y), "outputs": outputs}


def evaluate_batch(id_, params):
    """All jobs in one request; each result is what `evaluate` answers for that job."""
    jobs = params.get("jobs")
    if not isinstance(jobs, list):
        error(id_, -32602, "jobs: expected an array")
        return
    xs = []
    for k, job in enumerate(jobs):
        x = check_x(id_, job.get("x") if isinstance(job, dict) else None, "jobs[%d].x" % k)
        if x is None:
            return
        xs.append((x, job.get("seed", 0)))
    print("%s: evaluate_batch of %d jobs" % (NAME, len(xs)), file=sys.stderr)
    reply(id_, {"results": [result_for(x, seed) for x, seed in xs]})


def trace(id_, params):
    """The function along the segment from the box centre to x: 11 samples, every `every`-th."""
    x = check_x(id_, params.get("x"))
    if x is None:
        return
    every = int(params.get("every", 1))
    if every < 1:
        error(id_, -32602, "every: expected a whole number >= 1, found %d" % every)
        return
    centre = [(lo + hi) / 2 for lo, hi in state["bounds"]]
    s_col, f_col = [], []
    for k in range(0, 11, every):
        s = k / 10
        p = [c + s * (v - c) for c, v in zip(centre, x)]
        s_col.append(s)
        f_col.append(finite_or_none(state["func"](p)))
    result = result_for(x, params.get("seed", 0))
    if result["status"] != "ok":
        reply(id_, result)
        return
    result["columns"] = {"s": s_col, "f": f_col}
    reply(id_, result)


def evaluate(id_, params):
    x = check_x(id_, params.get("x"))
    if x is None:
        return
    reply(id_, result_for(x, params.get("seed", 0)))


def handle(msg):
    id_ = msg.get("id")
    method = msg.get("method")
    params = msg.get("params") or {}
    try:
        if method == "initialize":
            reply(id_, initialize(params))
        elif method == "evaluate":
            if state["pool"] is not None:
                state["pool"].submit(evaluate_safely, id_, params)
            else:
                evaluate_safely(id_, params)
        elif method == "evaluate_batch" and state["options"].get("batch"):
            evaluate_batch(id_, params)
        elif method == "trace" and state["options"].get("traces"):
            trace(id_, params)
        elif method == "shutdown":
            reply(id_, None)
        else:
            error(id_, -32601, "method not found: %r" % method)
    except (ValueError, TypeError) as e:
        error(id_, -32602, str(e))


def evaluate_safely(id_, params):
    try:
        evaluate(id_, params)
    except Exception as e:  # a model failure is data, not a protocol error
        reply(id_, {"status": "failed", "message": "%s: %s" % (type(e).__name__, e)})


def main():
    for line in sys.stdin:
        line = line.strip()
        if not line:
            continue
        try:
            msg = json.loads(line)
        except ValueError as e:
            error(None, -32700, "parse error: %s" % e)
            continue
        if not isinstance(msg, dict):
            error(None, -32600, "invalid request: expected an object")
            continue
        handle(msg)
    # EOF: finish what is in flight, then exit cleanly.
    if state["pool"] is not None:
        state["pool"].shutdown(wait=True)


if __name__ == "__main__":
    main()
