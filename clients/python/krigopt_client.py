"""A Python client for ``krigopt serve`` (docs/protocol.md, "serve"), standard library only.

Start a server and drive it::

    from krigopt_client import Client

    with Client.start(["--space", "space.toml", "--budget", "40"]) as k:
        k.initialize()
        while True:
            batch = k.ask(4)
            for t in batch.trials:
                k.tell(t.trial, my_objective(t.x))
            if batch.done:
                break
        print(k.best())

Design notes (why it is built this way):

* Every read has a time limit. Responses are read on a background thread and handed over
  through a queue, so a server that hangs raises :class:`ServerTimeout` and a server that dies
  raises :class:`ServerDied` (with its exit status and the tail of its stderr) instead of
  blocking the caller forever.
* The server's stderr is drained on its own thread. A chatty server would otherwise block once
  the pipe buffer (about 64 KiB) fills, and the last lines are what explains a crash.
* Each protocol error code has its own exception class (all subclasses of
  :class:`KrigoptError`), so callers can ``except UnknownTrial`` rather than compare numbers.
* Non-finite floats are sent as ``null`` (``json.dumps`` would write the non-JSON ``NaN``);
  the server treats a non-finite objective as a failed trial.

Python >= 3.9.
"""

from __future__ import annotations

import collections
import json
import math
import os
import queue
import subprocess
import threading
import time
from dataclasses import dataclass, field
from typing import (IO, Any, Deque, Dict, Iterable, List, Literal, Mapping, Optional, Sequence,
                    Tuple, Type, Union)

__all__ = [
    "Client",
    "Input",
    "Trial",
    "AskResult",
    "KrigoptError",
    "ParseError",
    "InvalidRequest",
    "MethodNotFound",
    "InvalidParams",
    "InternalError",
    "UnsupportedVersion",
    "UnknownTrial",
    "AlreadyTold",
    "ServerDied",
    "ServerTimeout",
    "ProtocolViolation",
    "default_binary",
    "minimize",
    "Result",
]

__version__ = "0.3.0"
PROTOCOL_VERSIONS = (1,)
DEFAULT_TIMEOUT = 120.0
STDERR_TAIL_LINES = 40


# ------------------------------------------------------------------------------------------
# Errors
# ------------------------------------------------------------------------------------------


class KrigoptError(Exception):
    """Base class of every error this client raises.

    ``code`` is the JSON-RPC error code for errors the server answered with, else ``None``.
    """

    code: Optional[int] = None

    def __init__(self, message: str, *, code: Optional[int] = None, data: Any = None) -> None:
        super().__init__(message)
        self.message = message
        if code is not None:
            self.code = code
        self.data = data


class ParseError(KrigoptError):
    """-32700: the server could not parse the line as JSON."""

    code = -32700


class InvalidRequest(KrigoptError):
    """-32600: valid JSON that is not a JSON-RPC request."""

    code = -32600


class MethodNotFound(KrigoptError):
    """-32601: no such method (``evaluate`` without ``--plugin`` too)."""

    code = -32601


class InvalidParams(KrigoptError):
    """-32602: a param is missing or wrong; the message names it."""

    code = -32602


class InternalError(KrigoptError):
    """-32603: the request was fine but the server failed (e.g. a checkpoint not written)."""

    code = -32603


class UnsupportedVersion(KrigoptError):
    """-32001: no common protocol version; ``data["supported"]`` lists the server's."""

    code = -32001


class UnknownTrial(KrigoptError):
    """-32002: the trial number was never handed out."""

    code = -32002


class AlreadyTold(KrigoptError):
    """-32003: the trial already has a result."""

    code = -32003


class ServerDied(KrigoptError):
    """The server process ended (or closed its stdout) while a response was awaited."""

    def __init__(self, message: str, *, returncode: Optional[int], stderr_tail: str) -> None:
        super().__init__(message)
        self.returncode = returncode
        self.stderr_tail = stderr_tail


class ServerTimeout(KrigoptError):
    """No response within the time limit; the server may still be running."""

    def __init__(self, message: str, *, stderr_tail: str) -> None:
        super().__init__(message)
        self.stderr_tail = stderr_tail


class ProtocolViolation(KrigoptError):
    """The server wrote something that is not a valid response."""


ERROR_CLASSES: Dict[int, Type[KrigoptError]] = {
    cls.code: cls  # type: ignore[misc]
    for cls in (
        ParseError,
        InvalidRequest,
        MethodNotFound,
        InvalidParams,
        InternalError,
        UnsupportedVersion,
        UnknownTrial,
        AlreadyTold,
    )
}


def error_from_response(error: Mapping[str, Any]) -> KrigoptError:
    """The exception for a JSON-RPC error object (unknown codes get the base class)."""
    code = error.get("code")
    message = str(error.get("message", "error"))
    cls = ERROR_CLASSES.get(code, KrigoptError) if isinstance(code, int) else KrigoptError
    return cls(f"{message} (code {code})", code=code if isinstance(code, int) else None,
               data=error.get("data"))


# ------------------------------------------------------------------------------------------
# Results
# ------------------------------------------------------------------------------------------


#: What values an input takes (docs/design.md, "Problem model").
InputType = Literal["continuous", "integer", "ordinal"]
#: How an input is spread over the search (``log``: equal ratios take equal steps).
InputScale = Literal["linear", "log"]
#: Whether the session minimises or maximises the objective.
Direction = Literal["minimize", "maximize"]


@dataclass(frozen=True)
class Input:
    """One input of the session's problem as ``initialize`` describes it (docs/design.md,
    "Problem model"): its box, what values it takes (``type``: ``"integer"`` means whole
    numbers in the box, ``"ordinal"`` one of ``levels``), its ``scale``, and ``fixed``, the
    value it is held at (None when it is searched). Every point the server hands out obeys
    them."""

    name: str
    lower: float
    upper: float
    type: InputType = "continuous"
    scale: InputScale = "linear"
    levels: Optional[Tuple[float, ...]] = None
    fixed: Optional[float] = None

    @classmethod
    def from_json(cls, d: Mapping[str, Any], index: int = 0) -> "Input":
        """Reads one entry of ``problem.inputs`` (absent keys take their defaults); raises
        :class:`ProtocolViolation`, naming the input and the key, on anything else."""
        name = str(d.get("name", f"x{index}"))

        def fail(key: str, expected: str) -> ProtocolViolation:
            return ProtocolViolation(
                f"initialize: problem.inputs[{index}] ({name}): {key}: expected {expected}, "
                f"found {d.get(key)!r}")

        def number(key: str) -> float:
            v = d.get(key)
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise fail(key, "a number")
            return float(v)

        kind = d.get("type", "continuous")
        if kind not in ("continuous", "integer", "ordinal"):
            raise fail("type", '"continuous", "integer" or "ordinal"')
        scale = d.get("scale", "linear")
        if scale not in ("linear", "log"):
            raise fail("scale", '"linear" or "log"')
        levels: Optional[Tuple[float, ...]] = None
        if d.get("levels") is not None:
            raw = d["levels"]
            if not isinstance(raw, list) or any(
                    isinstance(v, bool) or not isinstance(v, (int, float)) for v in raw):
                raise fail("levels", "an array of numbers")
            levels = tuple(float(v) for v in raw)
        fixed = number("fixed") if d.get("fixed") is not None else None
        return cls(name, number("lower"), number("upper"), kind, scale, levels, fixed)

    def admits(self, value: float) -> bool:
        """Whether ``value`` is one this input takes (its fixed value, a level, a whole number
        in the box, or any number in the box)."""
        if self.fixed is not None:
            return value == self.fixed
        if self.levels is not None:
            return value in self.levels
        inside = self.lower <= value <= self.upper
        return inside and (self.type != "integer" or float(value).is_integer())


@dataclass(frozen=True)
class Trial:
    """A point to evaluate: its trial number, coordinates (user units), seed, and the
    coordinates by input name (``params``; empty until :meth:`Client.initialize` told the
    client the names)."""

    trial: int
    x: List[float]
    seed: int
    params: Dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class AskResult:
    """What ``ask`` returns; ``done`` means no further trial will be handed out."""

    trials: List[Trial] = field(default_factory=list)
    done: bool = False


def _finite_or_none(v: Any) -> Any:
    """Replaces non-finite floats (recursively) by None: the protocol spells them null."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _finite_or_none(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite_or_none(x) for x in v]
    return v


def default_binary() -> str:
    """The ``krigopt`` executable: ``$KRIGOPT_BIN``; else, when this file sits in a krigopt
    repository, its ``target/release/krigopt`` then ``target/debug/krigopt`` (release first:
    a debug build is many times slower); else ``krigopt`` on ``PATH``."""
    env = os.environ.get("KRIGOPT_BIN")
    if env:
        return env
    here = os.path.dirname(os.path.abspath(__file__))
    for profile in ("release", "debug"):
        local = os.path.normpath(os.path.join(here, "..", "..", "target", profile, "krigopt"))
        if os.path.exists(local):
            return local
    return "krigopt"


_EOF = object()


# ------------------------------------------------------------------------------------------
# Client
# ------------------------------------------------------------------------------------------


class Client:
    """A session with one ``krigopt serve`` process (or any pair of streams speaking it)."""

    def __init__(
        self,
        reader: IO[bytes],
        writer: IO[bytes],
        *,
        process: Optional[subprocess.Popen] = None,
        stderr: Optional[IO[bytes]] = None,
        timeout: float = DEFAULT_TIMEOUT,
    ) -> None:
        """Attaches to ``reader`` (the server's stdout) and ``writer`` (its stdin).

        Use :meth:`start` to spawn a server; this constructor is for a server started some
        other way (ssh, a scheduler). ``process``, when given, supplies the exit status in
        errors; ``stderr``, when given, is drained and its tail kept for error messages.
        """
        self._reader = reader
        self._writer = writer
        self._process = process
        self.timeout = timeout
        self._next_id = 1
        self._lines: "queue.Queue[Any]" = queue.Queue()
        self._stash: Dict[Any, Dict[str, Any]] = {}
        self._stderr_tail: Deque[str] = collections.deque(maxlen=STDERR_TAIL_LINES)
        self._stderr_lock = threading.Lock()
        self._eof = False
        self._write_lock = threading.Lock()
        self._closed = False
        #: Input names, known after :meth:`initialize` (they fill :attr:`Trial.params`).
        self.input_names: List[str] = []
        #: The inputs with their typing (:class:`Input`), known after :meth:`initialize`.
        self.inputs: List[Input] = []
        #: Whether the session minimises or maximises, known after :meth:`initialize` ("best"
        #: everywhere follows it; values are always the objective as told).
        self.direction: Direction = "minimize"
        self._stdout_thread = threading.Thread(
            target=self._pump_stdout, name="krigopt-stdout", daemon=True
        )
        self._stdout_thread.start()
        self._stderr_thread: Optional[threading.Thread] = None
        if stderr is not None:
            self._stderr_thread = threading.Thread(
                target=self._pump_stderr, args=(stderr,), name="krigopt-stderr", daemon=True
            )
            self._stderr_thread.start()

    @classmethod
    def start(
        cls,
        args: Sequence[str] = (),
        *,
        binary: Optional[str] = None,
        timeout: float = DEFAULT_TIMEOUT,
        cwd: Optional[str] = None,
        env: Optional[Mapping[str, str]] = None,
    ) -> "Client":
        """Spawns ``BINARY serve ARGS...`` (binary: :func:`default_binary`)."""
        exe = binary or default_binary()
        proc = subprocess.Popen(
            [exe, "serve", *args],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            cwd=cwd,
            env=dict(env) if env is not None else None,
        )
        assert proc.stdin is not None and proc.stdout is not None and proc.stderr is not None
        return cls(proc.stdout, proc.stdin, process=proc, stderr=proc.stderr, timeout=timeout)

    @classmethod
    def attach(
        cls,
        reader: IO[bytes],
        writer: IO[bytes],
        *,
        stderr: Optional[IO[bytes]] = None,
        timeout: float = DEFAULT_TIMEOUT,
    ) -> "Client":
        """Attaches to a server started elsewhere: ``reader`` is its stdout, ``writer`` its
        stdin (binary streams, e.g. of ``ssh host krigopt serve ...``)."""
        return cls(reader, writer, stderr=stderr, timeout=timeout)

    # -- plumbing ---------------------------------------------------------------------------

    def _pump_stdout(self) -> None:
        try:
            for raw in self._reader:
                self._lines.put(raw)
        except (OSError, ValueError):
            pass
        finally:
            self._lines.put(_EOF)

    def _pump_stderr(self, stream: IO[bytes]) -> None:
        try:
            for raw in stream:
                with self._stderr_lock:
                    self._stderr_tail.append(raw.decode("utf-8", "replace").rstrip("\n"))
        except (OSError, ValueError):
            pass

    @property
    def process(self) -> Optional[subprocess.Popen]:
        """The server process, when this client started it."""
        return self._process

    def stderr_tail(self) -> str:
        """The last lines the server wrote to stderr (when its stderr is drained here)."""
        with self._stderr_lock:
            return "\n".join(self._stderr_tail)

    def _died(self, what: str) -> ServerDied:
        code: Optional[int] = None
        if self._process is not None:
            try:
                code = self._process.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                code = None
        if self._stderr_thread is not None:
            # The pipe closes when the process exits; let the drain thread reach it.
            self._stderr_thread.join(timeout=2.0)
        tail = self.stderr_tail()
        status = "still running" if code is None and self._process is not None else (
            f"exit status {code}" if code is not None else "exit status unknown")
        msg = f"krigopt serve is gone ({what}; {status})"
        if tail:
            msg += "\n--- last stderr lines:\n" + tail
        return ServerDied(msg, returncode=code, stderr_tail=tail)

    def send_line(self, line: str) -> None:
        """Writes one raw line (no newline needed) to the server; for tests and debugging."""
        data = (line.rstrip("\n") + "\n").encode("utf-8")
        with self._write_lock:
            try:
                self._writer.write(data)
                self._writer.flush()
            except (BrokenPipeError, OSError, ValueError) as e:
                raise self._died(f"writing the request failed: {e}") from None

    def read_response(self, expect_id: Any = None, timeout: Optional[float] = None) -> Dict[str, Any]:
        """The next response (the one with ``expect_id`` when given; others are kept for
        later). Raises :class:`ServerTimeout` or :class:`ServerDied`, never blocks for good."""
        if expect_id is not None and expect_id in self._stash:
            return self._stash.pop(expect_id)
        limit = self.timeout if timeout is None else timeout
        deadline = time.monotonic() + limit
        while True:
            if self._eof:
                raise self._died("its stdout closed")
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise ServerTimeout(
                    f"no response from krigopt serve within {limit:g} s",
                    stderr_tail=self.stderr_tail(),
                )
            try:
                raw = self._lines.get(timeout=remaining)
            except queue.Empty:
                continue
            if raw is _EOF:
                self._eof = True
                continue
            try:
                msg = json.loads(raw)
            except ValueError as e:
                raise ProtocolViolation(f"not JSON on the server's stdout ({e}): {raw[:200]!r}")
            if not isinstance(msg, dict) or ("result" not in msg and "error" not in msg):
                raise ProtocolViolation(f"not a response: {str(msg)[:200]}")
            rid = msg.get("id")
            if expect_id is None or rid == expect_id or rid is None:
                return msg
            self._stash[rid] = msg

    def call(self, method: str, params: Optional[Mapping[str, Any]] = None,
             timeout: Optional[float] = None) -> Any:
        """Sends one request and returns its result; an error response raises the exception
        class of its code."""
        if self._closed:
            raise KrigoptError("the client is closed")
        rid = self._next_id
        self._next_id += 1
        req: Dict[str, Any] = {"jsonrpc": "2.0", "id": rid, "method": method}
        if params is not None:
            req["params"] = _finite_or_none(dict(params))
        self.send_line(json.dumps(req, allow_nan=False, separators=(",", ":")))
        resp = self.read_response(rid, timeout)
        if "error" in resp:
            err = resp["error"]
            raise error_from_response(err if isinstance(err, dict) else {"message": str(err)})
        return resp.get("result")

    def call_raw(self, line: str, timeout: Optional[float] = None) -> Any:
        """Sends a raw line and returns the next response's result (raising on an error)."""
        self.send_line(line)
        resp = self.read_response(None, timeout)
        if "error" in resp:
            raise error_from_response(resp["error"])
        return resp.get("result")

    # -- methods ----------------------------------------------------------------------------

    def initialize(self, versions: Iterable[int] = PROTOCOL_VERSIONS, name: str = "krigopt_client",
                   version: str = __version__) -> Dict[str, Any]:
        """Negotiates the protocol version; returns the problem, budget, strategy and seed.
        Afterwards every :class:`Trial` carries its ``params`` by input name, :attr:`inputs`
        holds each input's typing (:class:`Input`) and :attr:`direction` the objective's."""
        r = self.call("initialize", {
            "protocol": {"versions": list(versions)},
            "client": {"name": name, "version": version},
        })
        problem = r.get("problem") or {}
        self.inputs = [Input.from_json(i, k) for k, i in enumerate(problem.get("inputs") or [])]
        self.input_names = [i.name for i in self.inputs]
        direction = problem.get("direction", "minimize")
        if direction not in ("minimize", "maximize"):
            raise ProtocolViolation(
                f'initialize: problem.direction: expected "minimize" or "maximize", found '
                f"{direction!r}")
        self.direction = direction
        return r

    def ask(self, n: int = 1) -> AskResult:
        """Up to ``n`` new trials (fewer when the budget is spent; then ``done`` is true)."""
        r = self.call("ask", {"n": n})
        names = self.input_names
        trials = []
        for t in r.get("trials", []):
            x = [float(v) for v in t["x"]]
            params = dict(zip(names, x)) if len(names) == len(x) else {}
            trials.append(Trial(int(t["trial"]), x, int(t["seed"]), params))
        return AskResult(trials, bool(r.get("done", False)))

    def tell(
        self,
        trial: Union[int, Trial],
        y: Optional[float] = None,
        *,
        failure: Optional[str] = None,
        outputs: Optional[Mapping[str, float]] = None,
        y_var: Optional[float] = None,
        replicates: Optional[Sequence[float]] = None,
    ) -> Dict[str, Any]:
        """Tells one result: ``tell(7, 0.5)``, or a failure ``tell(7, failure="diverged")``.
        A non-finite ``y`` (NaN, inf) is recorded as a failure ("non-finite objective");
        ``y=None`` without ``failure`` or ``replicates`` raises ValueError.

        A noisy value may carry its measured noise: ``y_var`` (the variance of ``y``, e.g.
        s²/k for a mean of k draws), or the draws themselves, ``tell(7, replicates=[...])``
        (``y`` is then their mean unless given; the server computes ``y_var``). The session's
        ``--nugget replicates`` uses it in the surrogate, and ``best()["best_predicted"]``
        recommends by the model's smoothed values (docs/protocol.md)."""
        return self.call("tell", self._result(trial, y, failure, outputs, y_var, replicates))

    def tell_many(self, results: Iterable[Mapping[str, Any]]) -> Dict[str, Any]:
        """Tells several results at once (all or nothing): each a dict like
        ``{"trial": 7, "y": 0.5}`` or ``{"x": [...], "y": 0.5}``."""
        return self.call("tell", {"results": [dict(r) for r in results]})

    def tell_point(self, x: Sequence[float], y: Optional[float] = None, *,
                   failure: Optional[str] = None,
                   outputs: Optional[Mapping[str, float]] = None) -> Dict[str, Any]:
        """Tells a point that was never asked (warm start); it gets the next trial number."""
        p = self._result(None, y, failure, outputs)
        p["x"] = [float(v) for v in x]
        return self.call("tell", p)

    @staticmethod
    def _result(trial: Union[int, Trial, None], y: Optional[float], failure: Optional[str],
                outputs: Optional[Mapping[str, float]], y_var: Optional[float] = None,
                replicates: Optional[Sequence[float]] = None) -> Dict[str, Any]:
        p: Dict[str, Any] = {}
        if trial is not None:
            p["trial"] = trial.trial if isinstance(trial, Trial) else int(trial)
        if y_var is not None and replicates is not None:
            raise ValueError("tell takes y_var or replicates, not both (the replicates give "
                             "the variance)")
        if failure is not None:
            p.update({"y": None, "status": "failed", "message": failure})
        elif replicates is not None:
            p["replicates"] = [_finite_or_none(float(v)) for v in replicates]
            if y is not None:
                p["y"] = float(y)
        elif y is None:
            # Almost always a bug in the caller (a forgotten return value); say so here rather
            # than have the server record a "non-finite objective" failure.
            raise ValueError("tell needs y (a number) or failure='message'")
        else:
            p["y"] = float(y)
        if outputs:
            p["outputs"] = {k: float(v) for k, v in outputs.items()}
        if y_var is not None and failure is None:
            p["y_var"] = float(y_var)
        return p

    def best(self) -> Optional[Dict[str, Any]]:
        """``{"trial","x","y","evaluations","best_predicted"}`` of the best result, or None.
        ``best_predicted`` (``{"trial","x","params","y_observed","y_predicted"}`` or None) is
        the told point with the lowest kriging mean, given once a result carried ``y_var`` or
        ``replicates``."""
        return self.call("best", {})

    def status(self) -> Dict[str, Any]:
        """Evaluations, failures, pending trials, budget, phase, the current model and
        ``best_predicted`` (as in :meth:`best`)."""
        return self.call("status", {})

    def checkpoint(self, path: str) -> Dict[str, Any]:
        """Has the server write its state to ``path`` (resume with ``serve --resume PATH``)."""
        return self.call("checkpoint", {"path": str(path)})

    def evaluate(self, x: Sequence[float], trial: int = 0, seed: int = 0,
                 replicate: int = 0) -> Dict[str, Any]:
        """Evaluates ``x`` with the server's plugin (``serve --plugin``); does not tell."""
        return self.call("evaluate", {"trial": trial, "replicate": replicate,
                                      "x": [float(v) for v in x], "seed": seed})

    def shutdown(self) -> None:
        """Announces the end of the session (the server exits at EOF)."""
        self.call("shutdown", {})

    def close(self, timeout: float = 10.0) -> Optional[int]:
        """Sends ``shutdown`` if the server is alive, closes its stdin and waits for it to
        exit (killing it after ``timeout`` seconds). Returns the exit status. Safe to call
        again and after the server died."""
        if self._closed:
            return self._process.returncode if self._process is not None else None
        alive = self._process is None or self._process.poll() is None
        if alive and not self._eof:
            try:
                self.call("shutdown", {}, timeout=timeout)
            except KrigoptError:
                pass
        self._closed = True
        try:
            self._writer.close()
        except OSError:
            pass
        if self._process is None:
            return None
        try:
            code = self._process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self._process.kill()
            code = self._process.wait()
        self._release()
        return code

    def _release(self) -> None:
        """Closes the pipes once the server is gone (their threads have reached EOF)."""
        self._stdout_thread.join(timeout=2.0)
        if self._stderr_thread is not None:
            self._stderr_thread.join(timeout=2.0)
        streams = [self._writer, self._reader]
        if self._process is not None and self._process.stderr is not None:
            streams.append(self._process.stderr)
        for s in streams:
            try:
                s.close()
            except (OSError, ValueError):
                pass

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


# ------------------------------------------------------------------------------------------
# minimize: the whole loop in one call
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Result:
    """What :func:`minimize` found: the best trial's value and inputs (by name and as a list),
    every trial told (``(trial, params, y)``; ``y`` is None for a failure), and the server's
    final ``status``."""

    y: Optional[float]
    params: Dict[str, float]
    x: List[float]
    trials: List[Any]
    status: Dict[str, Any]


Bounds = Union[Mapping[str, Any], Sequence[Sequence[float]]]


#: The keys of a typed input (docs/design.md, "Problem model").
_INPUT_KEYS = ("lower", "upper", "type", "scale", "levels", "fixed")


def _space_toml(space: Bounds) -> str:
    """A ``[problem]`` table for ``serve --space``: ``{"Kp": (0, 5), ...}`` keeps the names,
    ``[(0, 5), ...]`` names the inputs x0, x1, ... An input may also be a dict of the problem
    model's keys: ``{"n": {"type": "integer", "lower": 0, "upper": 25}}``,
    ``{"k": {"lower": 1e-3, "upper": 10, "scale": "log"}}``,
    ``{"order": {"type": "ordinal", "levels": [1, 2, 4, 8]}}``, ``{"w": {"fixed": 0.7, ...}}``."""
    items = (space.items() if isinstance(space, Mapping)
             else ((f"x{i}", b) for i, b in enumerate(space)))
    out = []
    for name, spec in items:
        lines = [f"[[problem.inputs]]", f"name = {json.dumps(str(name))}"]
        if isinstance(spec, Mapping):
            unknown = sorted(set(spec) - set(_INPUT_KEYS))
            if unknown:
                raise ValueError(f"input {name!r}: unknown key(s) {unknown}; known: "
                                 f"{list(_INPUT_KEYS)}")
            for key in _INPUT_KEYS:
                if key in spec:
                    lines.append(f"{key} = {json.dumps(spec[key])}")
        else:
            lo, hi = (float(spec[0]), float(spec[1]))
            lines += [f"lower = {lo!r}", f"upper = {hi!r}"]
        out.append("\n".join(lines) + "\n")
    if not out:
        raise ValueError("minimize needs at least one input in space")
    return "\n".join(out)


def minimize(f: Any, space: Bounds, budget: int, *, seed: int = 1, batch: int = 1,
             args: Sequence[str] = (), binary: Optional[str] = None,
             timeout: float = DEFAULT_TIMEOUT) -> Result:
    """Minimises ``f`` over a box with krigopt's default strategy, in ``budget`` evaluations.

    ``space`` is ``{"name": (lower, upper), ...}`` (then ``f`` receives a dict of the inputs by
    name) or a list of ``(lower, upper)`` (then ``f`` receives a list). ``f`` returns a number;
    an exception it raises is told as a failed trial (its message recorded) and the loop goes
    on. ``batch`` points are asked at a time (evaluate them in parallel yourself through
    :class:`Client` if ``f`` is slow). ``args`` are further ``krigopt serve`` flags, e.g.
    ``["--out", "runs/mine"]``. The objective is minimised: return ``-value`` to maximise.
    """
    import tempfile

    named = isinstance(space, Mapping)
    with tempfile.TemporaryDirectory(prefix="krigopt-") as tmp:
        space_file = os.path.join(tmp, "space.toml")
        with open(space_file, "w", encoding="utf-8") as fh:
            fh.write(_space_toml(space))
        flags = ["--space", space_file, "--budget", str(int(budget)), "--seed", str(int(seed)),
                 "--quiet", *args]
        told: List[Any] = []
        with Client.start(flags, binary=binary, timeout=timeout) as k:
            k.initialize()
            while True:
                r = k.ask(max(1, int(batch)))
                for t in r.trials:
                    point = dict(t.params) if named else list(t.x)
                    try:
                        y = float(f(point))
                    except Exception as e:  # noqa: BLE001 - any failure of f is data
                        k.tell(t, failure=f"{type(e).__name__}: {e}")
                        told.append((t.trial, dict(t.params), None))
                        continue
                    k.tell(t, y)
                    told.append((t.trial, dict(t.params), y if math.isfinite(y) else None))
                if r.done or not r.trials:
                    break
            best = k.best()
            status = k.status()
    if best is None:
        return Result(None, {}, [], told, status)
    x = [float(v) for v in best["x"]]
    names = k.input_names
    return Result(float(best["y"]), dict(zip(names, x)), x, told, status)
