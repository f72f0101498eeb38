"""End-to-end: the store on a full or read-only file system (a small tmpfs this test mounts).
Writes fail with RESOURCE_EXHAUSTED or UNAVAILABLE, reads keep working, the tree served stays
equal to the stored one, and writes succeed again once space (or write access) returns.

Mounting needs root (CAP_SYS_ADMIN); where it is not allowed the test says so and is skipped.
"""

import os
import subprocess
import sys
import tempfile
import unittest

import grpc

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "interop"))
from ft_proto import pb, pb_grpc  # noqa: E402
from ft_e2e import ServerProcess  # noqa: E402


def static(name, x):
    return pb.FrameOperation(upsert=pb.UpsertFrame(
        name=name, parent="world", kind=pb.FRAME_KIND_STATIC,
        pose=pb.TransformInput(rotation_translation=pb.RotationTranslation(
            rotation=pb.Quaternion(w=1), translation=pb.Vector3(x=x)))))


def mount(*args):
    return subprocess.run(["mount", *args], capture_output=True, text=True)


class StoreFaultsTest(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.mkdtemp(prefix="ft-faults-")
        r = mount("-t", "tmpfs", "-o", "size=2m", "tmpfs", self.dir)
        if r.returncode != 0:
            os.rmdir(self.dir)
            self.skipTest(f"cannot mount a tmpfs here (needs root): {r.stderr.strip()}")

    def tearDown(self):
        subprocess.run(["umount", self.dir], capture_output=True)
        os.rmdir(self.dir)

    def frames(self, stub):
        r = stub.ListFrames(pb.ListFramesRequest(), timeout=10)
        return r.revision, {f.name: f.pose.translation.x for f in r.frames}

    def test_full_then_space_returns(self):
        db = os.path.join(self.dir, "frametree.db")
        with ServerProcess(f"--store={db}") as server:
            stub = pb_grpc.FrameTreeStub(grpc.insecure_channel(server.address))
            stub.PutFrames(pb.PutFramesRequest(operations=[
                pb.FrameOperation(upsert=pb.UpsertFrame(name="world")), static("a", 1)]), timeout=10)
            # Fill the file system to the last byte.
            filler = os.path.join(self.dir, "filler")
            fd = os.open(filler, os.O_WRONLY | os.O_CREAT, 0o600)
            for chunk in (65536, 1):
                try:
                    while True:
                        os.write(fd, b"\0" * chunk)
                except OSError:
                    pass
            os.close(fd)
            before = self.frames(stub)
            failures = 0
            for i in range(20):  # SQLite may find room in free pages for a while: write until full
                try:
                    stub.PutFrames(pb.PutFramesRequest(operations=[
                        static(f"big{i}_{j}", j) for j in range(200)]), timeout=10)
                    before = self.frames(stub)
                except grpc.RpcError as e:
                    self.assertIn(e.code(), (grpc.StatusCode.RESOURCE_EXHAUSTED,
                                             grpc.StatusCode.UNAVAILABLE), e.details())
                    failures += 1
                    break
            self.assertEqual(failures, 1, "the full file system never failed a write")
            self.assertEqual(self.frames(stub), before, "a failed write changed the served tree")
            stub.Lookup(pb.LookupRequest(target_frame="world", source_frame="a"), timeout=10)
            os.remove(filler)
            r = stub.PutFrames(pb.PutFramesRequest(operations=[static("after", 7)]), timeout=10)
            self.assertEqual(r.revision, before[0] + 1)
            served = self.frames(stub)
            self.assertEqual(server.stop(), 0)
        with ServerProcess(f"--store={db}") as server:
            stub = pb_grpc.FrameTreeStub(grpc.insecure_channel(server.address))
            self.assertEqual(self.frames(stub), served, "the stored tree differs from the served one")
            self.assertEqual(server.stop(), 0)

    def test_read_only_storage_serves_reads_and_refuses_writes(self):
        db = os.path.join(self.dir, "frametree.db")
        with ServerProcess(f"--store={db}") as server:
            stub = pb_grpc.FrameTreeStub(grpc.insecure_channel(server.address))
            stub.PutFrames(pb.PutFramesRequest(operations=[
                pb.FrameOperation(upsert=pb.UpsertFrame(name="world")), static("a", 1)]), timeout=10)
            stored = self.frames(stub)
            self.assertEqual(server.stop(), 0)
        # A file system cannot become read-only under a process writing to it (EBUSY), so the
        # server starts on storage that already is.
        self.assertEqual(mount("-o", "remount,ro", self.dir).returncode, 0)
        with ServerProcess(f"--store={db}") as server:
            stub = pb_grpc.FrameTreeStub(grpc.insecure_channel(server.address))
            self.assertEqual(self.frames(stub), stored)
            with self.assertRaises(grpc.RpcError) as ctx:
                stub.PutFrames(pb.PutFramesRequest(operations=[static("b", 2)]), timeout=10)
            self.assertEqual(ctx.exception.code(), grpc.StatusCode.UNAVAILABLE)
            self.assertIn("read-only", ctx.exception.details())
            self.assertEqual(self.frames(stub), stored)
            self.assertEqual(server.stop(), 0)
        self.assertEqual(mount("-o", "remount,rw", self.dir).returncode, 0)
        with ServerProcess(f"--store={db}") as server:
            stub = pb_grpc.FrameTreeStub(grpc.insecure_channel(server.address))
            r = stub.PutFrames(pb.PutFramesRequest(operations=[static("b", 2)]), timeout=10)
            self.assertEqual(r.revision, stored[0] + 1)
            self.assertEqual(server.stop(), 0)


if __name__ == "__main__":
    unittest.main()
