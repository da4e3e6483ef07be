#!/usr/bin/env python3
"""A deliberately faulty krigopt `--exec` worker, for testing the engine's fault handling.

Fine everywhere except in regions of x0 (half-open intervals, configurable via options):

  crash    [0, 1)  writes a line to stderr, then os._exit(3) mid-request
  hang     [1, 2)  starts a grandchild (`sleep 1000`) and sleeps far past any timeout
  garbage  [2, 3)  prints a line that is not JSON on stdout
  nan      [3, 4)  returns a non-finite objective (see `nan_style`)
  fail     [4, 5)  returns {"status":"failed","message":...}
  error    [5, 6)  answers with a JSON-RPC error (-32603)

Off unless given in `regions` (the mistakes new workers make, for the fail-fast tests):

  list_y   returns y as a list ([y, y]): a malformed result
  debug    prints a debug line on stdout before each (valid) response
  noflush  writes the response without flushing stdout (it sits in the pipe buffer)

Elsewhere y = sum(x_i^2). Inputs: x0 in [0, 10], x1 in [0, 1].

Options:
  regions       {"crash":[lo,hi], ...} replaces any of the defaults (false or null disables one)
  nan_style     "null" (default), "string" ("nan"), "literal" (Python's non-JSON NaN)
  stderr_bytes  bytes of chatter written to stderr per evaluation (tests pipe draining)
  pid_dir       write an empty file worker-<pid> (and grandchild-<pid>) there
  crash_on_start  exit(1) before answering initialize
  crash_delay   seconds to sleep before crashing (default 0)
  max_concurrency  declared in capabilities (requests are still handled one at a time, so
                the extra ones wait in the pipe: a crash takes them down too)
"""
import json
import os
import subprocess
import sys
import time

REGIONS = {
    "crash": [0, 1],
    "hang": [1, 2],
    "garbage": [2, 3],
    "nan": [3, 4],
    "fail": [4, 5],
    "error": [5, 6],
    "list_y": None,
    "debug": None,
    "noflush": None,
}
opts = {}
NOFLUSH_OUT = None


def send_line(line):
    sys.stdout.write(line + "\n")
    sys.stdout.flush()


def reply(id_, result):
    send_line(json.dumps({"jsonrpc": "2.0", "id": id_, "result": result}))


def touch(kind, pid):
    d = opts.get("pid_dir")
    if d:
        open(os.path.join(d, "%s-%d" % (kind, pid)), "w").close()


def region(x0):
    for name, bounds in REGIONS.items():
        if bounds and bounds[0] <= x0 < bounds[1]:
            return name
    return None


def evaluate(id_, params):
    x = params["x"]
    n = int(opts.get("stderr_bytes", 0))
    if n > 0:
        chunk = ("faulty: chatter " * 8)[:127] + "\n"
        sys.stderr.write(chunk * (n // len(chunk) + 1))
        sys.stderr.flush()
    kind = region(float(x[0]))
    if kind == "crash":
        time.sleep(float(opts.get("crash_delay", 0)))
        sys.stderr.write("faulty: crashing on purpose at x0=%r\n" % x[0])
        sys.stderr.flush()
        os._exit(3)
    if kind == "hang":
        child = subprocess.Popen(["sleep", "1000"])
        touch("grandchild", child.pid)
        time.sleep(100000)
    if kind == "garbage":
        send_line("this is not JSON, it is garbage from faulty.py at x0=%r" % x[0])
        return
    if kind == "nan":
        style = opts.get("nan_style", "null")
        if style == "literal":
            send_line('{"jsonrpc":"2.0","id":%s,"result":{"status":"ok","y":NaN}}' % json.dumps(id_))
        else:
            reply(id_, {"status": "ok", "y": "nan" if style == "string" else None})
        return
    if kind == "fail":
        reply(id_, {"status": "failed", "message": "solver diverged at x0=%r" % x[0]})
        return
    if kind == "error":
        send_line(json.dumps({"jsonrpc": "2.0", "id": id_,
                              "error": {"code": -32603, "message": "internal trouble"}}))
        return
    y = sum(v * v for v in x)
    if kind == "list_y":
        reply(id_, {"status": "ok", "y": [y, y]})
        return
    if kind == "debug":
        send_line("computing x=%r" % (x,))
    if kind == "noflush":
        # A block-buffered writer of its own on fd 1 (what stdout is for a C program, or for
        # Python without PYTHONUNBUFFERED, on a pipe): the line waits for 64 KiB that never come.
        global NOFLUSH_OUT
        if NOFLUSH_OUT is None:
            NOFLUSH_OUT = open(1, "w", buffering=1 << 16, closefd=False)
        NOFLUSH_OUT.write(json.dumps({"jsonrpc": "2.0", "id": id_,
                                      "result": {"status": "ok", "y": y}}) + "\n")
        return
    reply(id_, {"status": "ok", "y": y})


def main():
    global opts
    for line in sys.stdin:
        if not line.strip():
            continue
        msg = json.loads(line)
        method, id_ = msg.get("method"), msg.get("id")
        params = msg.get("params") or {}
        if method == "initialize":
            opts = params.get("options") or {}
            for k, v in (opts.get("regions") or {}).items():
                REGIONS[k] = v
            touch("worker", os.getpid())
            if opts.get("crash_on_start"):
                sys.stderr.write("faulty: refusing to start (crash_on_start)\n")
                sys.exit(1)
            reply(id_, {
                "protocol": {"version": 1},
                "evaluator": {"name": "faulty", "version": "1"},
                "problem": {"inputs": [{"name": "x0", "lower": 0, "upper": 10},
                                       {"name": "x1", "lower": 0, "upper": 1}]},
                "capabilities": {"max_concurrency": int(opts.get("max_concurrency", 1))},
            })
        elif method == "evaluate":
            evaluate(id_, params)
        elif method == "shutdown":
            reply(id_, None)
        else:
            send_line(json.dumps({"jsonrpc": "2.0", "id": id_,
                                  "error": {"code": -32601, "message": "method not found"}}))


if __name__ == "__main__":
    main()
