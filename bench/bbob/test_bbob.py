"""Tests of the benchmark's scoring, cache, problem set and trace reader (no optimizer runs).

    /work/venv-peers/bin/python -m unittest -v bench/bbob/test_bbob.py
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402

import problems  # noqa: E402
import results  # noqa: E402
import score  # noqa: E402
import trace_run as run_trace  # noqa: E402
from problems import Key  # noqa: E402


def record(values, f_opt=0.0, key=Key(1, 3, 2)):
    return results.Record(method="m", key=key, seed=key.seed, budget=len(values),
                          evaluations=len(values), wall_s=0.0, cpu_s=0.0, f_opt=f_opt, version="v",
                          trace=results.improvements(values))


class Targets(unittest.TestCase):
    def test_the_51_targets_are_10_to_the_2_down_to_minus_8(self):
        self.assertEqual(score.TARGET_DELTAS.size, 51)
        self.assertAlmostEqual(score.TARGET_DELTAS[0], 100.0)
        self.assertAlmostEqual(score.TARGET_DELTAS[-1], 1e-8)
        steps = np.diff(score.TARGET_EXPONENTS)
        self.assertTrue(np.allclose(steps, -0.2))

    def test_fraction_counts_targets_at_or_above_the_gap(self):
        # delta 1e-3 reaches k = 2, 1.8, ..., -3: 26 targets (k = -3 itself included).
        self.assertAlmostEqual(score.fraction_reached(1e-3), 26 / 51)
        self.assertAlmostEqual(score.fraction_reached(0.0), 1.0)
        self.assertAlmostEqual(score.fraction_reached(-1e-12), 1.0)
        self.assertAlmostEqual(score.fraction_reached(100.0), 1 / 51)
        self.assertAlmostEqual(score.fraction_reached(100.1), 0.0)
        self.assertAlmostEqual(score.fraction_reached(float("inf")), 0.0)
        self.assertAlmostEqual(score.fraction_reached(float("nan")), 0.0)
        # Just above 10^-1 misses it: 15 targets (k = 2 .. -0.8).
        self.assertAlmostEqual(score.fraction_reached(0.1000001), 15 / 51)

    def test_run_score_uses_the_best_within_the_evaluations_considered(self):
        r = record([50.0, 200.0, 0.5, 1e-9], f_opt=-10.0)
        # Values are absolute; the gap is f - f_opt.
        self.assertAlmostEqual(score.run_score(r, 1), score.fraction_reached(60.0))
        self.assertAlmostEqual(score.run_score(r, 2), score.fraction_reached(60.0))
        self.assertAlmostEqual(score.run_score(r, 3), score.fraction_reached(10.5))
        self.assertAlmostEqual(score.run_score(r), score.fraction_reached(10.000000001))
        self.assertEqual(score.run_score(r, 0), 0.0)

    def test_ecdf_curve_maps_evaluations_per_dim_to_counts(self):
        d2 = record([1.0, 1e-9, 1e-9, 1e-9], key=Key(1, 3, 2))
        # x = 0.5 -> 1 evaluation (delta 1: 11 targets); x = 1 -> 2 evaluations (all 51).
        curve = score.ecdf_curve([d2], [0.4, 0.5, 1.0])
        self.assertEqual(curve[0], 0.0)
        self.assertAlmostEqual(curve[1], 11 / 51)
        self.assertAlmostEqual(curve[2], 1.0)


class Tables(unittest.TestCase):
    """Synthetic runs with known fractions: the tables aggregate them as stated."""

    def setUp(self):
        # krigopt reaches delta 1e-3 (26/51) on f1 and 1e2 (1/51) on f8; egobox 1e-8 (51/51)
        # on f1 only (it ran d = 2 alone); pysot delta 1 (11/51) everywhere.
        keys = [Key(1, 3, 2), Key(8, 3, 2), Key(1, 3, 5), Key(8, 3, 5)]
        delta_k = {1: 1e-3, 8: 100.0}
        self.keys = keys
        self.runs = {
            "krigopt": {k: record([delta_k[k.fid]], key=k) for k in keys},
            "egobox": {k: record([1e-8], key=k) for k in keys if k.dim == 2},
            "pysot": {k: record([1.0], key=k) for k in keys},
        }

    def row(self, table, label):
        for line in table.splitlines():
            cells = [c.strip() for c in line.strip("|").split("|")]
            if cells[0] == label:
                return cells
        self.fail(f"no row {label!r} in\n{table}")

    def test_score_table_means_and_ratios(self):
        t = score.score_table(self.runs, ["krigopt", "pysot"], self.keys)
        k_all = (26 / 51 + 1 / 51) / 2
        self.assertEqual(self.row(t, "**all**"),
                         ["**all**", "4", f"{k_all:.3f}", f"{11 / 51:.3f}",
                          f"{k_all / (11 / 51):.2f}×"])
        self.assertEqual(self.row(t, "f1 sphere")[2], f"{26 / 51:.3f}")
        self.assertEqual(self.row(t, "moderate f6-9")[1], "2")

    def test_gap_table_lists_only_the_cells_krigopt_loses(self):
        sub = [k for k in self.keys if k.dim == 2]
        t = score.gap_table(self.runs, "egobox", sub)
        self.assertEqual(self.row(t, "f8 Rosenbrock")[1:], ["2", f"{1 / 51:.3f}", "1.000",
                                                           f"{50 / 51:.3f}"])
        self.assertIn("2 of 2 (function, d) cells below egobox", t)
        self.assertIn(f"cost krigopt {((25 / 51) + (50 / 51)) / 2:.3f}", t)

    def test_gap_table_scores_the_better_of_the_two_on_each_problem(self):
        # f1: krigopt 26/51 beats pysot's 11/51; f8: pysot's 11/51 beats krigopt's 1/51.
        t = score.gap_table(self.runs, "pysot", self.keys)
        better = (26 / 51 + 11 / 51) / 2
        self.assertIn(f"The better of krigopt and pysot on each problem would score "
                      f"{better:.3f}, {better / (11 / 51):.2f}× pysot.", t)

    def test_function_dim_table_dashes_where_a_method_did_not_run(self):
        t = score.function_dim_table(self.runs, ["krigopt", "egobox"], self.keys)
        header = t.splitlines()[0]
        self.assertIn("egobox d=2", header)
        self.assertNotIn("egobox d=5", header)
        self.assertEqual(self.row(t, "f1"), ["f1", f"{26 / 51:.3f}", "1.000", f"{26 / 51:.3f}"])

    def test_delta_table_shows_the_median_final_gap(self):
        runs = {"m": {Key(1, i, 2): record([g], key=Key(1, i, 2))
                      for i, g in zip((3, 4, 5), (1e-2, 5e-6, 3.0))}}
        t = score.function_dim_table(runs, ["m"], list(runs["m"]), cell="delta")
        self.assertEqual(self.row(t, "f1"), ["f1", "1.0e-02"])


class Cache(unittest.TestCase):
    def test_improvements_keep_the_running_minimum(self):
        vals = [5.0, 7.0, 3.0, 3.0, 4.0, -1.0]
        t = results.improvements(vals)
        self.assertEqual(t, ((1, 5.0), (3, 3.0), (6, -1.0)))
        r = record(vals)
        for n in range(1, len(vals) + 1):
            self.assertEqual(r.best_at(n), min(vals[:n]))
        self.assertEqual(r.best_at(0), math.inf)

    def test_save_and_load_round_trip_bit_for_bit(self):
        rng = np.random.default_rng(7)
        vals = list(rng.normal(size=40) * 10.0 ** rng.uniform(-12, 4, size=40))
        recs = {Key(3, 4, 5): record(vals, f_opt=-247.11, key=Key(3, 4, 5)),
                Key(1, 3, 2): record([1.0 / 3.0], key=Key(1, 3, 2))}
        recs = {k: results.Record(**{**r.__dict__, "method": "x"}) for k, r in recs.items()}
        with tempfile.TemporaryDirectory() as tmp:
            results.save(tmp, "x", recs)
            back = results.load(tmp, "x")
        self.assertEqual(back, recs)

    def test_a_non_improving_trace_is_rejected_with_its_place(self):
        with self.assertRaisesRegex(ValueError, "here: trace is not a strictly improving"):
            results.decode_trace("1:3.0;2:4.0", "here")


class Arguments(unittest.TestCase):
    """Problems the suite lacks are refused before any run, naming the flag and the values."""

    def refused(self, argv):
        import contextlib
        import io
        import run
        err = io.StringIO()
        with contextlib.redirect_stderr(err), self.assertRaises(SystemExit) as stop:
            run.parse_args(argv)
        self.assertEqual(stop.exception.code, 2)
        return err.getvalue()

    def test_instances_dimensions_and_functions_outside_the_suite(self):
        self.assertIn("--instances: 16, 17 not in the bbob suite, which holds 1-15",
                      self.refused(["--instances", "14-17"]))
        self.assertIn("--egobox-dims: 4 not in the bbob suite, which holds d = 2, 3, 5, 10",
                      self.refused(["--egobox-dims", "2,4"]))
        self.assertIn("--functions: 0, 25 not in the bbob suite, which holds 1-24",
                      self.refused(["--functions", "0,25"]))

    def test_the_defaults_and_the_suite_limits_are_accepted(self):
        import run
        args = run.parse_args(["--instances", "1-15", "--dims", "2,3,5,10,20,40"])
        self.assertEqual(args.instances, list(range(1, 16)))
        self.assertEqual(run.parse_args([]).instances, [3, 4, 5, 6, 7])


class Problems(unittest.TestCase):
    def test_f_opt_is_the_minimum_bbob_value(self):
        # The BBOB generator rounds f_opt to 2 decimals (Hansen et al. 2009, RR-6829); the
        # sphere's value at x_opt is exactly f_opt and every other point is above it.
        key = Key(1, 3, 5)
        fopt = problems.f_opt(key)
        self.assertEqual(round(fopt, 2), fopt)
        p = problems.problem(key)
        rng = np.random.default_rng(1)
        for x in rng.uniform(-5, 5, size=(50, 5)):
            self.assertGreater(p(x), fopt)

    def test_f_opt_leaves_no_file_behind(self):
        before = set(os.listdir("."))
        problems.f_opt(Key(8, 4, 2))
        self.assertEqual(set(os.listdir(".")), before)

    def test_seeds_are_per_function_and_instance(self):
        self.assertEqual(Key(7, 3, 2).seed, Key(7, 3, 10).seed)
        seeds = {Key(f, i, 2).seed for f in problems.FUNCTIONS for i in problems.INSTANCES}
        self.assertEqual(len(seeds), 24 * 5)


class Trace(unittest.TestCase):
    # A journal as `serve --out` writes it: a header line, design and strategy trials told out
    # of order, a failure, the closing recommendation and a re-evaluation of the best point.
    JOURNAL = [
        '{"kind":"header","version":3}',
        '{"trial":1,"origin":"design","status":"ok","y":-7.5,"best_y":-8.0}',
        '{"trial":0,"origin":"design","status":"ok","y":-8.0,"best_y":-8.0}',
        '',
        '{"trial":2,"origin":"strategy","status":"failed","y":null,"best_y":-8.0,'
        '"diagnostics":{"weight":0.75,"sigma_scale":0.5,"cycle":0,"correlation":"gauss",'
        '"theta":[2.0,3.5]}}',
        '{"trial":3,"origin":"strategy","status":"ok","y":-9.75,"best_y":-9.75,'
        '"diagnostics":{"weight":1.0,"sigma_scale":0.25,"local_radius":0.1,"cycle":0,'
        '"correlation":"matern52","theta":[4.0,1.0]}}',
        '{"kind":"recommendation","evaluations":4,"best_observed":3}',
        '{"kind":"reevaluation","trial":3,"index":0,"seed":7,"status":"ok","y":-9.5}',
    ]

    def test_rows_are_the_told_trials_in_order_with_gaps_to_f_opt(self):
        rows = run_trace.rows_from_journal(self.JOURNAL, f_opt=-10.0)
        self.assertEqual([r["trial"] for r in rows], [0, 1, 2, 3])
        self.assertEqual([r["gap"] for r in rows], [2.0, 2.5, None, 0.25])
        self.assertEqual([r["best_gap"] for r in rows], [2.0, 2.0, 2.0, 0.25])
        self.assertIsNone(rows[0]["weight"])
        self.assertEqual((rows[2]["weight"], rows[2]["step_scale"], rows[2]["local_radius"]),
                         (0.75, 0.5, None))
        self.assertEqual((rows[3]["local_radius"], rows[3]["correlation"], rows[3]["theta"]),
                         (0.1, "matern52", [4.0, 1.0]))

    def test_a_row_without_diagnostics_prints_blank_cells(self):
        rows = run_trace.rows_from_journal(self.JOURNAL, f_opt=-10.0)
        design = run_trace.format_row(rows[0]).split()
        self.assertEqual(design, ["0", "design", "2.000e+00", "2.00e+00"])
        local = run_trace.format_row(rows[3]).split()
        self.assertEqual(local, ["3", "strategy", "2.500e-01", "2.50e-01", "1.00", "0.25000",
                                 "1.00e-01", "0", "matern52", "4", "1"])


if __name__ == "__main__":
    unittest.main()
