"""A throwaway etcd 3.4 cluster for tests: N members on free loopback ports, fresh data dirs in
a temporary directory, a unique cluster token. Members are started with Popen and ended by
their own pid (SIGKILL); nothing else is touched."""

import ctypes
import json
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time

ETCD = "/usr/bin/etcd"
ETCDCTL = "/usr/bin/etcdctl"


def _die_with_parent():
    # etcd gets SIGKILL when the test process dies, even if it is killed before cleaning up.
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class EtcdCluster:
    def __init__(self, size=3):
        self.dir = tempfile.mkdtemp(prefix="frametree-etcd-")
        self.token = f"ft-{os.getpid()}-{int(time.time() * 1000)}"
        self.members = []
        for i in range(size):
            self.members.append({"name": f"m{i}", "client": free_port(), "peer": free_port(),
                                 "proc": None})
        self.initial = ",".join(f"{m['name']}=http://127.0.0.1:{m['peer']}" for m in self.members)
        for i in range(size):
            self.start(i)
        self.wait_healthy()

    @property
    def endpoints(self):
        return [f"127.0.0.1:{m['client']}" for m in self.members]

    def start(self, i):
        m = self.members[i]
        assert m["proc"] is None or m["proc"].poll() is not None
        log = open(os.path.join(self.dir, f"{m['name']}.log"), "a")
        m["proc"] = subprocess.Popen([
            ETCD, f"--name={m['name']}", f"--data-dir={self.dir}/{m['name']}",
            f"--listen-client-urls=http://127.0.0.1:{m['client']}",
            f"--advertise-client-urls=http://127.0.0.1:{m['client']}",
            f"--listen-peer-urls=http://127.0.0.1:{m['peer']}",
            f"--initial-advertise-peer-urls=http://127.0.0.1:{m['peer']}",
            f"--initial-cluster={self.initial}", f"--initial-cluster-token={self.token}",
            "--heartbeat-interval=50", "--election-timeout=500"],
            stdout=log, stderr=subprocess.STDOUT, preexec_fn=_die_with_parent)
        log.close()

    def kill(self, i):
        """SIGKILL member i (by its pid)."""
        p = self.members[i]["proc"]
        if p is not None and p.poll() is None:
            p.send_signal(signal.SIGKILL)
            p.wait(timeout=10)

    def ctl(self, *args, endpoints=None, timeout=10):
        env = dict(os.environ, ETCDCTL_API="3")
        r = subprocess.run([ETCDCTL, "--endpoints=" + ",".join(endpoints or self.endpoints),
                            "--command-timeout=3s", *args], capture_output=True, text=True,
                           env=env, timeout=timeout)
        return r

    def statuses(self):
        """{member index: status dict} of the members that answer."""
        out = {}
        for i, ep in enumerate(self.endpoints):
            if self.members[i]["proc"] is None or self.members[i]["proc"].poll() is not None:
                continue
            r = self.ctl("endpoint", "status", "-w", "json", endpoints=[ep])
            if r.returncode == 0:
                out[i] = json.loads(r.stdout)[0]["Status"]
        return out

    def leader(self, timeout=15):
        """The index of the current leader (waits, bounded, for one)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            st = self.statuses()
            for i, s in st.items():
                if s.get("leader") and s["leader"] == s["header"]["member_id"]:
                    return i
            time.sleep(0.1)
        raise RuntimeError("no etcd leader within %ss" % timeout)

    def wait_healthy(self, timeout=20):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if len(self.statuses()) == len(self.members):
                self.leader(timeout=max(1, deadline - time.monotonic()))
                return
            time.sleep(0.2)
        raise RuntimeError("etcd cluster not healthy within %ss" % timeout)

    def revision(self):
        st = self.statuses()
        return max(s["header"]["revision"] for s in st.values())

    def close(self):
        for i in range(len(self.members)):
            self.kill(i)
        shutil.rmtree(self.dir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
