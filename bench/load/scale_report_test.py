#!/usr/bin/python3
"""The scale report's criteria (scale_report.py): a run that meets every criterion passes every
check; making one figure miss its criterion fails that check and no other; a size that was not
run or failed is reported as such. Pure Python, no server.

  scale_report_test.py
"""
import copy
import json
import os
import sys
import tempfile
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import scale_report  # noqa: E402


def row(n, restart_s, list_s, load_rss, restart_rss, write_p99=500.0, lookup_p99=300.0,
        reply=1 << 20):
    median = {"load_s": n / 4e4, "load_frames_per_s": 4e4, "restart_s": restart_s,
              "list_s": list_s, "load_rss_bytes": load_rss, "restart_rss_bytes": restart_rss,
              "list_largest_reply_bytes": reply, "watch_largest_event_bytes": reply,
              "list_pages": 1, "watch_snapshot_events": 1,
              "grpcio_list_s": n / 2e4, "grpcio_list_frames": n, "grpcio_list_pages": n / 1000}
    for phase in ("after_load", "after_restart"):
        median[f"write_{phase}_p50_us"] = 200.0
        median[f"write_{phase}_p99_us"] = write_p99
        median[f"lookup_{phase}_p50_us"] = 100.0
        median[f"lookup_{phase}_p99_us"] = lookup_p99
    return {"frames": n, "median": median, "errors": []}


def passing():
    # Linear growth (10x the frames, 10x the time), flat latencies, small replies.
    return [row(10 ** 4, 0.05, 0.02, 30e6, 25e6), row(10 ** 5, 0.4, 0.2, 120e6, 100e6),
            row(10 ** 6, 4.0, 2.0, 900e6, 700e6)]


def by_name(results):
    return {c["check"]: c["met"] for c in results}


class ScaleChecks(unittest.TestCase):
    def test_a_linear_run_passes_every_check(self):
        results = scale_report.checks(passing())
        # restart, list, 4 latencies, RSS, 1e6 restart, 3 reply sizes, 3 grpcio listings.
        self.assertEqual(len(results), 14)
        self.assertTrue(all(c["met"] is True for c in results),
                        [scale_report.check_line(c) for c in results])

    def assert_only_failure(self, rows, fragment):
        results = scale_report.checks(rows)
        failed = [c["check"] for c in results if c["met"] is False]
        self.assertEqual(len(failed), 1, [scale_report.check_line(c) for c in results])
        self.assertIn(fragment, failed[0])

    def test_each_criterion_fails_alone(self):
        cases = [
            # 1e5 -> 1e6 restart 12x (limit 11x), still under 5 s.
            (2, "restart_s", 4.8, "restart to SERVING growth 1e5 -> 1e6"),
            (2, "list_s", 2.3, "full ListFrames growth 1e5 -> 1e6"),
            (2, "load_rss_bytes", 1.6 * 700e6, "RSS after load"),
            (2, "write_after_load_p99_us", 760.0, "write p99 after load"),
            (2, "write_after_restart_p99_us", 760.0, "write p99 after restart"),
            (2, "lookup_after_load_p99_us", 460.0, "lookup p99 after load"),
            (2, "lookup_after_restart_p99_us", 460.0, "lookup p99 after restart"),
            (1, "list_largest_reply_bytes", 5 << 20, "reply and WatchTree event at 1e5"),
            (0, "watch_largest_event_bytes", 5 << 20, "reply and WatchTree event at 1e4"),
        ]
        for index, key, value, fragment in cases:
            with self.subTest(key=key):
                rows = copy.deepcopy(passing())
                rows[index]["median"][key] = value
                self.assert_only_failure(rows, fragment)

    def test_latency_growth_is_judged_against_the_smallest_size(self):
        rows = passing()
        for r in rows[1:]:
            r["median"]["write_after_restart_p99_us"] = 760.0  # 1e5 already as slow as 1e6
        self.assert_only_failure(rows, "write p99 after restart: 1e6 over 1e4")

    def test_restart_over_5_s_at_1e6_fails_even_when_linear(self):
        rows = passing()
        rows[1]["median"]["restart_s"] = 0.6
        rows[2]["median"]["restart_s"] = 6.0  # 10x: linear, but over 5 s
        self.assert_only_failure(rows, "restart of 1e6 frames <= 5 s")

    def test_limits_follow_the_sizes_run(self):
        rows = [row(10 ** 3, 0.01, 0.002, 20e6, 20e6), row(10 ** 4, 0.05, 0.023, 30e6, 25e6)]
        results = scale_report.checks(rows)
        self.assertIn("full ListFrames growth 1e3 -> 1e4 <= 11x (linear)", by_name(results))
        self.assertFalse(by_name(results)["full ListFrames growth 1e3 -> 1e4 <= 11x (linear)"])
        # No 1e6 run: not measured rather than passed.
        self.assertIsNone(by_name(results)["restart of 1e6 frames <= 5 s"])
        # 3x the frames: 3.3x the time at most.
        rows = [row(10 ** 4, 0.1, 0.02, 30e6, 25e6), row(3 * 10 ** 4, 0.34, 0.06, 40e6, 30e6)]
        names = by_name(scale_report.checks(rows))
        self.assertFalse(names["restart to SERVING growth 1e4 -> 3e4 <= 3.3x (linear)"])
        self.assertTrue(names["full ListFrames growth 1e4 -> 3e4 <= 3.3x (linear)"])

    def test_a_failed_size_is_reported_and_left_out_of_the_growth(self):
        rows = passing()
        rows[2] = {"frames": 10 ** 6, "median": {}, "errors": ["DEADLINE_EXCEEDED: restart"]}
        results = scale_report.checks(rows)
        names = by_name(results)
        self.assertIs(names["run at 1e6 completed"], False)
        self.assertIsNone(names["restart of 1e6 frames <= 5 s"])
        self.assertIn("restart to SERVING growth 1e4 -> 1e5 <= 11x (linear)", names)
        md = scale_report.markdown({"machine": "m", "date": "d", "commit": "c", "command": "x",
                                    "elapsed": "1 s"}, {"repeats": 1}, rows, results)
        self.assertIn("| 1e6 | failed: DEADLINE_EXCEEDED: restart |", md)
        self.assertIn("FAIL run at 1e6 completed", md)

    def test_a_grpcio_listing_short_of_the_tree_fails_and_a_missing_one_is_not_measured(self):
        rows = passing()
        rows[2]["median"]["grpcio_list_frames"] = 10 ** 6 - 1000
        self.assert_only_failure(rows, "stock grpcio client (default limits) lists all 1e6")
        del rows[2]["median"]["grpcio_list_frames"]
        results = scale_report.checks(rows)
        self.assertIsNone(by_name(results)[
            "a stock grpcio client (default limits) lists all 1e6 frames"])
        self.assertFalse(any(c["met"] is False for c in results))

    def test_one_size_is_not_enough_for_growth(self):
        results = scale_report.checks(passing()[:1])
        self.assertIsNone(by_name(results)["growth criteria"])

    def test_size_names(self):
        self.assertEqual([scale_report.size_name(n) for n in (1000, 10 ** 4, 3 * 10 ** 5, 1234)],
                         ["1e3", "1e4", "3e5", "1234"])

    def test_the_script_writes_both_files(self):
        with tempfile.TemporaryDirectory() as d:
            src = os.path.join(d, "run.json")
            with open(src, "w") as f:
                json.dump({"scale": {"repeats": 3, "rows": passing()}}, f)
            out_json, out_md = os.path.join(d, "s.json"), os.path.join(d, "s.md")
            sys.argv = ["scale_report.py", f"--scale={src}", f"--out-json={out_json}",
                        f"--out-md={out_md}"]
            with open(os.devnull, "w") as null:
                stdout, sys.stdout = sys.stdout, null
                try:
                    scale_report.main()
                finally:
                    sys.stdout = stdout
            with open(out_md) as f:
                md = f.read()
            self.assertEqual(md.count("- PASS "), 14)
            self.assertIn("| 1e6 | 25 s | 40,000 frames/s | 900.0 MB (900 B/frame", md)


if __name__ == "__main__":
    unittest.main()
