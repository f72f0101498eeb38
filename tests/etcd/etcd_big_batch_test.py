"""A 10,000-frame batch through a replica on a 3-member etcd cluster with etcd's default limits
(--max-txn-ops 128, --max-request-bytes 1.5 MiB; all started by this test on free loopback
ports, ended by pid), with a member SIGKILLed mid-commit: replica A while it stages the batch,
replica A once the batch committed (while it folds it), and the etcd leader while A stages.
Each time the other replica holds either the whole batch or none of it, the restarted member
agrees, and writes go on. The moment of each kill is an etcd watch on the staged batch's keys
(store/etcd_staging.h), so the kill lands inside the commit, not before or after it."""

import os
import subprocess
import sys
import threading
import time
import unittest

import grpc

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "interop"))
sys.path.insert(0, os.path.join(HERE, "..", "e2e"))
from ft_proto import list_all, pb  # noqa: E402
from etcd_cluster import ETCDCTL, EtcdCluster  # noqa: E402
from etcd_failover_test import FAILOVER_CODES, Replica, upsert, wait_for  # noqa: E402

FRAMES = 10_000


class KeyWatch:
    """`etcdctl watch --prefix KEY` on one member: set() once the first event arrives."""

    def __init__(self, cluster, key, member=0):
        self.proc = subprocess.Popen(
            [ETCDCTL, f"--endpoints={cluster.endpoints[member]}", "watch", "--prefix", key],
            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
            env=dict(os.environ, ETCDCTL_API="3"))
        self.seen = threading.Event()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        if self.proc.stdout.readline():
            self.seen.set()

    def close(self):
        self.proc.kill()
        self.proc.wait(timeout=10)
        self.proc.stdout.close()


def table(stub):
    """{name: (parent, modified_revision, x)} of every frame, every page from one revision."""
    lf = list_all(stub, 30)
    return lf.revision, {f.name: (f.parent, f.modified_revision, round(f.pose.translation.x, 9))
                         for f in lf.frames}


class BigBatchTest(unittest.TestCase):
    def batch_count(self, tab, tag):
        return sum(1 for n in tab if n.startswith(tag + "."))

    def write_and_kill(self, cluster, writer, tag, watch_key, kill, watch_member=0):
        """Sends a FRAMES-frame batch through `writer`; calls kill() as soon as `watch_key`
        gets its first change. Returns the write's outcome (its revision, or an error code)."""
        watch = KeyWatch(cluster, watch_key, watch_member)
        time.sleep(0.3)  # etcdctl connects; a late watch only makes the kill later, not wrong
        outcome = {}

        def send():
            ops = [upsert(f"{tag}.{i:05d}", float(i)) for i in range(FRAMES)]
            try:
                outcome["revision"] = writer.stub.PutFrames(
                    pb.PutFramesRequest(operations=ops), timeout=60).revision
            except grpc.RpcError as e:
                outcome["error"] = e.code().name

        t = threading.Thread(target=send)
        t.start()
        try:
            self.assertTrue(watch.seen.wait(60), f"{tag}: {watch_key} never changed")
            kill()
        finally:
            t.join(timeout=90)
            watch.close()
        self.assertFalse(t.is_alive(), f"{tag}: the write hung")
        return outcome

    def assert_all_or_nothing(self, a, b, tag, top=0):
        def same():
            ra = a.stub.GetStats(pb.GetStatsRequest(), timeout=5).revision
            rb = b.stub.GetStats(pb.GetStatsRequest(), timeout=5).revision
            return ra == rb and ra >= top
        wait_for(same, 30, f"{tag}: both replicas at the same revision")
        ra, ta = table(a.stub)
        rb, tb = table(b.stub)
        self.assertEqual(ra, rb)
        self.assertEqual(ta, tb, f"{tag}: the replicas differ")
        n = self.batch_count(ta, tag)
        self.assertIn(n, (0, FRAMES), f"{tag}: {n} of the batch's {FRAMES} frames applied")
        if n:
            revs = {ta[f"{tag}.{i:05d}"][1] for i in range(FRAMES)}
            self.assertEqual(len(revs), 1, f"{tag}: the batch spans revisions {sorted(revs)[:5]}")
        return n, ra

    def test_ten_thousand_frame_batch_with_a_member_killed_mid_commit(self):
        with EtcdCluster(3) as cluster:
            prefix = f"/ft-big-{os.getpid()}"
            a = Replica(cluster, prefix)
            b = Replica(cluster, prefix)
            try:
                a.stub.PutFrames(pb.PutFramesRequest(operations=[
                    pb.FrameOperation(upsert=pb.UpsertFrame(name="world"))]), timeout=20)
                outcomes = {}

                # 1. Replica A killed while it stages the batch (its first chunk).
                o = self.write_and_kill(cluster, a, "r1", prefix + "/s/", a.kill)
                self.assertIn(o.get("error"), FAILOVER_CODES | {"CANCELLED"}, o)
                outcomes["a killed staging"] = self.assert_all_or_nothing(b, b, "r1")[0]
                a.start()
                outcomes["a killed staging"] = self.assert_all_or_nothing(a, b, "r1")[0]

                # 2. Replica A killed once the batch committed (its marker), while it folds.
                o = self.write_and_kill(cluster, a, "r2", prefix + "/c/", a.kill)
                # Whether the kill left the fold undone (then A's restart or B's write does it).
                outcomes["marker left by the kill"] = cluster.ctl(
                    "get", "--prefix", "--keys-only", prefix + "/c/").stdout.strip() != ""
                a.start()
                n, _ = self.assert_all_or_nothing(a, b, "r2")
                self.assertEqual(n, FRAMES, "r2: the committed batch was lost")
                outcomes["a killed folding"] = n
                # A small write goes on either way (folding what A left, if anything).
                r = b.stub.PutFrames(pb.PutFramesRequest(operations=[upsert("after2", 2)]),
                                     timeout=30)
                self.assert_all_or_nothing(a, b, "r2", top=r.revision)
                wait_for(lambda: cluster.ctl("get", "--prefix", "--keys-only",
                                             prefix + "/c/").stdout.strip() == "",
                         30, "r2: the batch folded")

                # 3. The etcd leader killed while A stages: A's write goes on through the other
                #    members (or fails with a failover code); never half applied.
                leader = cluster.leader()
                watcher = next(i for i in range(3) if i != leader)
                o = self.write_and_kill(cluster, a, "r3", prefix + "/st/",
                                        lambda: cluster.kill(leader), watch_member=watcher)
                self.assertTrue("revision" in o or o.get("error") in FAILOVER_CODES, o)
                n, _ = self.assert_all_or_nothing(a, b, "r3", top=o.get("revision", 0))
                if "revision" in o:
                    self.assertEqual(n, FRAMES)
                outcomes["etcd leader killed staging"] = n
                cluster.start(leader)
                cluster.wait_healthy()
                r = a.stub.PutFrames(pb.PutFramesRequest(operations=[upsert("after3", 3)]),
                                     timeout=30)
                self.assert_all_or_nothing(a, b, "r3", top=r.revision)
                print(f"frames of each batch applied: {outcomes}", file=sys.stderr)
            finally:
                for r in (a, b):
                    r.close()


if __name__ == "__main__":
    unittest.main()
