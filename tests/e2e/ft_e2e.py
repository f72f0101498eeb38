"""Helpers for end-to-end tests: start the real frametree-server binary and run the CLI.

Every process a test starts is tracked and ended by its own pid; nothing else is touched.
Servers listen on loopback port 0 (the kernel picks a free port) or on a unix socket.
"""

import os
import re
import signal
import subprocess
import threading
import time

BUILD_DIR = os.environ["FRAMETREE_BUILD_DIR"]
SERVER = os.path.join(BUILD_DIR, "frametree-server")
CLI = os.path.join(BUILD_DIR, "frametree")


class ServerProcess:
    """A frametree-server child process; use as a context manager."""

    def __init__(self, *flags, listen="127.0.0.1:0", wait=True):
        self.flags = list(flags)
        if not any(f.startswith("--store") for f in self.flags):
            self.flags.append("--store=memory")  # tests never share a store file by accident
        self.listen = listen
        self.proc = subprocess.Popen(
            [SERVER, f"--listen={listen}", *self.flags],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        self.log = []
        self.port = None
        self._log_changed = threading.Condition()
        self._reader = None
        if wait:
            try:
                self._wait_listening()
                self._reader = threading.Thread(target=self._read_log, daemon=True)
                self._reader.start()
            except BaseException:
                # The constructor failed, so no `with` block will end the process: end it here.
                self.proc.kill()
                self.proc.wait()
                self.proc.stderr.close()
                raise

    def _wait_listening(self, timeout=20.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            line = self.proc.stderr.readline()
            if not line:
                raise RuntimeError("server exited before listening: " + "".join(self.log))
            self.log.append(line)
            m = re.search(r"listening on (\S+)(?: \(port (\d+)\))?", line)
            if m:
                self.port = int(m.group(2)) if m.group(2) else None
                return
        raise RuntimeError("server did not report listening in time: " + "".join(self.log))

    def _read_log(self):
        """After start-up, a thread of its own appends every line the server logs to self.log."""
        for line in self.proc.stderr:
            with self._log_changed:
                self.log.append(line)
                self._log_changed.notify_all()

    def log_mark(self):
        """The number of lines logged so far, for wait_for_log(since=...)."""
        with self._log_changed:
            return len(self.log)

    def wait_for_log(self, text, since=0, timeout=20.0):
        """Waits until a line logged after the first `since` lines contains `text`."""
        with self._log_changed:
            if not self._log_changed.wait_for(
                    lambda: any(text in line for line in self.log[since:]), timeout):
                raise AssertionError(f"the server did not log '{text}' within {timeout}s: " +
                                     "".join(self.log[since:]))

    @property
    def address(self):
        if self.listen.startswith("unix:"):
            return self.listen
        host = self.listen.rsplit(":", 1)[0]
        return f"{host}:{self.port}"

    def stop(self, sig=signal.SIGTERM, timeout=15.0):
        """Sends `sig` to the server and returns its exit code (killing it after `timeout`)."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
                raise
        self._finish_log()
        return self.proc.returncode

    def _finish_log(self):
        if self._reader is not None:
            self._reader.join(timeout=10)  # it ends at the end of the server's stderr
        elif not self.proc.stderr.closed:
            rest = self.proc.stderr.read()
            if rest:
                self.log.append(rest)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        if self._reader is not None:
            self._reader.join(timeout=10)
        self.proc.stderr.close()


def cli(*args, server=None, timeout=30.0):
    """Runs the CLI; returns (exit code, stdout, stderr)."""
    argv = [CLI]
    if server is not None:
        argv.append(f"--server={server}")
    argv.extend(args)
    r = subprocess.run(argv, capture_output=True, text=True, timeout=timeout)
    return r.returncode, r.stdout, r.stderr


def run_server(*flags, timeout=30.0):
    """Runs the server to completion (for flag and start-up errors); returns CompletedProcess."""
    if not any(f.startswith("--store") for f in flags):
        flags = (*flags, "--store=memory")
    return subprocess.run([SERVER, "--listen=127.0.0.1:0", *flags], capture_output=True,
                          text=True, timeout=timeout)
