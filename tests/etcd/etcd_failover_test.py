"""Two frametree-server replicas on a 3-member etcd cluster (all started by this test on free
loopback ports, ended by pid). Writers and readers on both replicas while the test SIGKILLs the
etcd leader, an etcd follower and one replica, and restarts each. Writes must be acknowledged
through both replicas before the first kill and after each kill and restart (through the
surviving replica while one is down), and fail only with the codes of an unreachable store
(UNAVAILABLE, DEADLINE_EXCEEDED). Afterwards: every acknowledged revision is on both replicas,
in order, once, never partly; both replicas end at the same revision with equal trees. Every
wait is bounded."""

import os
import re
import sys
import threading
import time
import unittest
from collections import defaultdict

import grpc

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "interop"))
sys.path.insert(0, os.path.join(HERE, "..", "e2e"))
from ft_proto import list_all, pb, pb_grpc  # noqa: E402
import ft_e2e  # noqa: E402
from ft_e2e import ServerProcess  # noqa: E402
from etcd_cluster import EtcdCluster, free_port  # noqa: E402

NAME = re.compile(r"^w(\d+)\.(\d+)\.([abc])$")
# What a write may fail with while etcd members or a replica are down (README, "Replicas on
# etcd"): the store unreachable or the replica gone, or the outcome not known in time.
FAILOVER_CODES = {"UNAVAILABLE", "DEADLINE_EXCEEDED"}


def upsert(name, x):
    return pb.FrameOperation(upsert=pb.UpsertFrame(
        name=name, parent="world", kind=pb.FRAME_KIND_STATIC,
        pose=pb.TransformInput(rotation_translation=pb.RotationTranslation(
            rotation=pb.Quaternion(w=1), translation=pb.Vector3(x=x)))))


def wait_for(cond, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if cond():
                return
        except grpc.RpcError:
            pass
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout}s waiting for {what}")


class Replica:
    def __init__(self, cluster, prefix):
        self.port = free_port()
        self.spec = "--store=etcd://" + ",".join(cluster.endpoints) + prefix
        self.proc = None
        self.start()

    def start(self):
        self.proc = ServerProcess(self.spec, "--retained_revisions=20000",
                                  listen=f"127.0.0.1:{self.port}")
        self.channel = grpc.insecure_channel(f"127.0.0.1:{self.port}")
        self.stub = pb_grpc.FrameTreeStub(self.channel)
        wait_for(self.healthy, 30, f"replica :{self.port} SERVING")

    def healthy(self):
        code, _, _ = ft_e2e.cli("health", server=f"127.0.0.1:{self.port}", timeout=10)
        return code == 0

    def kill(self):
        self.proc.stop(sig=9)
        self.proc.__exit__(None, None, None)

    def close(self):
        if self.proc is not None:
            self.proc.__exit__(None, None, None)


class TreeWatch(threading.Thread):
    """WatchTree from 0 on one replica: records (revision, [(kind, name)]) per event."""

    def __init__(self, stub):
        super().__init__(daemon=True)
        self.stub = stub
        self.events = []
        self.error = None
        self.call = None

    def run(self):
        try:
            self.call = self.stub.WatchTree(pb.WatchTreeRequest(start_after_revision=0))
            for ev in self.call:
                self.events.append((ev.revision, ev.snapshot,
                                    [(c.kind, c.frame.name, c.frame.pose) for c in ev.changes]))
        except grpc.RpcError as e:
            self.error = e


class FailoverTest(unittest.TestCase):
    def check_stream(self, events, label):
        """In order, whole batches, no batch twice."""
        seen = set()
        last = 0
        for rev, snapshot, changes in events:
            self.assertGreater(rev, last, f"{label}: revisions out of order")
            last = rev
            if snapshot:
                continue
            names = {NAME.match(n).groups()[:2] for _, n, _ in changes}
            self.assertEqual(len(names), 1, f"{label}: revision {rev} mixes batches: {changes}")
            self.assertEqual(sorted(NAME.match(n).group(3) for _, n, _ in changes),
                             ["a", "b", "c"], f"{label}: partial batch at {rev}")
            key = names.pop()
            self.assertNotIn(key, seen, f"{label}: batch {key} applied twice (again at {rev})")
            seen.add(key)
        return seen

    def test_kill_leader_follower_and_replica_during_writes(self):
        with EtcdCluster(3) as cluster:
            prefix = f"/ft-failover-{os.getpid()}"
            a = Replica(cluster, prefix)
            b = Replica(cluster, prefix)
            replicas = [a, b]
            try:
                a.stub.PutFrames(pb.PutFramesRequest(operations=[
                    pb.FrameOperation(upsert=pb.UpsertFrame(name="world"))]), timeout=20)
                watch_a = TreeWatch(a.stub)
                watch_a.start()
                stop = threading.Event()
                lock = threading.Condition()  # notified at every acknowledged write
                acked = []  # (revision, writer, seq)
                acked_through = [0, 0]  # acknowledged writes through a, b
                errors = defaultdict(int)
                read_failures = []

                def writer(w):
                    r = replicas[w % 2]
                    seq = 0
                    while not stop.is_set():
                        seq += 1
                        ops = [upsert(f"w{w}.{seq}.{s}", seq) for s in "abc"]
                        try:
                            resp = r.stub.PutFrames(pb.PutFramesRequest(operations=ops),
                                                    timeout=25)
                        except grpc.RpcError as e:
                            with lock:
                                errors[e.code().name] += 1
                            time.sleep(0.05)
                            continue
                        with lock:
                            acked.append((resp.revision, w, seq))
                            acked_through[w % 2] += 1
                            lock.notify_all()
                        # Read-your-writes on the writing replica, at once.
                        try:
                            got = r.stub.GetFrame(pb.GetFrameRequest(name=f"w{w}.{seq}.c"),
                                                  timeout=5)
                            if got.frame.modified_revision != resp.revision:
                                read_failures.append(("ryw", w, seq, got.frame.modified_revision))
                        except grpc.RpcError as e:
                            if e.code() != grpc.StatusCode.UNAVAILABLE:
                                read_failures.append(("ryw", w, seq, e.code().name))

                def reader(i):
                    while not stop.is_set():
                        r = replicas[i % 2]
                        try:
                            lf = list_all(r.stub, 5)
                        except grpc.RpcError:
                            time.sleep(0.05)
                            continue
                        groups = defaultdict(int)
                        for f in lf.frames:
                            m = NAME.match(f.name)
                            if m:
                                groups[m.groups()[:2]] += 1
                        for k, n in groups.items():
                            if n != 3:
                                read_failures.append(("partial", r.port, lf.revision, k, n))
                        time.sleep(0.02)

                threads = [threading.Thread(target=writer, args=(w,)) for w in range(4)]
                threads += [threading.Thread(target=reader, args=(i,)) for i in range(2)]
                for t in threads:
                    t.start()

                def acknowledged(when, through=(0, 1), count=3, timeout=60):
                    """Waits for `count` more writes acknowledged through each replica named."""
                    with lock:
                        base = list(acked_through)
                        ok = lock.wait_for(lambda: all(acked_through[i] - base[i] >= count
                                                       for i in through), timeout)
                        got = [acked_through[i] - base[i] for i in (0, 1)]
                    self.assertTrue(ok, f"{when}: {got} writes acknowledged through a, b in "
                                        f"{timeout}s (errors {dict(errors)})")

                try:
                    acknowledged("before the first kill")
                    leader = cluster.leader()
                    cluster.kill(leader)          # the etcd leader
                    acknowledged("with the etcd leader down")
                    cluster.start(leader)
                    cluster.wait_healthy()
                    acknowledged("after the etcd leader restarted")
                    follower = next(i for i in range(3) if i != cluster.leader())
                    cluster.kill(follower)        # an etcd follower
                    acknowledged("with an etcd follower down")
                    cluster.start(follower)
                    cluster.wait_healthy()
                    acknowledged("after the etcd follower restarted")
                    b.kill()                      # a frametree replica
                    acknowledged("with replica b down", through=(0,))
                    b.start()
                    acknowledged("after replica b restarted")
                finally:
                    stop.set()
                    for t in threads:
                        t.join(timeout=60)
                self.assertFalse(any(t.is_alive() for t in threads), "a client thread hung")
                self.assertEqual(read_failures, [])
                self.assertLessEqual(set(errors), FAILOVER_CODES, f"write errors: {dict(errors)}")

                # Both replicas end at the same revision with equal trees.
                top = max(r for r, _, _ in acked)

                def same():
                    ra = a.stub.GetStats(pb.GetStatsRequest(), timeout=5).revision
                    rb = b.stub.GetStats(pb.GetStatsRequest(), timeout=5).revision
                    return ra == rb and ra >= top
                wait_for(same, 30, "both replicas at the same revision")
                la = list_all(a.stub, 10)
                lb = list_all(b.stub, 10)
                self.assertEqual(la.revision, lb.revision)

                def table(lf):
                    return {f.name: (f.parent, f.modified_revision,
                                     round(f.pose.translation.x, 9))
                            for f in lf.frames}
                ta, tb = table(la), table(lb)
                self.assertEqual(ta, tb)
                # Every acknowledged batch: on both, whole, at the revision acknowledged.
                self.assertEqual(len({r for r, _, _ in acked}), len(acked), "a revision acked twice")
                for rev, w, seq in acked:
                    for s in "abc":
                        self.assertEqual(ta.get(f"w{w}.{seq}.{s}"), ("world", rev, float(seq)))

                # A's change feed (never restarted): in order, whole batches, none twice, and
                # holding every acknowledged revision.
                wait_for(lambda: watch_a.events and watch_a.events[-1][0] >= la.revision, 20,
                         "replica A's watch to reach the end")
                watch_a.call.cancel()
                watch_a.join(timeout=10)
                seen = self.check_stream(watch_a.events, "replica A")
                revs = {rev for rev, _, _ in watch_a.events}
                for rev, w, seq in acked:
                    self.assertIn(rev, revs)
                    self.assertIn((str(w), str(seq)), seen)
                # Unacknowledged attempts either committed whole (then on both) or not at all.
                groups = defaultdict(set)
                for name in ta:
                    m = NAME.match(name)
                    if m:
                        groups[m.groups()[:2]].add(m.group(3))
                self.assertTrue(all(v == {"a", "b", "c"} for v in groups.values()))
                print(f"acked {len(acked)} batches, errors {dict(errors)}, final revision "
                      f"{la.revision}, {len(watch_a.events)} events on A", file=sys.stderr)
            finally:
                for r in replicas:
                    r.close()


if __name__ == "__main__":
    unittest.main()
