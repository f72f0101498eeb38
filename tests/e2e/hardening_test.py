"""End-to-end, against the real frametree-server binary: replies always parse (valid UTF-8,
decodable details), errors name their frame and wire field, an update that leaves a field out
keeps it, results that overflow double are errors, undecodable bodies are INVALID_ARGUMENT,
health answers for the service name, and calls at SIGTERM get UNAVAILABLE, never CANCELLED."""

import os
import signal
import sys
import threading
import time
import unittest

import grpc

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "interop"))
from ft_proto import error_detail, pb, pb_grpc  # noqa: E402
from ft_e2e import ServerProcess, cli  # noqa: E402


def static(name, parent, x=0.0):
    return pb.FrameOperation(upsert=pb.UpsertFrame(
        name=name, parent=parent, kind=pb.FRAME_KIND_STATIC,
        pose=pb.TransformInput(rotation_translation=pb.RotationTranslation(
            rotation=pb.Quaternion(w=1), translation=pb.Vector3(x=x)))))


def health_request(service):
    data = service.encode()
    return b"\x0a" + bytes([len(data)]) + data if data else b""


class HardeningTest(unittest.TestCase):
    def setUp(self):
        self.server = ServerProcess()
        self.channel = grpc.insecure_channel(self.server.address)
        self.stub = pb_grpc.FrameTreeStub(self.channel)
        self.stub.PutFrames(pb.PutFramesRequest(operations=[
            pb.FrameOperation(upsert=pb.UpsertFrame(name="world")), static("a", "world", 1),
            static("b", "a", 2)]), timeout=10)

    def tearDown(self):
        self.channel.close()
        self.server.__exit__(None, None, None)

    def test_long_multibyte_name_keeps_every_reply_parseable(self):
        # 301 bytes: "a", then two-byte characters, so that byte 256 is inside one.
        name = "a" + "\u00e9" * 150
        reply = self.stub.LookupBatch(pb.LookupBatchRequest(lookups=[
            pb.LookupRequest(target_frame="world", source_frame=name),
            pb.LookupRequest(target_frame="world", source_frame="b")]), timeout=10)
        error = reply.results[0].error
        self.assertEqual(error.code, grpc.StatusCode.INVALID_ARGUMENT.value[0])
        self.assertTrue(name.startswith(error.frame))
        self.assertEqual(len(error.frame.encode()), 255)  # "a" and 127 whole characters
        self.assertEqual(error.field, "lookups[0].source_frame")
        self.assertTrue(reply.results[1].HasField("response"))
        with self.assertRaises(grpc.RpcError) as refused:
            self.stub.GetFrame(pb.GetFrameRequest(name=name), timeout=10)
        self.assertEqual(refused.exception.code(), grpc.StatusCode.INVALID_ARGUMENT)
        self.assertTrue(name.startswith(error_detail(refused.exception).frame))
        # The C++ CLI reads the same error (before: it failed to parse the reply).
        code, _, err = cli("get", name, server=self.server.address)
        self.assertNotEqual(code, 0)
        self.assertIn("INVALID_ARGUMENT", err)
        self.assertNotIn("INTERNAL", err)
        # No protobuf ERROR line per request in the server's log.
        code = self.server.stop()
        self.assertEqual(code, 0)
        self.assertNotIn("invalid UTF-8", "".join(self.server.log))

    def test_errors_name_frame_and_wire_field(self):
        cases = [
            (lambda: self.stub.GetFrame(pb.GetFrameRequest(name="nope"), timeout=10),
             grpc.StatusCode.NOT_FOUND, "nope", "name"),
            (lambda: self.stub.ListFrames(pb.ListFramesRequest(root="nope"), timeout=10),
             grpc.StatusCode.NOT_FOUND, "nope", "root"),
            (lambda: self.stub.DeleteFrames(pb.DeleteFramesRequest(names=["nope"]), timeout=10),
             grpc.StatusCode.NOT_FOUND, "nope", "names[0]"),
            (lambda: self.stub.PutFrames(pb.PutFramesRequest(operations=[static("c", "nope")]),
                                         timeout=10),
             grpc.StatusCode.NOT_FOUND, "nope", "operations[0].upsert.parent"),
            (lambda: self.stub.DeleteFrames(pb.DeleteFramesRequest(names=["a"]), timeout=10),
             grpc.StatusCode.FAILED_PRECONDITION, "a", "names[0]"),
        ]
        for call, code, frame, field in cases:
            with self.subTest(field=field, code=code):
                with self.assertRaises(grpc.RpcError) as refused:
                    call()
                self.assertEqual(refused.exception.code(), code)
                detail = error_detail(refused.exception)
                self.assertEqual((detail.frame, detail.field), (frame, field))
                self.assertNotIn("ops[", refused.exception.details())

    def test_update_without_parent_keeps_parent_and_pose(self):
        # What a client built before `optional` sends for parent "": nothing.
        self.stub.PutFrames(pb.PutFramesRequest(operations=[pb.FrameOperation(
            upsert=pb.UpsertFrame(name="b", kind=pb.FRAME_KIND_STATIC))]), timeout=10)
        frame = self.stub.GetFrame(pb.GetFrameRequest(name="b"), timeout=10).frame
        self.assertEqual(frame.parent, "a")
        self.assertEqual(frame.pose.translation.x, 2)
        # Re-parent without the pose: the pose stays.
        self.stub.PutFrames(pb.PutFramesRequest(operations=[pb.FrameOperation(
            upsert=pb.UpsertFrame(name="b", parent="world"))]), timeout=10)
        frame = self.stub.GetFrame(pb.GetFrameRequest(name="b"), timeout=10).frame
        self.assertEqual((frame.parent, frame.pose.translation.x), ("world", 2))
        # A root, asked for explicitly.
        self.stub.PutFrames(pb.PutFramesRequest(operations=[pb.FrameOperation(
            upsert=pb.UpsertFrame(name="b", parent=""))]), timeout=10)
        self.assertEqual(self.stub.GetFrame(pb.GetFrameRequest(name="b"), timeout=10)
                         .frame.parent, "")
        # The CLI still re-parents with --parent.
        code, _, err = cli("put", "b", "--parent=a", "--static", "--translation=3,0,0",
                           server=self.server.address)
        self.assertEqual(code, 0, err)
        frame = self.stub.GetFrame(pb.GetFrameRequest(name="b"), timeout=10).frame
        self.assertEqual((frame.parent, frame.pose.translation.x), ("a", 3))

    def test_overflowing_lookup_is_an_error_naming_the_edge(self):
        self.stub.PutFrames(pb.PutFramesRequest(operations=[
            static("far1", "world", 1.7e308), static("far2", "far1", 1.7e308)]), timeout=10)
        with self.assertRaises(grpc.RpcError) as refused:
            self.stub.Lookup(pb.LookupRequest(target_frame="world", source_frame="far2"),
                             timeout=10)
        self.assertEqual(refused.exception.code(), grpc.StatusCode.OUT_OF_RANGE)
        self.assertEqual(error_detail(refused.exception).edge, "far1")

    def test_undecodable_body_is_invalid_argument(self):
        for method in ("Lookup", "PutFrames", "WatchTree", "GetStats"):
            with self.subTest(method=method):
                call = self.channel.unary_unary(f"/frametree.v1.FrameTree/{method}",
                                                request_serializer=lambda b: b,
                                                response_deserializer=lambda b: b)
                with self.assertRaises(grpc.RpcError) as refused:
                    call(b"\x0a\x7f\x01", timeout=10)
                self.assertEqual(refused.exception.code(), grpc.StatusCode.INVALID_ARGUMENT)
                self.assertEqual(error_detail(refused.exception).field, "request")

    def test_invalid_utf8_requests_do_not_flood_the_log(self):
        # Protobuf logs an ERROR line for each such request before it is refused: at most one
        # line per 10 s reaches the server's log.
        call = self.channel.unary_unary("/frametree.v1.FrameTree/GetFrame",
                                        request_serializer=lambda b: b,
                                        response_deserializer=lambda b: b)
        for _ in range(200):
            with self.assertRaises(grpc.RpcError) as refused:
                call(b"\x0a\x02\xc3\x28", timeout=10)  # name: bytes that are not UTF-8
            self.assertEqual(refused.exception.code(), grpc.StatusCode.INVALID_ARGUMENT)
        self.assertEqual(self.server.stop(), 0)
        lines = [line for line in "".join(self.server.log).splitlines() if "UTF-8" in line]
        self.assertLessEqual(len(lines), 2, lines)

    def test_health_answers_for_the_service_name(self):
        check = self.channel.unary_unary("/grpc.health.v1.Health/Check",
                                         request_serializer=lambda b: b,
                                         response_deserializer=lambda b: b)
        for service in ("", "frametree.v1.FrameTree"):
            with self.subTest(service=service):
                self.assertEqual(check(health_request(service), timeout=10), b"\x08\x01")


class ShutdownStatusTest(unittest.TestCase):
    def test_calls_at_sigterm_get_unavailable_with_detail(self):
        with ServerProcess("--shutdown_grace=2s") as server:
            channel = grpc.insecure_channel(server.address)
            stub = pb_grpc.FrameTreeStub(channel)
            stub.PutFrames(pb.PutFramesRequest(operations=[
                pb.FrameOperation(upsert=pb.UpsertFrame(name="world"))]), timeout=10)
            outcomes, details = {}, []
            lock = threading.Lock()
            started = threading.Barrier(9)

            def reader():
                # A client that stops at the first UNAVAILABLE (as it should: go elsewhere).
                own = grpc.insecure_channel(server.address)
                s = pb_grpc.FrameTreeStub(own)
                started.wait()
                while True:
                    try:
                        s.Lookup(pb.LookupRequest(target_frame="world", source_frame="world"),
                                 timeout=10)
                        code = "OK"
                    except grpc.RpcError as e:
                        code = e.code().name
                        with lock:
                            details.append((e.details(), error_detail(e)))
                    with lock:
                        outcomes[code] = outcomes.get(code, 0) + 1
                    if code != "OK":
                        own.close()
                        return

            threads = [threading.Thread(target=reader) for _ in range(8)]
            for t in threads:
                t.start()
            started.wait()
            deadline = time.monotonic() + 30
            while outcomes.get("OK", 0) < 100 and time.monotonic() < deadline:
                time.sleep(0.01)
            self.assertEqual(server.stop(signal.SIGTERM, timeout=15), 0)
            for t in threads:
                t.join(timeout=30)
            channel.close()
            self.assertEqual(set(outcomes) - {"OK"}, {"UNAVAILABLE"}, outcomes)
            shutting_down = [d for d, detail in details if "shutting down" in (d or "")]
            self.assertTrue(shutting_down, details)
            for message, detail in details:
                if "shutting down" in (message or ""):
                    self.assertIsNotNone(detail)
                    self.assertEqual(detail.code, grpc.StatusCode.UNAVAILABLE.value[0])


if __name__ == "__main__":
    unittest.main()
