#!/usr/bin/env python3
"""A krigopt `--exec` worker whose problem declares typed inputs (docs/protocol.md, "Typed
inputs"): a filter order that must be a whole number and a gain that spans decades.

    inputs: order  integer 1..8           ("type": "integer")
            gain   1e-3..10 on a log scale ("scale": "log")
            x      -2..2                   (a plain box, as every worker declared before)
    f = (order - 5)^2 + (log10(gain) + 2)^2 + x^2, least 0 at order = 5, gain = 0.01, x = 0

A model that cannot take a fractional order reports it as a failed evaluation; a host that
reads the typing never asks one. Options (`--set key=value`):
  typed   false: declare only the three boxes, as an older worker would, and round the order
          itself (default true)
Standard library only; stdout carries only protocol lines, flushed after each.
"""
import json
import math
import sys

STATE = {"typed": True}


def send(obj):
    sys.stdout.write(json.dumps(obj, separators=(",", ":")) + "\n")
    sys.stdout.flush()


def inputs(typed):
    order = {"name": "order", "lower": 1, "upper": 8}
    gain = {"name": "gain", "lower": 1e-3, "upper": 10}
    if typed:
        order["type"] = "integer"
        gain["scale"] = "log"
    return [order, gain, {"name": "x", "lower": -2, "upper": 2}]


def evaluate(params):
    order, gain, x = (float(v) for v in params["x"])
    if not STATE["typed"]:
        order = float(round(order))  # what a worker that declares only boxes must do itself
    if order != math.floor(order):
        return {"status": "failed", "message": "order %r is not a whole number" % order}
    if not (1e-3 <= gain <= 10):
        return {"status": "failed", "message": "gain %r is outside [1e-3, 10]" % gain}
    y = (order - 5) ** 2 + (math.log10(gain) + 2) ** 2 + x * x
    return {"status": "ok", "y": y, "outputs": {}}


def main():
    for line in sys.stdin:
        if not line.strip():
            continue
        req = json.loads(line)
        method, id_ = req.get("method"), req.get("id")
        params = req.get("params") or {}
        if method == "initialize":
            opts = params.get("options") or {}
            STATE["typed"] = opts.get("typed", True) not in (False, "false")
            result = {
                "protocol": {"version": 1},
                "evaluator": {"name": "typed-worker", "version": "1.0"},
                "problem": {"inputs": inputs(STATE["typed"]), "outputs": [{"name": "f"}],
                            "stochastic": False},
            }
        elif method == "evaluate":
            result = evaluate(params)
        elif method == "shutdown":
            send({"jsonrpc": "2.0", "id": id_, "result": {}})
            return
        else:
            send({"jsonrpc": "2.0", "id": id_,
                  "error": {"code": -32601, "message": "method not found: %s" % method}})
            continue
        if id_ is not None:
            send({"jsonrpc": "2.0", "id": id_, "result": result})


if __name__ == "__main__":
    main()
