"""Shared pytest fixtures of python/tests (see the contract in docs/python-core.md):

  server         a fresh frametree-server (--listen=127.0.0.1:0 --store=memory), module scope;
                 .address, .pid, .stop(), .restart(), .pause() / .resume() (SIGSTOP, waited
                 for, / SIGCONT), .log_text()
  start_server   factory for servers with other flags, function scope, all stopped at teardown
  client         frametree.Client(server.address), module scope
  build_dir      the build directory (env FRAMETREE_BUILD_DIR)
  repo_dir       the repository's root

Every process a fixture starts is ended by its own pid. A test module whose tests were all
skipped makes pytest exit 77, which ctest reports as skipped (not passed).
"""

import os
import re
import signal
import subprocess
import threading
import time

import pytest

REPO_DIR = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))


def _build_dir():
    d = os.environ.get("FRAMETREE_BUILD_DIR")
    if not d:
        d = os.path.join(REPO_DIR, "build")
    return os.path.abspath(d)


class Server:
    """A frametree-server child process listening on loopback."""

    def __init__(self, build_dir, *args, start_timeout=20.0):
        self.binary = os.path.join(build_dir, "frametree-server")
        self.args = list(args)
        if not any(a.startswith("--store") for a in self.args):
            self.args.append("--store=memory")
        self.start_timeout = start_timeout
        self.port = None
        self.proc = None
        self._log = []
        self._lock = threading.Lock()
        self._start("127.0.0.1:0")

    def _start(self, listen):
        self.proc = subprocess.Popen([self.binary, f"--listen={listen}", *self.args],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + self.start_timeout
        try:
            while True:
                if time.monotonic() > deadline:
                    raise RuntimeError("frametree-server did not report listening in time:\n" +
                                       self.log_text())
                line = self.proc.stderr.readline()
                if not line:
                    raise RuntimeError("frametree-server exited before listening:\n" +
                                       self.log_text())
                with self._lock:
                    self._log.append(line)
                m = re.search(r"\(port (\d+)\)", line)
                if m:
                    self.port = int(m.group(1))
                    break
        except BaseException:
            self._kill()
            raise
        threading.Thread(target=self._read_log, args=(self.proc,), daemon=True).start()

    def _read_log(self, proc):
        for line in proc.stderr:
            with self._lock:
                self._log.append(line)

    @property
    def address(self):
        return f"127.0.0.1:{self.port}"

    @property
    def pid(self):
        return self.proc.pid

    def log_text(self):
        with self._lock:
            return "".join(self._log)

    def running(self):
        return self.proc is not None and self.proc.poll() is None

    def _kill(self):
        if self.proc is not None and self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGKILL)
        if self.proc is not None:
            self.proc.wait()

    def stop(self, timeout=10.0):
        """SIGTERM, then SIGKILL after `timeout` seconds."""
        if self.proc is None or self.proc.poll() is not None:
            return
        os.kill(self.proc.pid, signal.SIGTERM)
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self._kill()

    def pause(self, timeout=5.0):
        """SIGSTOP, and waits until the kernel shows the process stopped (kill() returns before
        the signal is delivered: a request may still be answered meanwhile otherwise)."""
        os.kill(self.proc.pid, signal.SIGSTOP)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with open(f"/proc/{self.proc.pid}/stat", encoding="ascii") as f:
                # "pid (comm) state ...": the state follows the last ')'.
                if f.read().rsplit(")", 1)[1].split()[0] in ("T", "t"):
                    return
            time.sleep(0.005)
        raise RuntimeError(f"frametree-server (pid {self.proc.pid}) did not stop")

    def resume(self):
        """SIGCONT after pause()."""
        os.kill(self.proc.pid, signal.SIGCONT)

    def restart(self):
        """Stops the server and starts it again on the same port with the same arguments."""
        self.stop()
        port = self.port
        deadline = time.monotonic() + 10.0
        while True:
            try:
                self._start(f"127.0.0.1:{port}")
                return
            except RuntimeError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)  # the port may still be held a moment after the exit


@pytest.fixture(scope="session")
def build_dir():
    return _build_dir()


@pytest.fixture(scope="session")
def repo_dir():
    return REPO_DIR


@pytest.fixture(scope="module")
def server():
    s = Server(_build_dir())
    yield s
    s.stop()


@pytest.fixture
def start_server():
    started = []

    def start(*args, **kwargs):
        s = Server(_build_dir(), *args, **kwargs)
        started.append(s)
        return s

    yield start
    for s in started:
        s.stop()


@pytest.fixture(scope="module")
def client(server):
    import frametree
    if not hasattr(frametree, "Client"):
        pytest.skip("frametree.Client is not in this package build (python/frametree/client.py "
                    "missing)")
    c = frametree.Client(server.address)
    yield c
    close = getattr(c, "close", None)
    if close is not None:
        close()


def pytest_sessionfinish(session, exitstatus):
    """Any test skipped (the others passed): exit 77, ctest's skip, so that CI's list of allowed
    skips (FRAMETREE_ALLOWED_SKIPS) sees it; the skip's reason is in the output."""
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    if reporter is None or exitstatus not in (0, 5):
        return
    stats = reporter.stats
    if stats.get("skipped") and not stats.get("failed") and not stats.get("error"):
        session.exitstatus = 77
