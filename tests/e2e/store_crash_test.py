"""End-to-end durability of the SQLite store with the real binary.

* Crash: several clients write batches while the server is SIGKILLed at a random moment (after
  a random number of acknowledged writes, at least one per round), for several rounds. No write
  fails before the kill. After each restart every acknowledged write is there with its
  contents, no batch is partly applied, and the revision never goes back.
* Refusal: a corrupt, truncated, empty or foreign file at the store path, or one whose log holds
  a damaged row, stops the server with a clear message, and the file is left byte for byte as
  it was.
"""

import os
import random
import signal
import sys
import tempfile
import threading
import unittest

import grpc

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "interop"))
from ft_proto import pb, pb_grpc  # noqa: E402
import ft_e2e  # noqa: E402
from ft_e2e import ServerProcess  # noqa: E402

ROUNDS = int(os.environ.get("FRAMETREE_CRASH_ROUNDS", "20"))
CLIENTS = 4
FRAMES_PER_BATCH = 5
SEED = 20261214


def static(name, parent, x):
    return pb.FrameOperation(upsert=pb.UpsertFrame(
        name=name, parent=parent, kind=pb.FRAME_KIND_STATIC,
        pose=pb.TransformInput(rotation_translation=pb.RotationTranslation(
            rotation=pb.Quaternion(w=1), translation=pb.Vector3(x=x)))))


class CrashTest(unittest.TestCase):
    def test_sigkill_during_write_storm_loses_no_acknowledged_write(self):
        rng = random.Random(SEED)
        with tempfile.TemporaryDirectory() as d:
            db = os.path.join(d, "frametree.db")
            acked = {}  # client -> highest acknowledged sequence number
            last_revision = 0
            for round_ in range(ROUNDS):
                with ServerProcess(f"--store={db}") as server:
                    channel = grpc.insecure_channel(server.address)
                    stub = pb_grpc.FrameTreeStub(channel)
                    self.check_state(stub, acked, last_revision, round_)
                    if round_ == 0:
                        stub.PutFrames(pb.PutFramesRequest(operations=[
                            pb.FrameOperation(upsert=pb.UpsertFrame(name="world"))]), timeout=10)
                    stop = threading.Event()
                    killed = threading.Event()
                    acks = threading.Condition()
                    revisions = []
                    failed_before_kill = []

                    def writer(c):
                        seq = acked.get(c, 0)
                        while not stop.is_set():
                            seq += 1
                            ops = [static(f"c{c}/f{i}", "world", seq) for i in range(FRAMES_PER_BATCH)]
                            try:
                                r = stub.PutFrames(pb.PutFramesRequest(operations=ops), timeout=5)
                            except grpc.RpcError as e:
                                with acks:
                                    if not killed.is_set():
                                        failed_before_kill.append(f"{e.code().name}: {e.details()}")
                                    acks.notify_all()
                                return  # the server died: this write is unacknowledged
                            with acks:
                                acked[c] = seq
                                revisions.append(r.revision)
                                acks.notify_all()

                    threads = [threading.Thread(target=writer, args=(c,)) for c in range(CLIENTS)]
                    for t in threads:
                        t.start()
                    # Kill after a random number of acknowledged writes of this round.
                    target = rng.randint(1, 60)
                    with acks:
                        reached = acks.wait_for(
                            lambda: len(revisions) >= target or failed_before_kill, timeout=60)
                        killed.set()
                    server.proc.send_signal(signal.SIGKILL)
                    server.proc.wait(timeout=10)
                    stop.set()
                    for t in threads:
                        t.join(timeout=10)
                    channel.close()
                    self.assertEqual(failed_before_kill, [], f"round {round_}: a write failed "
                                     "while the server was up")
                    self.assertTrue(reached, f"round {round_}: {len(revisions)} writes "
                                    f"acknowledged, {target} expected before the kill")
                    last_revision = max(last_revision, max(revisions))
            with ServerProcess(f"--store={db}") as server:
                stub = pb_grpc.FrameTreeStub(grpc.insecure_channel(server.address))
                self.check_state(stub, acked, last_revision, ROUNDS)
                self.assertEqual(server.stop(), 0)

    def check_state(self, stub, acked, last_revision, round_):
        frames = stub.ListFrames(pb.ListFramesRequest(), timeout=10)
        self.assertGreaterEqual(frames.revision, last_revision, f"round {round_}: revision went back")
        by_client = {}
        for f in frames.frames:
            if f.name.startswith("c"):
                client, _ = f.name.split("/")
                by_client.setdefault(int(client[1:]), set()).add(round(f.pose.translation.x))
        for c, seq in acked.items():
            values = by_client.get(c, set())
            self.assertEqual(len(values), 1, f"round {round_}: client {c}'s batch is partly "
                                             f"applied: {sorted(values)}")
            self.assertGreaterEqual(values.pop(), seq,
                                    f"round {round_}: client {c} lost acknowledged write {seq}")


class RefuseBadFileTest(unittest.TestCase):
    def refused(self, content, reason):
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "store.db")
            with open(path, "wb") as f:
                f.write(content)
            r = ft_e2e.run_server(f"--store={path}")
            self.assertEqual(r.returncode, 1, r.stderr)
            self.assertIn(reason, r.stderr)
            self.assertIn("will not modify it", r.stderr)
            with open(path, "rb") as f:
                self.assertEqual(f.read(), content, "the store file was modified")

    def test_empty_file(self):
        self.refused(b"", "empty")

    def test_foreign_file(self):
        self.refused(b"# not a database\n" * 100, "not a SQLite database")

    def test_truncated_header(self):
        self.refused(b"SQLite format 3\x00" + b"\x10\x00", "truncated")

    def test_corrupt_and_foreign_sqlite(self):
        with tempfile.TemporaryDirectory() as d:
            good = os.path.join(d, "good.db")
            with ServerProcess(f"--store={good}") as server:
                stub = pb_grpc.FrameTreeStub(grpc.insecure_channel(server.address))
                stub.PutFrames(pb.PutFramesRequest(operations=[
                    pb.FrameOperation(upsert=pb.UpsertFrame(name="world"))] + [
                    static(f"f{i}", "world", i) for i in range(200)]), timeout=10)
                self.assertEqual(server.stop(), 0)
            with open(good, "rb") as f:
                data = bytearray(f.read())
        # Garbage over the pages after the header page: SQLite's own check finds it.
        corrupt = bytes(data[:4096]) + bytes(random.Random(SEED).randbytes(len(data) - 4096))
        self.refused(corrupt, "corrupt")
        import sqlite3
        with tempfile.TemporaryDirectory() as d:
            other = os.path.join(d, "other.db")
            con = sqlite3.connect(other)
            con.execute("CREATE TABLE t (x)")
            con.commit()
            con.close()
            with open(other, "rb") as f:
                content = f.read()
        self.refused(content, "another application's SQLite database")

    def test_malformed_log_row(self):
        # A server killed after a few writes leaves them in the store's log (a clean stop would
        # fold them into the frames table); one log row damaged afterwards is refused.
        import sqlite3
        with tempfile.TemporaryDirectory() as d:
            good = os.path.join(d, "good.db")
            with ServerProcess(f"--store={good}") as server:
                stub = pb_grpc.FrameTreeStub(grpc.insecure_channel(server.address))
                stub.PutFrames(pb.PutFramesRequest(operations=[
                    pb.FrameOperation(upsert=pb.UpsertFrame(name="world"))]), timeout=10)
                for i in range(3):
                    stub.PutFrames(pb.PutFramesRequest(operations=[
                        static(f"f{i}", "world", i)]), timeout=10)
                server.proc.send_signal(signal.SIGKILL)
                server.proc.wait(timeout=10)
            con = sqlite3.connect(good)
            rows = con.execute("SELECT revision FROM log ORDER BY revision").fetchall()
            self.assertEqual([r[0] for r in rows], [1, 2, 3, 4])
            # One byte of a name changed ("f1" -> "g1", still a well-formed row): only the
            # row's checksum tells.
            blob = con.execute("SELECT images FROM log WHERE revision = 3").fetchone()[0]
            self.assertEqual(blob[10:12], b"f1")  # after format, count, tag, length
            con.execute("UPDATE log SET images = substr(images, 1, 10) || x'67' || "
                        "substr(images, 12) WHERE revision = 3")
            con.commit()
            con.close()
            self.assertFalse(os.path.exists(good + "-wal"))
            with open(good, "rb") as f:
                content = f.read()
        self.refused(content, "the log row of revision 3 is malformed: checksum mismatch")


if __name__ == "__main__":
    unittest.main()
