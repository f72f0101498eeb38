"""Time-to-live on replicas (three frametree-server replicas on a 1-member etcd, all started by
the test, ended by pid): the replicas are stopped (SIGSTOP) while the frames' time-to-live runs
out and continued together, so that every replica's sweeper finds them stale before it can see
another's expiry, and all race to commit it; the first wins and the others' guard compare
fails. Every replica then shows exactly one expiry revision, the same one, by the expiry
authority, with every stale frame and its subtree as KIND_EXPIRED, and never a second deletion
of them."""

import os
import signal
import sys
import threading
import time
import unittest

import grpc

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "interop"))
sys.path.insert(0, os.path.join(HERE, "..", "e2e"))
from ft_proto import pb  # noqa: E402
from etcd_cluster import EtcdCluster  # noqa: E402
from etcd_failover_test import Replica, upsert, wait_for  # noqa: E402

EXPIRED = pb.FrameChange.KIND_EXPIRED
DELETED = pb.FrameChange.KIND_DELETED
TTL_FRAMES = ["robot1", "robot2", "robot3"]


class Watch(threading.Thread):
    """WatchTree after `revision` on one replica: records every event."""

    def __init__(self, stub, revision):
        super().__init__(daemon=True)
        self.call = stub.WatchTree(pb.WatchTreeRequest(start_after_revision=revision),
                                   timeout=60)
        self.events = []

    def run(self):
        try:
            for ev in self.call:
                self.events.append(ev)
        except grpc.RpcError:
            pass

    def gone(self, names):
        """(revision, authority, kind) of each event that deleted or expired any of `names`."""
        return [(ev.revision, ev.authority, {c.frame.name: c.kind for c in ev.changes})
                for ev in list(self.events)
                if any(c.frame.name in names and c.kind in (EXPIRED, DELETED)
                       for c in ev.changes)]


def dynamic(name, ttl_s):
    op = upsert(name, 1.0)
    op.upsert.kind = pb.FRAME_KIND_DYNAMIC
    op.upsert.ClearField("pose")
    op.upsert.samples.add().pose.rotation_translation.rotation.w = 1
    op.upsert.time_to_live.seconds = ttl_s
    return op


class TtlOnReplicasTest(unittest.TestCase):
    def test_first_replica_to_expire_wins(self):
        with EtcdCluster(1) as cluster:
            prefix = f"/ft-ttl-{os.getpid()}"
            replicas = [Replica(cluster, prefix) for _ in range(3)]
            try:
                a = replicas[0]
                start = a.stub.PutFrames(pb.PutFramesRequest(operations=[
                    pb.FrameOperation(upsert=pb.UpsertFrame(name="world")),
                    upsert("fixed", 2.0)]), timeout=10).revision
                watches = [Watch(r.stub, start) for r in replicas]
                for w in watches:
                    w.start()
                ops = [dynamic(n, 1) for n in TTL_FRAMES]
                ops.append(upsert("robot1/camera", 0.5))
                ops[-1].upsert.parent = "robot1"
                put = a.stub.PutFrames(pb.PutFramesRequest(operations=ops), timeout=10)
                created = put.revision
                for i, w in enumerate(watches):
                    wait_for(lambda: w.events and w.events[-1].revision >= created, 30,
                             f"replica {i} to apply the frames")
                # Stopped until the TTL has run out (it runs on the wall clock), then continued
                # together: each sweeper first sees the frames stale on its own tree.
                for r in replicas:
                    os.kill(r.proc.proc.pid, signal.SIGSTOP)
                try:
                    stale_at = put.commit_time.seconds + put.commit_time.nanos * 1e-9 + 1.3
                    time.sleep(max(0.0, stale_at - time.time()))
                finally:
                    for r in replicas:
                        os.kill(r.proc.proc.pid, signal.SIGCONT)
                expected = set(TTL_FRAMES) | {"robot1/camera"}
                for i, w in enumerate(watches):
                    wait_for(lambda: w.gone(expected), 30, f"replica {i} to see the expiry")
                # A write after the expiry, seen by every replica: anything a losing sweeper
                # committed would come before it.
                barrier = a.stub.PutFrames(pb.PutFramesRequest(operations=[upsert("fixed", 3.0)]),
                                           timeout=10).revision
                for i, w in enumerate(watches):
                    wait_for(lambda: w.events and w.events[-1].revision >= barrier, 30,
                             f"replica {i} to see the write after the expiry")
                    w.call.cancel()
                    w.join(timeout=10)
                first = watches[0].gone(expected)
                self.assertEqual(len(first), 1, f"more than one expiry revision: {first}")
                revision, authority, changes = first[0]
                self.assertGreater(revision, created)
                self.assertLess(revision, barrier)
                self.assertEqual(authority, "frametree/ttl")
                self.assertEqual(changes, {name: EXPIRED for name in expected})
                for i, w in enumerate(watches[1:], start=1):
                    self.assertEqual(w.gone(expected), first, f"replica {i} differs")
                for i, r in enumerate(replicas):
                    for name in expected:
                        with self.assertRaises(grpc.RpcError) as e:
                            r.stub.GetFrame(pb.GetFrameRequest(name=name), timeout=10)
                        self.assertEqual(e.exception.code(), grpc.StatusCode.NOT_FOUND, (i, name))
                    got = r.stub.GetFrame(pb.GetFrameRequest(name="fixed"), timeout=10)
                    self.assertEqual(got.frame.pose.translation.x, 3.0)
            finally:
                for r in replicas:
                    r.close()


if __name__ == "__main__":
    unittest.main()
