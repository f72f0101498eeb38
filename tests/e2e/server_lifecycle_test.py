"""End-to-end: the real frametree-server and frametree binaries, start to stop."""

import os
import signal
import socket
import subprocess
import tempfile
import time
import unittest

import ft_e2e
from ft_e2e import ServerProcess, cli


class HelpTest(unittest.TestCase):
    def help_text(self, binary):
        r = subprocess.run([binary, "--help"], capture_output=True, text=True, timeout=30)
        return r.stdout + r.stderr

    def test_server_help_describes_every_flag(self):
        text = self.help_text(ft_e2e.SERVER)
        for flag in ("--listen", "--store", "--history_window", "--max_samples",
                     "--retained_revisions", "--max_frames", "--max_batch", "--max_watchers",
                     "--max_message_mb", "--shutdown_grace", "--keepalive_time",
                     "--keepalive_timeout"):
            self.assertIn(flag, text)

    def test_cli_help_lists_commands_and_flags(self):
        text = self.help_text(ft_e2e.CLI)
        for word in ("--server", "--timeout", "--json", "health", "Exit codes"):
            self.assertIn(word, text)


class LifecycleTest(unittest.TestCase):
    def test_health_then_sigterm_exits_zero(self):
        with ServerProcess() as server:
            code, out, err = cli("health", server=server.address)
            self.assertEqual(code, 0, err)
            self.assertIn("SERVING", out)
            start = time.monotonic()
            self.assertEqual(server.stop(signal.SIGTERM), 0, "".join(server.log))
            self.assertLess(time.monotonic() - start, 10.0)
            self.assertIn("SIGTERM", "".join(server.log))

    def test_sigint_exits_zero(self):
        with ServerProcess() as server:
            self.assertEqual(server.stop(signal.SIGINT), 0, "".join(server.log))

    def test_health_json(self):
        with ServerProcess() as server:
            code, out, err = cli("--json", "health", server=server.address)
            self.assertEqual(code, 0, err)
            self.assertRegex(out, r'^\{"server":"127\.0\.0\.1:\d+","status":"SERVING"\}$')

    def test_unix_socket(self):
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "ft.sock")
            with ServerProcess(listen=f"unix:{path}") as server:
                code, out, err = cli("health", server=f"unix:{path}")
                self.assertEqual(code, 0, err)
                self.assertEqual(server.stop(), 0)

    def test_second_server_on_same_port_refuses_to_start(self):
        # SO_REUSEPORT is off: a second server must not silently share the port.
        with ServerProcess() as first:
            r = subprocess.run([ft_e2e.SERVER, f"--listen=127.0.0.1:{first.port}", "--store=memory"],
                               capture_output=True, text=True, timeout=30)
            self.assertEqual(r.returncode, 1)
            self.assertIn("cannot listen", r.stderr)
            self.assertEqual(first.stop(), 0)

    def test_bad_listen_address_is_a_usage_error(self):
        for bad in ("nonsense", "127.0.0.1:99999", "unix:"):
            r = subprocess.run([ft_e2e.SERVER, f"--listen={bad}", "--store=memory"], capture_output=True,
                               text=True, timeout=30)
            self.assertEqual(r.returncode, 2, bad)
            self.assertIn("--listen", r.stderr)

    def test_cli_against_nothing_is_unavailable(self):
        # A port that was free a moment ago: bind, read it, close.
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        code, out, err = cli("--timeout=2s", "health", server=f"127.0.0.1:{port}")
        self.assertEqual(code, 3, err)
        self.assertTrue("UNAVAILABLE" in err or "DEADLINE_EXCEEDED" in err, err)

    def test_cli_unknown_command_is_a_usage_error(self):
        code, out, err = cli("frobnicate")
        self.assertEqual(code, 2)
        self.assertIn("unknown command", err)


if __name__ == "__main__":
    unittest.main()
