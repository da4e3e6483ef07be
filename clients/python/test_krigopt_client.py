"""Tests of krigopt_client against a real ``krigopt serve``.

Run: ``python3 -m unittest -v clients/python/test_krigopt_client.py`` (binary: ``$KRIGOPT_BIN``,
else ``target/debug/krigopt``). The ask-latency measurement prints its numbers.
"""

from __future__ import annotations

import math
import os
import signal
import statistics
import sys
import tempfile
import time
import unittest
from typing import List, Sequence

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import krigopt_client as kc  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
BINARY = os.environ.get("KRIGOPT_BIN") or os.path.normpath(
    os.path.join(HERE, "..", "..", "target", "debug", "krigopt"))

SPACE = """[[problem.inputs]]
name = "x0"
lower = -5.0
upper = 10.0

[[problem.inputs]]
name = "x1"
lower = 0.0
upper = 15.0
"""


def branin(x: Sequence[float]) -> float:
    b, c, t = 5.1 / (4 * math.pi ** 2), 5 / math.pi, 1 / (8 * math.pi)
    return (x[1] - b * x[0] ** 2 + c * x[0] - 6) ** 2 + 10 * (1 - t) * math.cos(x[0]) + 10


@unittest.skipUnless(os.path.exists(BINARY), f"krigopt binary not found at {BINARY}; "
                     "build it (cargo build -p krigopt-cli) or set KRIGOPT_BIN")
class ClientTest(unittest.TestCase):
    def setUp(self) -> None:
        self.tmp = tempfile.TemporaryDirectory()
        self.space = os.path.join(self.tmp.name, "space.toml")
        with open(self.space, "w") as f:
            f.write(SPACE)

    def tearDown(self) -> None:
        self.tmp.cleanup()

    def start(self, *extra: str, timeout: float = 60.0) -> kc.Client:
        c = kc.Client.start(["--space", self.space, *extra], binary=BINARY, timeout=timeout)
        self.addCleanup(self._cleanup, c)
        return c

    @staticmethod
    def _cleanup(c: kc.Client) -> None:
        p = c.process
        if p is not None and p.poll() is None:
            p.kill()
            p.wait()
        c.close()

    def test_session(self) -> None:
        c = self.start("--budget", "20")
        init = c.initialize()
        self.assertEqual(init["protocol"]["version"], 1)
        self.assertEqual([i["name"] for i in init["problem"]["inputs"]], ["x0", "x1"])
        self.assertEqual(init["budget"], 20)
        batch = c.ask(2)
        self.assertEqual([t.trial for t in batch.trials], [0, 1])
        self.assertFalse(batch.done)
        # Trials carry their inputs by name once initialize named them.
        t0 = batch.trials[0]
        self.assertEqual(t0.params, {"x0": t0.x[0], "x1": t0.x[1]})
        r = c.tell(batch.trials[1], 12.5, outputs={"ise": 0.1})
        self.assertEqual(r["evaluations"], 1)
        self.assertEqual(r["best"]["trial"], 1)
        r = c.tell(0, float("nan"))  # a failure, sent as null
        self.assertEqual(c.status()["failed"], 1)
        with self.assertRaises(ValueError):
            c.tell(5)
        r = c.tell_point([1.0, 2.0], 30.0)
        self.assertEqual(r["evaluations"], 3)
        b = c.best()
        self.assertEqual(b["y"], 12.5)
        path = os.path.join(self.tmp.name, "state.bin")
        self.assertEqual(c.checkpoint(path)["path"], path)
        self.assertTrue(os.path.exists(path))
        self.assertEqual(c.close(), 0)
        self.assertIn("best y = 12.5", c.stderr_tail())

    def test_initialize_gives_typed_inputs_and_the_direction(self) -> None:
        typed = os.path.join(self.tmp.name, "typed.toml")
        with open(typed, "w") as f:
            f.write('[[problem.inputs]]\nname = "n"\ntype = "integer"\nlower = 1\nupper = 16\n'
                    'scale = "log"\n\n[[problem.inputs]]\nname = "k"\ntype = "ordinal"\n'
                    'levels = [0.5, 1.0, 3.0]\n\n[[problem.inputs]]\nname = "w"\nlower = 0.0\n'
                    'upper = 1.0\nfixed = 0.25\n\n[[problem.inputs]]\nname = "a"\n'
                    'lower = -1.0\nupper = 1.0\n')
        c = kc.Client.start(["--space", typed, "--budget", "10", "--maximize"], binary=BINARY,
                            timeout=60.0)
        self.addCleanup(self._cleanup, c)
        self.assertEqual(c.inputs, [])
        c.initialize()
        self.assertEqual(c.inputs, [
            kc.Input("n", 1.0, 16.0, type="integer", scale="log"),
            kc.Input("k", 0.5, 3.0, type="ordinal", levels=(0.5, 1.0, 3.0)),
            kc.Input("w", 0.0, 1.0, fixed=0.25),
            kc.Input("a", -1.0, 1.0),
        ])
        self.assertEqual(c.direction, "maximize")
        self.assertEqual(c.input_names, ["n", "k", "w", "a"])
        told = []
        for t in c.ask(10).trials:
            for inp, v in zip(c.inputs, t.x):
                self.assertTrue(inp.admits(v), f"{inp.name} = {v}")
            y = t.x[0] + t.x[1] + t.x[3]
            c.tell(t, y)
            told.append(y)
        # Maximised: the best is the largest value told.
        self.assertEqual(c.best()["y"], max(told))
        self.assertEqual(c.close(), 0)

    def test_input_descriptions_are_checked_by_key(self) -> None:
        i = kc.Input.from_json({"name": "g", "lower": 1e-3, "upper": 10, "scale": "log"})
        self.assertEqual(i, kc.Input("g", 1e-3, 10.0, scale="log"))
        self.assertFalse(kc.Input("n", 1, 4, type="integer").admits(2.5))
        self.assertTrue(kc.Input("n", 1, 4, type="integer").admits(2.0))
        for bad, key in [({"name": "n", "lower": 1, "upper": 4, "type": "int"}, "type"),
                         ({"name": "n", "lower": "1", "upper": 4}, "lower"),
                         ({"name": "n", "lower": 1, "upper": 4, "levels": [1, "b"]}, "levels")]:
            with self.assertRaises(kc.ProtocolViolation) as e:
                kc.Input.from_json(bad, 2)
            self.assertIn(f"problem.inputs[2] (n): {key}", str(e.exception))

    def test_noisy_tells_carry_their_variance_and_best_predicted(self) -> None:
        c = self.start("--budget", "12", "--nugget", "replicates")
        with self.assertRaises(ValueError):
            c.tell(0, 1.0, y_var=0.1, replicates=[1.0, 2.0])
        self.assertIsNone(c.status()["best_predicted"])
        for k in range(12):
            t = c.ask(1).trials[0]
            f = branin(t.x)
            if k % 2 == 0:
                c.tell(t, replicates=[f - 1.0, f, f + 1.0])
            else:
                c.tell(t, f, y_var=1.0 / 3.0)
        b = c.best()
        p = b["best_predicted"]
        self.assertIsNotNone(p)
        self.assertEqual(set(p), {"trial", "x", "params", "y_observed", "y_predicted"})
        self.assertEqual(c.status()["best_predicted"], p)
        self.assertEqual(c.close(), 0)

    def test_minimize_finds_branins_minimum_by_name(self) -> None:
        calls = []

        def f(p):
            calls.append(p)
            if len(calls) == 3:
                raise RuntimeError("solver diverged")  # a failure, told and survived
            return branin([p["x0"], p["x1"]])

        r = kc.minimize(f, {"x0": (-5, 10), "x1": (0, 15)}, 40, binary=BINARY)
        self.assertEqual(len(calls), 40)
        self.assertEqual(sorted(calls[0]), ["x0", "x1"])
        # Branin's global minimum is 0.397887 (three minimisers); 40 evaluations get close.
        self.assertLess(r.y, 0.45)
        self.assertAlmostEqual(branin([r.params["x0"], r.params["x1"]]), r.y, places=12)
        self.assertEqual(r.status["failed"], 1)
        self.assertEqual(sum(1 for t in r.trials if t[2] is None), 1)
        # Bounds as a list: f gets a list.
        r2 = kc.minimize(lambda x: (x[0] - 0.3) ** 2, [(0, 1)], 12, binary=BINARY)
        self.assertLess(abs(r2.x[0] - 0.3), 0.05)

    def test_binary_lookup_prefers_the_release_build(self) -> None:
        env = os.environ.pop("KRIGOPT_BIN", None)
        try:
            found = kc.default_binary()
            release = os.path.normpath(os.path.join(HERE, "..", "..", "target", "release",
                                                    "krigopt"))
            if os.path.exists(release):
                self.assertEqual(found, release)
            else:
                self.assertTrue(found.endswith(os.path.join("debug", "krigopt"))
                                or found == "krigopt", found)
        finally:
            if env is not None:
                os.environ["KRIGOPT_BIN"] = env
        os.environ["KRIGOPT_BIN"] = "/some/where/krigopt"
        try:
            self.assertEqual(kc.default_binary(), "/some/where/krigopt")
        finally:
            if env is None:
                del os.environ["KRIGOPT_BIN"]
            else:
                os.environ["KRIGOPT_BIN"] = env

    def test_each_error_code_has_its_class(self) -> None:
        c = self.start("--budget", "10")
        with self.assertRaises(kc.ParseError) as e:
            c.call_raw("{oops")
        self.assertEqual(e.exception.code, -32700)
        with self.assertRaises(kc.InvalidRequest):
            c.call_raw("[1, 2]")
        with self.assertRaises(kc.MethodNotFound):
            c.call("frobnicate", {})
        with self.assertRaises(kc.MethodNotFound):
            c.evaluate([0.0, 0.0])
        with self.assertRaises(kc.InvalidParams) as e:
            c.ask(0)
        self.assertIn("n:", e.exception.message)
        with self.assertRaises(kc.InvalidParams) as e:
            c.tell_point([1.0], 2.0)
        self.assertIn("x has 1 values, the problem has 2 inputs", str(e.exception))
        with self.assertRaises(kc.InternalError):
            c.checkpoint(os.path.join(self.tmp.name, "no", "such", "dir", "s.bin"))
        with self.assertRaises(kc.UnsupportedVersion) as e:
            c.initialize(versions=[2, 3])
        self.assertEqual(e.exception.data, {"supported": [1]})
        with self.assertRaises(kc.UnknownTrial):
            c.tell(99, 1.0)
        t = c.ask().trials[0]
        c.tell(t, 1.0)
        with self.assertRaises(kc.AlreadyTold):
            c.tell(t, 1.0)
        for cls in (kc.ParseError, kc.InvalidRequest, kc.MethodNotFound, kc.InvalidParams,
                    kc.InternalError, kc.UnsupportedVersion, kc.UnknownTrial, kc.AlreadyTold,
                    kc.ServerDied, kc.ServerTimeout):
            self.assertTrue(issubclass(cls, kc.KrigoptError))
        # Still alive after all of that.
        self.assertEqual(c.status()["evaluations"], 1)
        self.assertEqual(c.close(), 0)

    def test_killed_server_raises_with_status_instead_of_hanging(self) -> None:
        c = self.start("--budget", "10")
        c.initialize()
        c.ask(1)
        assert c.process is not None
        os.kill(c.process.pid, signal.SIGKILL)
        t0 = time.monotonic()
        with self.assertRaises(kc.ServerDied) as e:
            c.tell(0, 1.0)
            c.status()
        self.assertLess(time.monotonic() - t0, 10.0)
        self.assertEqual(e.exception.returncode, -signal.SIGKILL)
        self.assertIn("exit status -9", str(e.exception))

    def test_bad_flags_report_exit_status_and_stderr(self) -> None:
        c = kc.Client.start(["--space", os.path.join(self.tmp.name, "missing.toml")],
                            binary=BINARY, timeout=30.0)
        self.addCleanup(self._cleanup, c)
        with self.assertRaises(kc.ServerDied) as e:
            c.initialize()
        self.assertEqual(e.exception.returncode, 2)
        self.assertIn("missing.toml", e.exception.stderr_tail)

    def test_hung_server_times_out(self) -> None:
        c = self.start("--budget", "10", timeout=1.0)
        c.initialize()
        assert c.process is not None
        os.kill(c.process.pid, signal.SIGSTOP)
        try:
            t0 = time.monotonic()
            with self.assertRaises(kc.ServerTimeout):
                c.status()
            self.assertLess(time.monotonic() - t0, 5.0)
        finally:
            os.kill(c.process.pid, signal.SIGCONT)

    def test_ask_latency_at_150_evaluations(self) -> None:
        c = self.start("--budget", "150")
        c.initialize()
        latencies: List[float] = []
        t = c.ask().trials[0]
        while True:
            t0 = time.perf_counter()
            c.tell(t, branin(t.x))
            batch = c.ask()
            latencies.append(time.perf_counter() - t0)
            if not batch.trials:
                break
            t = batch.trials[0]
        st = c.status()
        self.assertEqual(st["evaluations"], 150)
        self.assertEqual(st["phase"], "done")
        best = c.best()
        self.assertLess(best["y"], 0.5)
        # The last 20 tell→ask round trips are the ones with about 150 points in the model.
        tail = latencies[-21:-1]
        print(f"\nask latency (tell sent -> next ask answered), {len(latencies)} rounds: "
              f"median {statistics.median(latencies) * 1e3:.1f} ms over the run, "
              f"median {statistics.median(tail) * 1e3:.1f} ms / max {max(tail) * 1e3:.1f} ms "
              f"over the last 20 (130-150 evaluations); best y = {best['y']:.4f}",
              file=sys.stderr)
        self.assertEqual(c.close(), 0)


if __name__ == "__main__":
    unittest.main()
