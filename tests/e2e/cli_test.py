"""End-to-end: the `frametree` CLI against the real frametree-server.

Text output is compared with golden files in golden/ (regenerate with FRAMETREE_UPDATE_GOLDEN=1
after checking the difference by hand); JSON output is parsed and checked against values
computed here from the poses the test put (not copied from the program's output).
"""

import json
import math
import os
import socket
import subprocess
import tempfile
import time
import unittest

import ft_e2e
from ft_e2e import ServerProcess, cli

HERE = os.path.dirname(os.path.abspath(__file__))
GOLDEN = os.path.join(HERE, "golden")
REPO = os.path.dirname(os.path.dirname(HERE))
EXAMPLE_TREE = os.path.join(REPO, "docs", "examples", "tree.yaml")
# Printed with 6 decimals; comparisons of parsed JSON doubles use 1e-9 (round-off of a few
# products of unit quaternions is ~1e-15).
TOL = 1e-9


def golden(test, name, text):
    path = os.path.join(GOLDEN, name)
    if os.environ.get("FRAMETREE_UPDATE_GOLDEN") == "1":
        with open(path, "w") as f:
            f.write(text)
    with open(path) as f:
        expected = f.read()
    test.assertEqual(text, expected, f"output differs from golden/{name}")


def ok(test, *args, server, stdin=None):
    argv = [ft_e2e.CLI, f"--server={server}", *args]
    r = subprocess.run(argv, capture_output=True, text=True, timeout=60, input=stdin)
    test.assertEqual(r.returncode, 0, f"{args}: {r.stderr}")
    return r.stdout


def rot_z(angle, v):
    c, s = math.cos(angle), math.sin(angle)
    return [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]


class CliTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.server = ServerProcess()
        cls.addr = cls.server.address
        code, out, err = cli("load", EXAMPLE_TREE, server=cls.addr)
        if code != 0 or out != "loaded 5 frames: revision 1\n":
            cls.server.__exit__()  # tearDownClass does not run when setUpClass fails
            raise AssertionError(f"load failed ({code}): {out}{err}")

    @classmethod
    def tearDownClass(cls):
        cls.server.stop()
        cls.server.__exit__()

    # ---- golden text output

    def test_tree_text_and_dot(self):
        golden(self, "tree.txt", ok(self, "tree", server=self.addr))
        golden(self, "tree_base_link.txt", ok(self, "tree", "base_link", server=self.addr))
        golden(self, "tree.dot", ok(self, "tree", "--dot", server=self.addr))

    def test_get(self):
        golden(self, "get_camera.txt", ok(self, "get", "camera", server=self.addr))
        golden(self, "get_gripper.txt", ok(self, "get", "gripper", server=self.addr))

    def test_lookup_text(self):
        golden(self, "lookup_world_camera.txt",
               ok(self, "lookup", "world", "camera", "--matrix", "--path", server=self.addr))
        golden(self, "lookup_at.txt",
               ok(self, "lookup", "world", "gripper", "--at", "2026-01-01T00:00:00.5Z",
                  server=self.addr))
        golden(self, "lookup_latest_common.txt",
               ok(self, "lookup", "lidar", "gripper", "--latest-common", server=self.addr))

    def test_compose_text(self):
        golden(self, "compose.txt",
               ok(self, "compose", "world:base_link", "base_link:camera", "pose:0,0,1^-1",
                  server=self.addr))

    def test_apply_from_args_csv_and_stdin_agree(self):
        from_args = ok(self, "apply", "world", "lidar", "1,0,0", "-1,2,0.5", server=self.addr)
        golden(self, "apply.txt", from_args)
        with tempfile.NamedTemporaryFile("w", suffix=".csv", delete=False) as f:
            f.write("# x,y,z\n1,0,0\n\n-1 2 0.5\n")
            path = f.name
        try:
            self.assertEqual(ok(self, "apply", "world", "lidar", "--csv", path,
                                server=self.addr), from_args)
        finally:
            os.unlink(path)
        self.assertEqual(ok(self, "apply", "world", "lidar", server=self.addr,
                            stdin="1,0,0\n-1,2,0.5\n"), from_args)

    # ---- JSON output, checked against independently computed values

    def test_lookup_json_matches_the_tree(self):
        out = ok(self, "--json", "lookup", "world", "lidar", server=self.addr)
        self.assertEqual(out.count("\n"), 1)
        j = json.loads(out)
        # X_world_lidar = X_world_base * X_base_lidar: base at (2,1,0) turned 90° about z.
        t = [a + b for a, b in zip([2.0, 1.0, 0.0], rot_z(math.pi / 2, [0.2, 0.0, 0.4]))]
        for got, want in zip(j["translation"], t):
            self.assertAlmostEqual(got, want, delta=TOL)
        self.assertAlmostEqual(j["quaternion"]["w"], math.cos(math.pi / 4), delta=TOL)
        self.assertAlmostEqual(j["quaternion"]["z"], math.sin(math.pi / 4), delta=TOL)
        self.assertAlmostEqual(j["rpy"][2], math.pi / 2, delta=TOL)
        self.assertEqual(j["revision"], 1)
        self.assertIsNone(j["time"])

    def test_apply_json(self):
        j = json.loads(ok(self, "--json", "apply", "world", "base_link", "1,0,0",
                          server=self.addr))
        for got, want in zip(j["points"][0], [2.0, 2.0, 0.0]):
            self.assertAlmostEqual(got, want, delta=TOL)

    def test_tree_json_lists_every_frame_parents_first(self):
        j = json.loads(ok(self, "--json", "tree", "base_link", server=self.addr))
        names = [f["name"] for f in j["frames"]]
        self.assertEqual(names[0], "base_link")
        self.assertEqual(sorted(names[1:]), ["camera", "gripper", "lidar"])

    def test_stats(self):
        j = json.loads(ok(self, "--json", "stats", server=self.addr))
        self.assertGreaterEqual(j["frames"], 5)
        self.assertIn("Lookup", [m["method"] for m in j["methods"]])
        self.assertIn("frames", ok(self, "stats", server=self.addr))

    # ---- errors and exit codes

    def test_error_classes_and_exit_codes(self):
        cases = [
            (["lookup", "world", "nosuch"], 4, "NOT_FOUND"),
            (["get", "nosuch"], 4, "NOT_FOUND"),
            (["delete", "base_link"], 6, "FAILED_PRECONDITION"),
            (["put", "bad", "--parent=world", "--quaternion=1,1,0,0"], 5, "INVALID_ARGUMENT"),
            (["put", "bad", "--parent=world", "--rpy=1,2"], 5, "INVALID_ARGUMENT"),
            (["put", "bad name", "--parent=world", "--static"], 5, "INVALID_ARGUMENT"),
            (["lookup", "world", "gripper", "--at", "2020-01-01T00:00:00Z"], 6, "OUT_OF_RANGE"),
            (["lookup", "world", "gripper", "--at", "yesterday"], 5, "INVALID_ARGUMENT"),
            (["tree", "--at-revision", "999"], 6, "OUT_OF_RANGE"),
        ]
        for args, code, name in cases:
            got, out, err = cli(*args, server=self.addr)
            self.assertEqual(got, code, f"{args}: {err}")
            self.assertTrue(err.startswith(f"frametree: {name}: "), f"{args}: {err}")
            self.assertEqual(out, "")

    def test_usage_errors(self):
        for args in (["lookup", "world"], ["put"], ["apply", "world"], ["frobnicate"]):
            code, _, err = cli(*args, server=self.addr)
            self.assertEqual(code, 2, f"{args}: {err}")

    def test_server_from_environment(self):
        env = dict(os.environ, FRAMETREE_SERVER=self.addr)
        r = subprocess.run([ft_e2e.CLI, "health"], capture_output=True, text=True, env=env,
                           timeout=30)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertEqual(r.stdout, f"{self.addr} SERVING\n")

    def test_help_lists_every_command(self):
        r = subprocess.run([ft_e2e.CLI, "--help"], capture_output=True, text=True, timeout=30)
        text = r.stdout + r.stderr
        for word in ("put", "load", "delete", "get", "tree", "lookup", "apply", "compose",
                     "watch", "health", "stats", "--latest_common", "--at_revision", "--dot",
                     "--matrix", "--static", "--stamp", "Exit codes"):
            self.assertIn(word, text)


class PutTest(unittest.TestCase):
    """Writes, on a server of their own (CliTest's tree stays as loaded, for the goldens)."""

    def setUp(self):
        self.server = ServerProcess()
        ok(self, "put", "world", server=self.server.address)

    def tearDown(self):
        self.server.stop()
        self.server.__exit__()

    def test_rotation_forms_agree(self):
        server = self.server
        # The same rotation, 60° about z, in each form the CLI accepts.
        forms = [
            ["--quaternion", f"{math.cos(math.pi / 6)},0,0,{math.sin(math.pi / 6)}"],
            ["--rpy", "0,0,60", "--degrees"],
            ["--rpy", f"0,0,{math.pi / 3}"],
            ["--axis-angle", "0,0,2,60", "--degrees"],
        ]
        for i, form in enumerate(forms):
            name = f"rot_form_{i}"
            ok(self, "put", name, "--parent=world", "--static", "--translation", "1,2,3", *form,
               server=server.address)
            j = json.loads(ok(self, "--json", "lookup", "world", name, server=server.address))
            self.assertAlmostEqual(j["quaternion"]["w"], math.cos(math.pi / 6), delta=1e-9)
            self.assertAlmostEqual(j["quaternion"]["z"], math.sin(math.pi / 6), delta=1e-9)
            self.assertAlmostEqual(j["axis_angle"]["angle"], math.pi / 3, delta=1e-9)
            for got, want in zip(j["translation"], [1.0, 2.0, 3.0]):
                self.assertAlmostEqual(got, want, delta=TOL)
        ok(self, "delete", *[f"rot_form_{i}" for i in range(len(forms))], server=server.address)

    def test_put_dynamic_with_stamp_and_get_json(self):
        server = self.server
        ok(self, "put", "probe", "--parent", "world", "--translation=0,0,1",
           "--stamp", "1767225600.25", server=server.address)
        j = json.loads(ok(self, "--json", "get", "probe", server=server.address))
        self.assertEqual(j["kind"], "dynamic")
        self.assertEqual(j["newest_stamp"], "2026-01-01T00:00:00.25Z")
        self.assertEqual(j["sample_count"], 1)
        ok(self, "delete", "probe", server=server.address)


    def test_load_json_and_bad_files(self):
        server = self.server
        doc = {"frames": [  # children before parents: the CLI orders them
            {"name": "tool", "parent": "arm", "translation": [0, 0, 0.1]},
            {"name": "arm", "parent": "world", "translation": [1, 0, 0],
             "axis_angle": {"axis": [0, 0, 1], "angle_deg": 90}},
        ]}
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "tree.json")
            with open(path, "w") as f:
                json.dump(doc, f)
            self.assertEqual(ok(self, "load", path, server=server.address),
                             "loaded 2 frames: revision 2\n")
            j = json.loads(ok(self, "--json", "lookup", "world", "tool", server=server.address))
            for got, want in zip(j["translation"], [1.0, 0.0, 0.1]):
                self.assertAlmostEqual(got, want, delta=TOL)
            bad = os.path.join(d, "bad.yaml")
            for text, message in [
                ("frames:\n  - name: x\n    parent: world\n    rpy_degs: [0, 0, 1]\n",
                 "frames[0]: unknown key 'rpy_degs'"),
                ("frames:\n  - name: x\n    quaternion: [1, 0, 0, 0]\n",
                 "frames[0].quaternion: expected {w: .., x: .., y: .., z: ..}"),
                ("frames: [\n", "YAML:"),
            ]:
                with open(bad, "w") as f:
                    f.write(text)
                code, out, err = cli("load", bad, server=server.address)
                self.assertEqual(code, 5, err)
                self.assertIn(message, err)


class WatchTest(unittest.TestCase):
    """Each test has its own server: watch output depends on the revisions."""

    def spawn(self, address, *args):
        """Starts `frametree --server=ADDRESS watch ARGS`; killed by its pid if still running."""
        p = subprocess.Popen([ft_e2e.CLI, f"--server={address}", "watch", *args],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

        def reap():
            if p.poll() is None:
                p.kill()
                p.wait()
            p.stdout.close()
            p.stderr.close()

        self.addCleanup(reap)
        return p

    def watch(self, server, *args):
        return self.spawn(server.address, *args)

    def test_watch_tree_one_line_per_event(self):
        with ServerProcess() as server:
            w = self.watch(server, "--count=3")
            first = w.stdout.readline()  # the snapshot (revision 0) first, then two writes
            ok(self, "put", "world", server=server.address)
            ok(self, "put", "a", "--parent=world", "--static", "--translation=1,0,0",
               server=server.address)
            out, err = w.communicate(timeout=30)
            self.assertEqual(w.returncode, 0, err)
            golden(self, "watch_tree.txt", first + out)

    def test_watch_tree_json_from_revision(self):
        with ServerProcess() as server:
            ok(self, "put", "world", server=server.address)
            ok(self, "put", "a", "--parent=world", "--static", server=server.address)
            ok(self, "delete", "a", server=server.address)
            w = self.watch(server, "--json", "--from-revision=1", "--count=2")
            out, err = w.communicate(timeout=30)
            self.assertEqual(w.returncode, 0, err)
            lines = [json.loads(line) for line in out.splitlines()]
            self.assertEqual([e["revision"] for e in lines], [2, 3])
            self.assertEqual(lines[0]["changes"][0]["kind"], "created")
            self.assertEqual(lines[1]["changes"][0]["kind"], "deleted")
            self.assertFalse(lines[0]["snapshot"])

    def test_watch_transform(self):
        with ServerProcess() as server:
            ok(self, "put", "world", server=server.address)
            ok(self, "put", "arm", "--parent=world", "--translation=1,0,0",
               "--stamp=1767225600", server=server.address)
            w = self.watch(server, "world", "arm", "--count=2")
            first = w.stdout.readline()  # the current value, then the change
            ok(self, "put", "arm", "--parent=world", "--translation=2,0,0",
               "--stamp=1767225601", server=server.address)
            out, err = w.communicate(timeout=30)
            self.assertEqual(w.returncode, 0, err)
            golden(self, "watch_transform.txt", first + out)

    def test_watch_duration_ends_cleanly(self):
        with ServerProcess() as server:
            start = time.monotonic()
            w = self.watch(server, "--duration=1s")
            out, err = w.communicate(timeout=30)
            self.assertEqual(w.returncode, 0, err)
            self.assertGreaterEqual(time.monotonic() - start, 1.0)
            self.assertEqual(out, "revision 0 snapshot: (no frames)\n")

    def test_watch_stops_when_a_restarted_server_lost_its_history(self):
        # The server restarts on the same port with an empty tree (--store=memory): the watch cannot resume
        # from revision 2 there (the revisions started over), so it stops with OUT_OF_RANGE
        # rather than print a history that is not the one it followed.
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        listen = f"127.0.0.1:{port}"
        first = ServerProcess(listen=listen)
        try:
            ok(self, "put", "world", server=listen)
            w = self.spawn(listen)
            printed = w.stdout.readline()  # the snapshot: the watch is running
            first.stop()
        finally:
            first.__exit__()
        with ServerProcess(listen=listen):
            out, err = w.communicate(timeout=30)
        self.assertEqual(w.returncode, 6, err)
        self.assertIn("reconnecting", err)
        self.assertIn("OUT_OF_RANGE", err)
        self.assertEqual(printed + out, "revision 1 snapshot: created world (root: "
                                        "t=[0.000, 0.000, 0.000] rpy_deg=[0.000, 0.000, "
                                        "0.000])\n")

    def test_watch_resumes_across_a_restart_with_a_durable_store(self):
        # With the SQLite store the restarted server has the same history: the watch resumes
        # after the last revision it printed, and prints the next one exactly once.
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        listen = f"127.0.0.1:{port}"
        with tempfile.TemporaryDirectory() as d:
            store = f"--store={os.path.join(d, 'ft.db')}"
            first = ServerProcess(store, listen=listen)
            try:
                ok(self, "put", "world", server=listen)
                w = self.spawn(listen, "--count=2")
                printed = w.stdout.readline()
                self.assertEqual(first.stop(), 0)
            finally:
                first.__exit__()
            with ServerProcess(store, listen=listen) as second:
                ok(self, "put", "a", "--parent=world", "--static", "--translation=0,1,0",
                   server=listen)
                out, err = w.communicate(timeout=60)
                second.stop()
        self.assertEqual(w.returncode, 0, err)
        self.assertIn("reconnecting", err)
        self.assertEqual(printed + out,
                         "revision 1 snapshot: created world (root: t=[0.000, 0.000, 0.000] "
                         "rpy_deg=[0.000, 0.000, 0.000])\n"
                         "revision 2: created a (world: t=[0.000, 1.000, 0.000] "
                         "rpy_deg=[0.000, 0.000, 0.000])\n")


if __name__ == "__main__":
    unittest.main()
