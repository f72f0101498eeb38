"""End-to-end: SIGTERM while clients write, read and watch. The server must end watch streams
with UNAVAILABLE, let in-flight calls finish, and exit 0 within its --shutdown_grace."""

import os
import signal
import sys
import tempfile
import threading
import time
import unittest

import grpc

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "interop"))
from ft_proto import pb, pb_grpc  # noqa: E402
from ft_e2e import ServerProcess  # noqa: E402


def put_op(name, parent, x):
    return pb.FrameOperation(upsert=pb.UpsertFrame(
        name=name, parent=parent, pose=pb.TransformInput(rotation_translation=pb.RotationTranslation(
            rotation=pb.Quaternion(w=1), translation=pb.Vector3(x=x)))))


class ShutdownUnderLoadTest(unittest.TestCase):
    def test_sigterm_under_load_exits_zero_within_grace(self):
        with ServerProcess("--shutdown_grace=2s") as server:
            channel = grpc.insecure_channel(server.address)
            stub = pb_grpc.FrameTreeStub(channel)
            stub.PutFrames(pb.PutFramesRequest(operations=[
                pb.FrameOperation(upsert=pb.UpsertFrame(name="world")),
                put_op("a", "world", 0)]), timeout=10)
            outcomes = {}
            lock = threading.Lock()
            stop = threading.Event()

            def record(code):
                with lock:
                    outcomes[code] = outcomes.get(code, 0) + 1

            def writer(i):
                x = 0
                while not stop.is_set():
                    x += 1
                    try:
                        stub.PutFrames(pb.PutFramesRequest(operations=[put_op(f"w{i}", "world", x)]),
                                       timeout=5)
                        record("OK")
                    except grpc.RpcError as e:
                        record(e.code().name)
                        if e.code() == grpc.StatusCode.UNAVAILABLE:
                            return

            def reader():
                while not stop.is_set():
                    try:
                        stub.Lookup(pb.LookupRequest(target_frame="world", source_frame="a"),
                                    timeout=5)
                        record("OK")
                    except grpc.RpcError as e:
                        record(e.code().name)
                        if e.code() == grpc.StatusCode.UNAVAILABLE:
                            return

            watch_status = []

            def watcher():
                call = stub.WatchTree(pb.WatchTreeRequest())
                try:
                    for _ in call:
                        pass
                except grpc.RpcError as e:
                    watch_status.append((e.code(), e.details()))

            threads = [threading.Thread(target=writer, args=(i,)) for i in range(3)]
            threads += [threading.Thread(target=reader) for _ in range(2)]
            threads += [threading.Thread(target=watcher) for _ in range(2)]
            for t in threads:
                t.start()
            time.sleep(1.0)
            start = time.monotonic()
            code = server.stop(signal.SIGTERM, timeout=15)
            elapsed = time.monotonic() - start
            stop.set()
            for t in threads:
                t.join(timeout=10)
            channel.close()
            self.assertEqual(code, 0, "".join(server.log))
            self.assertLess(elapsed, 2.0 + 3.0)  # the grace, plus margin for a loaded machine
            self.assertGreater(outcomes.get("OK", 0), 0)
            unexpected = set(outcomes) - {"OK", "UNAVAILABLE", "CANCELLED"}
            self.assertFalse(unexpected, outcomes)
            self.assertEqual(len(watch_status), 2)
            for status, details in watch_status:
                self.assertEqual(status, grpc.StatusCode.UNAVAILABLE, details)

    def test_sigterm_under_load_loses_no_acknowledged_write(self):
        with tempfile.TemporaryDirectory() as d:
            db = os.path.join(d, "store.db")
            acked = {}
            with ServerProcess(f"--store={db}", "--shutdown_grace=2s") as server:
                channel = grpc.insecure_channel(server.address)
                stub = pb_grpc.FrameTreeStub(channel)
                stub.PutFrames(pb.PutFramesRequest(operations=[
                    pb.FrameOperation(upsert=pb.UpsertFrame(name="world"))]), timeout=10)
                stop = threading.Event()
                lock = threading.Lock()

                def writer(i):
                    x = 0
                    while not stop.is_set():
                        x += 1
                        try:
                            stub.PutFrames(pb.PutFramesRequest(
                                operations=[put_op(f"w{i}", "world", x)]), timeout=5)
                        except grpc.RpcError:
                            return
                        with lock:
                            acked[i] = x

                threads = [threading.Thread(target=writer, args=(i,)) for i in range(4)]
                for t in threads:
                    t.start()
                time.sleep(1.0)
                code = server.stop(signal.SIGTERM, timeout=15)
                stop.set()
                for t in threads:
                    t.join(timeout=10)
                channel.close()
                self.assertEqual(code, 0, "".join(server.log))
            self.assertTrue(acked)
            with ServerProcess(f"--store={db}") as server:
                stub = pb_grpc.FrameTreeStub(grpc.insecure_channel(server.address))
                frames = {f.name: f.pose.translation.x
                          for f in stub.ListFrames(pb.ListFramesRequest(), timeout=10).frames}
                for i, x in acked.items():
                    self.assertGreaterEqual(frames.get(f"w{i}", 0), x,
                                            f"writer {i}: acknowledged write {x} lost")
                self.assertEqual(server.stop(), 0)


if __name__ == "__main__":
    unittest.main()
