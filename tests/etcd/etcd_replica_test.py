"""Replica behaviour on a 1-member etcd (started by the test, ended by pid): WatchTransform on
the replica that did not take the write, at_revision waiting (bounded) for a revision another
replica committed, health following the watch, and start-up errors of the etcd store spec."""

import os
import sys
import threading
import time
import unittest

import grpc

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "interop"))
sys.path.insert(0, os.path.join(HERE, "..", "e2e"))
from ft_proto import pb  # noqa: E402
import ft_e2e  # noqa: E402
from etcd_cluster import EtcdCluster, free_port  # noqa: E402
from etcd_failover_test import Replica, upsert, wait_for  # noqa: E402


class ReplicaTest(unittest.TestCase):
    def test_watch_at_revision_and_health_on_replicas(self):
        with EtcdCluster(1) as cluster:
            prefix = f"/ft-replica-{os.getpid()}"
            a = Replica(cluster, prefix)
            b = Replica(cluster, prefix)
            try:
                a.stub.PutFrames(pb.PutFramesRequest(operations=[
                    pb.FrameOperation(upsert=pb.UpsertFrame(name="world")),
                    upsert("arm", 1.0)]), timeout=10)
                # WatchTransform on B follows writes made through A.
                values = []
                call = b.stub.WatchTransform(pb.WatchTransformRequest(
                    lookup=pb.LookupRequest(target_frame="world", source_frame="arm")))

                def watch():
                    try:
                        for ev in call:
                            values.append(ev.value.transform.translation.x)
                    except grpc.RpcError:
                        pass
                t = threading.Thread(target=watch, daemon=True)
                t.start()
                wait_for(lambda: values and values[-1] == 1.0, 10, "B's first transform value")
                r = a.stub.PutFrames(pb.PutFramesRequest(operations=[upsert("arm", 2.0)]),
                                     timeout=10).revision
                wait_for(lambda: values and values[-1] == 2.0, 10, "B's watch to see A's write")
                call.cancel()
                # at_revision on B: a revision committed through A is waited for, then read.
                r2 = a.stub.PutFrames(pb.PutFramesRequest(operations=[upsert("arm", 3.0)]),
                                      timeout=10).revision
                self.assertGreater(r2, r)
                got = b.stub.Lookup(pb.LookupRequest(target_frame="world", source_frame="arm",
                                                     at_revision=r2), timeout=10)
                self.assertEqual(got.revision, r2)
                self.assertEqual(got.transform.translation.x, 3.0)
                # GetStats on B counts its retained snapshots (the empty start and A's three
                # batches), not the span of etcd revision numbers they cover.
                stats = b.stub.GetStats(pb.GetStatsRequest(), timeout=5)
                self.assertEqual(stats.revision, r2)
                self.assertEqual(stats.oldest_retained_revision, 0)
                self.assertEqual(stats.retained_revisions, 4)
                # (the revision numbers have gaps: etcd's first one is 2, so the span is larger)
                self.assertGreater(stats.revision - stats.oldest_retained_revision + 1, 4)
                # A revision nobody committed: OUT_OF_RANGE after the bounded wait.
                t0 = time.monotonic()
                with self.assertRaises(grpc.RpcError) as e:
                    b.stub.Lookup(pb.LookupRequest(target_frame="world", source_frame="arm",
                                                   at_revision=r2 + 1000), timeout=10)
                self.assertEqual(e.exception.code(), grpc.StatusCode.OUT_OF_RANGE)
                self.assertGreaterEqual(time.monotonic() - t0, 1.5)
                # Waiting reads hold no server thread: with 32 of them parked (more than gRPC's
                # callback threads), B still answers other calls, and a parked read runs as
                # soon as its revision arrives. A call answered on the same connection after
                # them shows they reached B; each later lookup must then be answered well
                # before the parked reads' 2 s wait ends (the deadline a read queued behind
                # them would miss).
                lookup = pb.LookupRequest(target_frame="world", source_frame="arm")
                parked = [b.stub.Lookup.future(pb.LookupRequest(
                    target_frame="world", source_frame="arm", at_revision=r2 + 1000), timeout=10)
                    for _ in range(32)]
                soon = b.stub.Lookup.future(pb.LookupRequest(
                    target_frame="world", source_frame="arm", at_revision=r2 + 1), timeout=10)
                b.stub.GetStats(pb.GetStatsRequest(), timeout=1.5)
                for _ in range(20):
                    self.assertEqual(b.stub.Lookup(lookup, timeout=1.5).transform.translation.x,
                                     3.0)
                self.assertFalse(soon.done(), "a read at a revision not committed yet answered")
                self.assertFalse(any(f.done() for f in parked))
                a.stub.PutFrames(pb.PutFramesRequest(operations=[upsert("arm", 3.5)]), timeout=10)
                got = soon.result(timeout=5)  # as of revision r2 + 1, whatever A's revision is
                self.assertGreater(got.revision, r2 - 1)
                self.assertIn(got.transform.translation.x, (3.0, 3.5))
                wait_for(lambda: b.stub.Lookup(lookup, timeout=5).transform.translation.x == 3.5,
                         10, "B to apply A's write")
                for f in parked:
                    with self.assertRaises(grpc.RpcError) as e:
                        f.result(timeout=10)
                    self.assertEqual(e.exception.code(), grpc.StatusCode.OUT_OF_RANGE)
                    self.assertIn("at_revision", e.exception.details())
                # Health follows the watch: etcd down -> NOT_SERVING (reads still answered
                # from the last applied revision), etcd back -> SERVING.
                cluster.kill(0)
                wait_for(lambda: not b.healthy(), 15, "B NOT_SERVING with etcd down")
                got = b.stub.Lookup(pb.LookupRequest(target_frame="world", source_frame="arm"), timeout=5)
                self.assertEqual(got.transform.translation.x, 3.5)
                cluster.start(0)
                wait_for(b.healthy, 20, "B SERVING again")
                r3 = b.stub.PutFrames(pb.PutFramesRequest(operations=[upsert("arm", 4.0)]),
                                      timeout=20).revision
                got = a.stub.Lookup(pb.LookupRequest(target_frame="world", source_frame="arm",
                                                     at_revision=r3), timeout=10)
                self.assertEqual(got.transform.translation.x, 4.0)
                # A read parked when its replica shuts down is answered at once, UNAVAILABLE
                # (try another replica), not OUT_OF_RANGE after the wait.
                parked = a.stub.Lookup.future(pb.LookupRequest(
                    target_frame="world", source_frame="arm", at_revision=r3 + 1000), timeout=10)
                a.stub.GetStats(pb.GetStatsRequest(), timeout=5)  # the read reached A first
                self.assertFalse(parked.done())
                self.assertEqual(a.proc.stop(), 0)
                with self.assertRaises(grpc.RpcError) as e:
                    parked.result(timeout=5)
                self.assertEqual(e.exception.code(), grpc.StatusCode.UNAVAILABLE)
                self.assertIn("shutting down", e.exception.details())
            finally:
                a.close()
                b.close()

    def test_bad_or_unreachable_etcd_refuses_to_start(self):
        r = ft_e2e.run_server("--store=etcd://nohostport/x")
        self.assertNotEqual(r.returncode, 0)
        self.assertIn("etcd endpoint 'nohostport'", r.stderr)
        port = free_port()
        r = ft_e2e.run_server(f"--store=etcd://127.0.0.1:{port}/x")
        self.assertNotEqual(r.returncode, 0)
        self.assertIn("no etcd endpoint", r.stderr)


if __name__ == "__main__":
    unittest.main()
