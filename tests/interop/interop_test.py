"""Interop: a Python grpcio client (stubs generated at test time from the repo's proto) against
the real frametree-server binary: put a tree, look up, apply, watch, and check errors with
their machine-readable details."""

import math
import os
import queue
import re
import subprocess
import sys
import threading
import unittest

import grpc

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ft_proto  # noqa: E402
from ft_proto import error_detail, pb, pb_grpc, timestamp, timestamp_ns  # noqa: E402

SERVER = os.path.join(os.environ["FRAMETREE_BUILD_DIR"], "frametree-server")
S = math.sqrt(0.5)


def rt(w, x, y, z, tx, ty, tz):
    return pb.TransformInput(rotation_translation=pb.RotationTranslation(
        rotation=pb.Quaternion(w=w, x=x, y=y, z=z), translation=pb.Vector3(x=tx, y=ty, z=tz)))


class InteropTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.proc = subprocess.Popen([SERVER, "--listen=127.0.0.1:0", "--store=memory"], stderr=subprocess.PIPE,
                                    text=True)
        port = None
        for line in cls.proc.stderr:
            m = re.search(r"\(port (\d+)\)", line)
            if m:
                port = m.group(1)
                break
        assert port, "server did not start"
        cls.channel = grpc.insecure_channel(f"127.0.0.1:{port}")
        cls.stub = pb_grpc.FrameTreeStub(cls.channel)
        cls.stub.PutFrames(pb.PutFramesRequest(authority="interop", operations=[
            pb.FrameOperation(upsert=pb.UpsertFrame(name="map")),
            pb.FrameOperation(upsert=pb.UpsertFrame(name="odom", parent="map",
                                                    pose=rt(1, 0, 0, 0, 10, 0, 0))),
            pb.FrameOperation(upsert=pb.UpsertFrame(
                name="base_link", parent="odom", kind=pb.FRAME_KIND_DYNAMIC,
                samples=[pb.Sample(stamp=timestamp(1_000_000_000), pose=rt(1, 0, 0, 0, 0, 0, 0)),
                         pb.Sample(stamp=timestamp(3_000_000_000), pose=rt(S, 0, 0, S, 2, 0, 0))])),
            pb.FrameOperation(upsert=pb.UpsertFrame(name="camera", parent="base_link",
                                                    pose=rt(1, 0, 0, 0, 0, 0, 1))),
        ]), timeout=10)

    @classmethod
    def tearDownClass(cls):
        cls.channel.close()
        cls.proc.terminate()
        assert cls.proc.wait(timeout=15) == 0

    def test_reflection_lists_the_services(self):
        # ServerReflectionRequest{list_services: ""} is field 7 (length-delimited): 0x3a 0x00.
        call = self.channel.stream_stream(
            "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo",
            request_serializer=None, response_deserializer=None)
        responses = list(call(iter([b"\x3a\x00"]), timeout=10))
        self.assertEqual(len(responses), 1)
        self.assertIn(b"frametree.v1.FrameTree", responses[0])
        self.assertIn(b"grpc.health.v1.Health", responses[0])

    def test_lookup_latest_and_interpolated(self):
        latest = self.stub.Lookup(pb.LookupRequest(target_frame="map", source_frame="camera"))
        t = latest.transform.translation
        self.assertAlmostEqual(t.x, 12, places=12)
        self.assertAlmostEqual(t.z, 1, places=12)
        self.assertAlmostEqual(abs(latest.transform.rotation.z), S, places=12)
        mid = self.stub.Lookup(pb.LookupRequest(
            target_frame="map", source_frame="base_link", mode=pb.TIME_MODE_AT,
            time=timestamp(2_000_000_000), interpolation=pb.INTERPOLATION_SLERP_LERP))
        self.assertAlmostEqual(mid.transform.translation.x, 11, places=12)
        self.assertEqual(timestamp_ns(mid.time_used), 2_000_000_000)
        # The rotation halfway is 45 degrees about z.
        self.assertAlmostEqual(mid.transform.rotation.w, math.cos(math.pi / 8), places=12)

    def test_apply_packed_points(self):
        points = [1.0, 0.0, 0.0] * 1000
        out = self.stub.Apply(pb.ApplyRequest(
            transform=pb.ComposeTerm(lookup=pb.LookupRequest(target_frame="map",
                                                             source_frame="base_link")),
            points=points, vectors=[1, 0, 0]))
        self.assertEqual(len(out.points), 3000)
        # base_link at latest: Rz90, translation (12, 0, 0) in map.
        self.assertAlmostEqual(out.points[0], 12, places=12)
        self.assertAlmostEqual(out.points[1], 1, places=12)
        self.assertAlmostEqual(out.vectors[1], 1, places=12)

    def test_errors_carry_details(self):
        with self.assertRaises(grpc.RpcError) as ctx:
            self.stub.Lookup(pb.LookupRequest(target_frame="map", source_frame="base_link",
                                              mode=pb.TIME_MODE_AT, time=timestamp(5_000_000_000)))
        self.assertEqual(ctx.exception.code(), grpc.StatusCode.OUT_OF_RANGE)
        detail = error_detail(ctx.exception)
        self.assertIsNotNone(detail)
        self.assertEqual(detail.edge, "base_link")
        self.assertEqual(timestamp_ns(detail.available_from), 1_000_000_000)
        self.assertEqual(timestamp_ns(detail.available_until), 3_000_000_000)
        self.assertEqual(timestamp_ns(detail.requested_time), 5_000_000_000)

        with self.assertRaises(grpc.RpcError) as ctx:
            self.stub.PutFrames(pb.PutFramesRequest(operations=[pb.FrameOperation(
                upsert=pb.UpsertFrame(name="bad", parent="map", pose=rt(0, 0, 0, 0, 0, 0, 0)))]))
        self.assertEqual(ctx.exception.code(), grpc.StatusCode.INVALID_ARGUMENT)
        detail = error_detail(ctx.exception)
        self.assertEqual(detail.frame, "bad")
        self.assertEqual(detail.field, "operations[0].upsert.pose.rotation_translation.rotation")

        with self.assertRaises(grpc.RpcError) as ctx:
            self.stub.GetFrame(pb.GetFrameRequest(name="nothing"))
        self.assertEqual(ctx.exception.code(), grpc.StatusCode.NOT_FOUND)

    def test_watch_transform_sees_a_move(self):
        events = queue.Queue()
        call = self.stub.WatchTransform(pb.WatchTransformRequest(
            lookup=pb.LookupRequest(target_frame="map", source_frame="odom")))

        def read():
            try:
                for e in call:
                    events.put(e)
            except grpc.RpcError:
                pass

        reader = threading.Thread(target=read)
        reader.start()
        try:
            first = events.get(timeout=10)
            self.assertAlmostEqual(first.value.transform.translation.x, 10, places=12)
            move = pb.MoveFrame(name="odom", delta=rt(1, 0, 0, 0, 0, 5, 0),
                                expressed_in=pb.MoveFrame.EXPRESSED_IN_PARENT)
            put = self.stub.PutFrames(pb.PutFramesRequest(operations=[
                pb.FrameOperation(move=move)]))
            second = events.get(timeout=10)
            self.assertEqual(second.value.revision, put.revision)
            self.assertAlmostEqual(second.value.transform.translation.y, 5, places=12)
        finally:
            call.cancel()
            reader.join(timeout=10)

    def test_watch_tree_resumes_without_gap(self):
        base = self.stub.GetStats(pb.GetStatsRequest()).revision
        revisions = []
        for i in range(3):
            r = self.stub.PutFrames(pb.PutFramesRequest(operations=[pb.FrameOperation(
                upsert=pb.UpsertFrame(name=f"tag{i}", parent="map", pose=rt(1, 0, 0, 0, i, 0, 0)))]))
            revisions.append(r.revision)
        call = self.stub.WatchTree(pb.WatchTreeRequest(start_after_revision=base), timeout=10)
        got = []
        for event in call:
            got.append(event.revision)
            if len(got) == 3:
                call.cancel()
                break
        self.assertEqual(got, revisions)


if __name__ == "__main__":
    unittest.main()
