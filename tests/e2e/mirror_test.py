"""End-to-end: `frametree mirror` (client/mirror.h) following a real server through a crash.

* SQLite store: the mirror catches up with the CLI's writes; the server is SIGKILLed and
  restarted on the same port and file; the mirror reconnects and resumes (the same incarnation,
  no resync), then sees a write made after the restart.
* Memory store: after SIGKILL and a restart the server is a new, empty tree with a new
  incarnation; the mirror takes one fresh copy (resyncs 1) and then holds exactly the new
  server's frames at its revision.

Every process is started here, on loopback, and ended by its own pid; every wait is bounded.
"""

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
import unittest

import grpc

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "interop"))
from ft_proto import pb, pb_grpc  # noqa: E402
import ft_e2e  # noqa: E402
from ft_e2e import ServerProcess, cli  # noqa: E402

WAIT = 20.0  # seconds: the most any one condition below is waited for


class MirrorProcess:
    """`frametree mirror --json` as a child process; its status lines parsed as they come."""

    def __init__(self, address, *flags):
        self.proc = subprocess.Popen(
            [ft_e2e.CLI, f"--server={address}", "--json", "mirror", "--interval=0.1s", *flags],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.lines = []
        self.bad = []  # stdout lines that are not JSON objects
        self._changed = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            with self._changed:
                try:
                    self.lines.append(json.loads(line))
                except ValueError:
                    self.bad.append(line)
                self._changed.notify_all()
        with self._changed:
            self._changed.notify_all()

    def wait_for(self, what, predicate, timeout=WAIT):
        """The first status line from now on for which predicate(line) holds."""
        with self._changed:
            start = len(self.lines)
            found = []

            def check():
                for line in self.lines[start:]:
                    if predicate(line):
                        found.append(line)
                        return True
                return self.proc.poll() is not None

            self._changed.wait_for(check, timeout)
            if found:
                return found[0]
            last = self.lines[-1] if self.lines else None
        raise AssertionError(f"the mirror did not reach {what} within {timeout}s "
                             f"(exit code {self.proc.poll()}); last line: {last}")

    def stop(self):
        """SIGTERM, as Ctrl-C would: returns (exit code, stderr)."""
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=WAIT)
        finally:
            self.close()
        return self.proc.returncode, self.stderr

    def close(self):
        if self.proc.stdout.closed:
            return
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self._reader.join(timeout=10)
        self.stderr = self.proc.stderr.read()
        self.proc.stdout.close()
        self.proc.stderr.close()


def put(test, address, name, *flags):
    code, out, err = cli("--json", "put", name, *flags, server=address)
    test.assertEqual(code, 0, f"put {name}: {err}")
    return json.loads(out)["revision"]


def stats(address):
    with grpc.insecure_channel(address) as channel:
        return pb_grpc.FrameTreeStub(channel).GetStats(pb.GetStatsRequest(), timeout=10)


def kill(server):
    """SIGKILL: no shutdown, no goodbye to the mirror's stream."""
    server.proc.send_signal(signal.SIGKILL)
    server.proc.wait(timeout=10)


def restart(port, *flags):
    """A server on the port a killed one had (retried briefly while the port is not yet free)."""
    deadline = time.monotonic() + WAIT
    while True:
        try:
            return ServerProcess(*flags, listen=f"127.0.0.1:{port}")
        except RuntimeError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


class MirrorCliTest(unittest.TestCase):
    def test_resumes_after_a_durable_server_restarts(self):
        with tempfile.TemporaryDirectory() as d:
            db = os.path.join(d, "frametree.db")
            with ServerProcess(f"--store={db}") as server:
                address, port = server.address, server.port
                put(self, address, "world")
                mirror = MirrorProcess(address)
                try:
                    put(self, address, "base", "--parent=world", "--translation=1,0,0", "--static")
                    revision = put(self, address, "arm", "--parent=base", "--translation=0,0,1")
                    before = mirror.wait_for(
                        f"revision {revision}",
                        lambda s: s["state"] == "live" and s["revision"] >= revision)
                    self.assertEqual(before["frames"], 3)
                    self.assertEqual(before["resyncs"], 0)
                    self.assertEqual(before["reconnects"], 0)
                    self.assertGreater(before["bytes"], 0)
                    incarnation = before["incarnation"]
                    self.assertEqual(incarnation, stats(address).incarnation)
                    self.assertTrue(incarnation)

                    kill(server)
                    mirror.wait_for("a broken stream",
                                    lambda s: s["reconnects"] > 0 or s["state"] != "live")
                    with restart(port, f"--store={db}") as again:
                        self.assertEqual(stats(address).incarnation, incarnation,
                                         "a SQLite store keeps its incarnation across restarts")
                        resumed = mirror.wait_for(
                            "live again", lambda s: s["state"] == "live" and s["reconnects"] > 0)
                        self.assertEqual(resumed["incarnation"], incarnation)
                        self.assertEqual(resumed["resyncs"], 0, "resumed, not a fresh copy")
                        self.assertGreaterEqual(resumed["revision"], revision)
                        self.assertEqual(resumed["frames"], 3)

                        after = put(self, address, "tool", "--parent=arm", "--translation=0,0,0.2",
                                    "--static")
                        self.assertGreater(after, revision)
                        seen = mirror.wait_for(f"revision {after}",
                                               lambda s: s["revision"] >= after)
                        self.assertEqual(seen["frames"], 4)
                        self.assertEqual(seen["incarnation"], incarnation)
                        self.assertEqual(seen["resyncs"], 0)
                        self.assertGreater(seen["reconnects"], 0)
                        self.assertEqual(seen["state"], "live")
                        self.assertEqual(seen["behind"], 0)
                        self.assertEqual(seen["server_revision"], stats(address).revision)

                        code, err = mirror.stop()
                        self.assertEqual(code, 0, err)
                        self.assertEqual(mirror.bad, [])
                        self.assertEqual(again.stop(), 0)
                finally:
                    mirror.close()

    def test_resyncs_when_a_memory_server_restarts_empty(self):
        with ServerProcess("--store=memory") as server:
            address, port = server.address, server.port
            put(self, address, "world")
            put(self, address, "a", "--parent=world", "--static")
            revision = put(self, address, "b", "--parent=a", "--static")
            mirror = MirrorProcess(address)
            try:
                before = mirror.wait_for(
                    f"revision {revision}",
                    lambda s: s["state"] == "live" and s["revision"] >= revision)
                self.assertEqual(before["frames"], 3)
                first = before["incarnation"]
                self.assertEqual(first, stats(address).incarnation)

                kill(server)
                with restart(port, "--store=memory") as again:
                    second = stats(address).incarnation
                    self.assertNotEqual(second, first, "a memory store starts a new incarnation")
                    # A different tree on the new server: two frames instead of three.
                    put(self, address, "map")
                    latest = put(self, address, "odom", "--parent=map", "--translation=5,0,0",
                                 "--static")
                    now = stats(address)
                    self.assertEqual((now.revision, now.frames), (latest, 2))
                    copy = mirror.wait_for(
                        "the new server's tree",
                        lambda s: s["incarnation"] == second and s["revision"] >= latest)
                    self.assertEqual(copy["resyncs"], 1)
                    self.assertGreater(copy["reconnects"], 0)
                    self.assertEqual(copy["frames"], now.frames)
                    self.assertEqual(copy["revision"], now.revision)
                    self.assertEqual(copy["server_revision"], now.revision)
                    self.assertEqual(copy["state"], "live")

                    # And it follows the new server from there.
                    more = put(self, address, "robot", "--parent=odom", "--static")
                    seen = mirror.wait_for(f"revision {more}", lambda s: s["revision"] >= more)
                    self.assertEqual(seen["frames"], 3)
                    self.assertEqual(seen["resyncs"], 1)
                    self.assertEqual(seen["incarnation"], second)

                    code, err = mirror.stop()
                    self.assertEqual(code, 0, err)
                    self.assertEqual(mirror.bad, [])
                    self.assertEqual(again.stop(), 0)
            finally:
                mirror.close()

    def test_count_and_flag_errors(self):
        with ServerProcess() as server:
            address = server.address
            put(self, address, "world")
            put(self, address, "base", "--parent=world", "--static")
            # --count: that many lines, then exit 0; text lines by default.
            r = subprocess.run([ft_e2e.CLI, f"--server={address}", "mirror", "world",
                                "--count=3", "--interval=0.05s"],
                               capture_output=True, text=True, timeout=WAIT)
            self.assertEqual(r.returncode, 0, r.stderr)
            lines = r.stdout.splitlines()
            self.assertEqual(len(lines), 3, r.stdout)
            self.assertRegex(lines[-1], r"^revision 2  server 2  behind 0  age \S+  frames 2  "
                                        r"memory [0-9.]+ (B|KiB|MiB)  state live  resyncs 0  "
                                        r"reconnects 0  incarnation [0-9a-f]+$")
            for flags, code, message in [
                    (["--interval=0s"], 5, "--interval"),
                    (["--count=-1"], 5, "--count"),
                    (["--staleness_bound=-1s"], 5, "--staleness_bound"),
                    (["--retained_revisions=0"], 5, "--retained_revisions"),
                    (["a", "b"], 2, "usage"),
                    (["bad//name", "--count=5"], 5, "INVALID_ARGUMENT")]:
                r = subprocess.run([ft_e2e.CLI, f"--server={address}", "mirror", *flags],
                                   capture_output=True, text=True, timeout=WAIT)
                self.assertEqual(r.returncode, code, f"{flags}: {r.stdout}{r.stderr}")
                self.assertIn(message, r.stderr, flags)


if __name__ == "__main__":
    unittest.main()
