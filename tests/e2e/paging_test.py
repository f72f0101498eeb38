"""End-to-end: a stock Python grpcio client (Debian's, default channel options: 4 MiB a
message) reads a tree of 60,001 frames, about 9 MB on the wire, from the real frametree-server:
ListFrames page by page (every page of the first page's revision, parents first across pages,
each reply far under the limit) and WatchTree's snapshot in bounded events ending with
snapshot_complete. The CLI lists the same tree whole."""

import json
import os
import sys
import unittest

import grpc

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "interop"))
from ft_proto import error_detail, pb, pb_grpc  # noqa: E402
from ft_e2e import ServerProcess, cli  # noqa: E402

MIB = 1 << 20
GROUPS, LEAVES = 600, 99
FRAMES = 1 + GROUPS * (1 + LEAVES)


def static(name, parent, x):
    return pb.FrameOperation(upsert=pb.UpsertFrame(
        name=name, parent=parent, kind=pb.FRAME_KIND_STATIC,
        pose=pb.TransformInput(rotation_translation=pb.RotationTranslation(
            rotation=pb.Quaternion(w=1), translation=pb.Vector3(x=x)))))


class PagingTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.server = ServerProcess()
        cls.channel = grpc.insecure_channel(cls.server.address)  # the default limits
        cls.stub = pb_grpc.FrameTreeStub(cls.channel)
        ops = [static("world", "", 0)]
        for g in range(GROUPS):
            group = f"robot_{g:04d}"
            ops.append(static(group, "world", g))
            ops.extend(static(f"{group}/link_{l:03d}_of_a_long_kinematic_chain", group, l)
                       for l in range(LEAVES))
            if len(ops) >= 9_000:
                cls.revision = cls.stub.PutFrames(pb.PutFramesRequest(operations=ops),
                                                  timeout=60).revision
                ops = []
        if ops:
            cls.revision = cls.stub.PutFrames(pb.PutFramesRequest(operations=ops),
                                              timeout=60).revision

    @classmethod
    def tearDownClass(cls):
        cls.channel.close()
        assert cls.server.stop() == 0, "".join(cls.server.log)

    def list_all(self, **fields):
        pages = []
        token = ""
        while True:
            page = self.stub.ListFrames(pb.ListFramesRequest(page_token=token, **fields),
                                        timeout=60)
            pages.append(page)
            token = page.next_page_token
            if not token:
                return pages

    def check_parents_first(self, frames):
        seen = set()
        for frame in frames:
            self.assertTrue(not frame.parent or frame.parent in seen, frame.name)
            seen.add(frame.name)
        self.assertEqual(len(seen), len(frames))

    def test_lists_the_whole_tree_page_by_page(self):
        for page_size, pages_expected in ((0, 61), (10_000, None)):
            pages = self.list_all(page_size=page_size)
            if pages_expected:
                self.assertEqual(len(pages), pages_expected)
            sizes = [p.ByteSize() for p in pages]
            self.assertGreater(sum(sizes), 4 * MIB)  # too big for one reply
            self.assertLessEqual(max(sizes), 2 * MIB)
            self.assertEqual({p.revision for p in pages}, {self.revision})
            self.assertEqual({p.total_size for p in pages}, {FRAMES})
            frames = [f for p in pages for f in p.frames]
            self.assertEqual(len(frames), FRAMES)
            self.check_parents_first(frames)

    def test_a_write_between_pages_does_not_tear_the_listing(self):
        first = self.stub.ListFrames(pb.ListFramesRequest(), timeout=60)
        last = "robot_0599/link_098_of_a_long_kinematic_chain"  # on the last page
        late = self.stub.PutFrames(pb.PutFramesRequest(operations=[
            static(last, "robot_0599", -1), static("late", "world", 1)]), timeout=60)
        self.assertGreater(late.revision, first.revision)
        token, frames = first.next_page_token, list(first.frames)
        while token:
            page = self.stub.ListFrames(pb.ListFramesRequest(page_token=token), timeout=60)
            self.assertEqual(page.revision, first.revision)
            frames.extend(page.frames)
            token = page.next_page_token
        by_name = {f.name: f for f in frames}
        self.assertEqual(len(by_name), FRAMES)
        self.assertNotIn("late", by_name)
        self.assertEqual(by_name[last].pose.translation.x, 98)
        # Undo, for the other cases.
        self.stub.PutFrames(pb.PutFramesRequest(operations=[static(last, "robot_0599", 98)]),
                            timeout=60)
        self.stub.DeleteFrames(pb.DeleteFramesRequest(names=["late"]), timeout=60)
        type(self).revision = self.stub.GetStats(pb.GetStatsRequest(), timeout=10).revision

    def test_a_bad_token_is_invalid_argument(self):
        with self.assertRaises(grpc.RpcError) as caught:
            self.stub.ListFrames(pb.ListFramesRequest(page_token="garbage"), timeout=10)
        self.assertEqual(caught.exception.code(), grpc.StatusCode.INVALID_ARGUMENT)
        self.assertEqual(error_detail(caught.exception).field, "page_token")

    def test_watch_sends_the_snapshot_in_bounded_events(self):
        call = self.stub.WatchTree(pb.WatchTreeRequest(), timeout=120)
        events = []
        for event in call:
            events.append(event)
            if event.snapshot_complete:
                break
        call.cancel()
        self.assertEqual(len(events), 61)
        self.assertTrue(all(e.snapshot for e in events))
        self.assertEqual([e.snapshot_complete for e in events].count(True), 1)
        self.assertEqual(len({e.revision for e in events}), 1)
        self.assertLessEqual(max(e.ByteSize() for e in events), 2 * MIB)
        self.assertLessEqual(max(len(e.changes) for e in events), 1_000)
        frames = [c.frame for e in events for c in e.changes]
        self.assertEqual(len(frames), FRAMES)
        self.check_parents_first(frames)

    def test_the_cli_lists_the_whole_tree(self):
        code, out, err = cli("tree", "--json", server=self.server.address, timeout=120)
        self.assertEqual(code, 0, err)
        listed = json.loads(out)
        self.assertEqual(len(listed["frames"]), FRAMES)


if __name__ == "__main__":
    unittest.main()
