"""Client.watch_tree and Client.watch_transform: events in order, snapshots (also in parts),
and resumption after the server restarts (a SQLite store keeps the revisions), with no gap and
no duplicate; the end of a watch by close(), deadline, lost history or failed reconnects."""

import threading
import time

import pytest

import frametree
from frametree import Batch, Transform, errors

S = 1_000_000_000
T0 = 1_700_000_000 * S
# Servers that restart under an open watch: a stopping server lets watches run this long
# before it cancels them (default 5 s).
GRACE = "--shutdown_grace=300ms"


def take(watch, n):
    return [next(watch) for _ in range(n)]


@pytest.fixture
def fresh(start_server):
    s = start_server()
    with frametree.Client(s.address) as c:
        yield s, c


def test_tree_watch_snapshot_then_every_change_in_order(fresh):
    _, c = fresh
    c.put_static("world", "", Transform())
    c.put_static("arm", "world", Transform(translation=(1, 0, 0)))
    with c.watch_tree() as watch:
        snap = next(watch)
        assert snap.snapshot and snap.revision == 2
        assert [(ch.kind, ch.frame.name) for ch in snap.changes] == [("created", "world"),
                                                                     ("created", "arm")]
        c.put_samples("cam", "arm", [T0, T0 + S], [Transform(), Transform()],
                      authority="camera-driver")
        c.put_static("arm", "world", Transform(translation=(2, 0, 0)))
        c.put_frames(Batch().upsert("cam", parent="world"))
        c.put_frames(Batch().put_static("cam", "world", Transform()))
        c.delete("cam")
        events = take(watch, 5)
    assert [e.revision for e in events] == [3, 4, 5, 6, 7]
    assert not any(e.snapshot for e in events)
    created = events[0]
    assert created.authority == "camera-driver" and created.commit_time_ns > 0
    assert created.changes[0].kind == "created"
    assert [s.stamp_ns for s in created.changes[0].samples] == [T0, T0 + S]
    assert events[1].changes[0].kind == "updated"
    assert events[1].changes[0].frame.transform.isclose(Transform(translation=(2, 0, 0)))
    assert events[2].changes[0].kind == "reparented"
    assert events[3].changes[0].kind == "retyped"
    assert (events[4].changes[0].kind, events[4].changes[0].frame.name) == ("deleted", "cam")
    assert watch.last_revision == 7


def test_tree_watch_after_a_revision_and_of_a_subtree(fresh):
    _, c = fresh
    c.put_static("world", "", Transform())
    c.put_static("a", "world", Transform())
    start = c.put_static("b", "world", Transform()).revision
    c.put_static("a/x", "a", Transform())
    c.put_static("b/y", "b", Transform())
    with c.watch_tree(start_after_revision=start) as watch:
        assert [e.revision for e in take(watch, 2)] == [start + 1, start + 2]
    with c.watch_tree("a") as watch:
        snap = next(watch)
        assert snap.snapshot and {ch.frame.name for ch in snap.changes} == {"a", "a/x"}
        c.put_static("b/z", "b", Transform())  # outside the subtree
        c.put_static("a/w", "a", Transform())
        event = next(watch)
        assert [ch.frame.name for ch in event.changes] == ["a/w"]


def test_a_snapshot_sent_in_parts_arrives_as_one_event(fresh):
    _, c = fresh
    batch = Batch().put_static("world", "", Transform())
    for i in range(2_500):  # more than the 1,000 frames of one snapshot part
        batch.put_static(f"f{i}", "world", Transform(translation=(i, 0, 0)))
    c.put_frames(batch)
    with c.watch_tree() as watch:
        snap = next(watch)
        assert snap.snapshot and len(snap.changes) == 2_501
        assert snap.changes[0].frame.name == "world"
        c.put_static("last", "world", Transform())
        assert [ch.frame.name for ch in next(watch).changes] == ["last"]


def test_close_from_another_thread_ends_the_iteration(fresh):
    _, c = fresh
    c.put_static("world", "", Transform())
    watch = c.watch_tree()
    next(watch)
    timer = threading.Timer(0.3, watch.close)
    timer.start()
    t = time.monotonic()
    with pytest.raises(StopIteration):
        next(watch)  # blocks until closed
    assert time.monotonic() - t < 5
    assert list(watch) == []


def test_the_whole_watch_has_a_deadline(fresh):
    _, c = fresh
    c.put_static("world", "", Transform())
    watch = c.watch_tree(timeout=0.5)
    next(watch)
    with pytest.raises(errors.DeadlineExceeded):
        next(watch)


def test_resumes_after_a_server_restart_without_gap_or_duplicate(start_server, tmp_path):
    s = start_server(f"--store={tmp_path / 'tree.db'}", GRACE)
    disconnects = []
    with frametree.Client(s.address) as c:
        c.put_static("world", "", Transform())
        watch = c.watch_tree(on_disconnect=disconnects.append, initial_backoff=0.05)
        assert next(watch).revision == 1
        for i in range(2, 4):
            c.put_static(f"f{i}", "world", Transform())
        assert [e.revision for e in take(watch, 2)] == [2, 3]
        s.restart()  # the stream breaks; the revisions are on disk
        # Committed while the watch is disconnected (it reconnects on the next read).
        with frametree.Client(s.address) as other:
            for i in range(4, 6):
                other.put_static(f"f{i}", "world", Transform())
        resumed = take(watch, 2)
        assert [e.revision for e in resumed] == [4, 5]
        assert [e.changes[0].frame.name for e in resumed] == ["f4", "f5"]
        assert not any(e.snapshot for e in resumed)
        c.put_static("f6", "world", Transform())
        assert next(watch).revision == 6
        assert watch.reconnects >= 1 and disconnects
        assert all(isinstance(d, frametree.FrametreeError) for d in disconnects)
        watch.close()


def test_transform_watch_resumes_and_drops_the_value_it_already_had(start_server, tmp_path):
    s = start_server(f"--store={tmp_path / 'tree.db'}", GRACE)
    with frametree.Client(s.address) as c:
        c.put_static("world", "", Transform())
        c.put_static("arm", "world", Transform(translation=(1, 0, 0)))
        watch = c.watch_transform("world", "arm", initial_backoff=0.05)
        first = next(watch)
        assert first.revision == 2 and first.error is None
        assert first.value.transform.isclose(Transform(translation=(1, 0, 0)))
        s.restart()
        with frametree.Client(s.address) as other:
            other.put_static("arm", "world", Transform(translation=(2, 0, 0)))
        # After the reconnect the server sends the current value first: revision 3 is new;
        # had nothing been written, revision 2 again would have been dropped.
        event = next(watch)
        assert event.revision == 3
        assert event.value.transform.isclose(Transform(translation=(2, 0, 0)))
        c.delete("arm")
        gone = next(watch)
        assert gone.revision == 4 and gone.value is None
        assert isinstance(gone.error, errors.NotFound) and gone.error.detail.frame == "arm"
        c.put_static("arm", "world", Transform(translation=(3, 0, 0)))
        back = next(watch)
        assert back.revision == 5 and back.value.transform.isclose(
            Transform(translation=(3, 0, 0)))
        assert watch.reconnects >= 1
        watch.close()


def test_transform_watch_options(fresh):
    _, c = fresh
    c.put_static("world", "", Transform())
    c.put_samples("d", "world", [T0], [Transform()], history_window=3600 * S)
    with c.watch_transform("world", "d", "latest_common", deadband_distance_m=0.5) as watch:
        assert next(watch).value.time_ns == T0
        c.put_sample("d", "world", Transform(translation=(0.1, 0, 0)), T0 + S)  # in the band
        c.put_sample("d", "world", Transform(translation=(1.0, 0, 0)), T0 + 2 * S)
        event = next(watch)
        assert event.value.time_ns == T0 + 2 * S
    with pytest.raises(ValueError, match="latest_common"):
        c.watch_transform("world", "d", T0)


def test_lost_history_ends_the_watch_or_resyncs(start_server):
    for resync in (False, True):
        s = start_server(GRACE)  # memory: a restart loses the revisions
        with frametree.Client(s.address) as c:
            c.put_static("world", "", Transform())
            c.put_static("a", "world", Transform())
            c.put_static("b", "world", Transform())
            watch = c.watch_tree(start_after_revision=1, resync_with_snapshot=resync,
                                 initial_backoff=0.05)
            assert [e.revision for e in take(watch, 2)] == [2, 3]
            s.restart()
            c.put_static("root", "", Transform())  # revision 1 of a different history
            if not resync:
                with pytest.raises(errors.OutOfRange):
                    next(watch)
            else:
                snap = next(watch)
                assert snap.snapshot and snap.revision == 1
                assert [ch.frame.name for ch in snap.changes] == ["root"]
            watch.close()


def test_bounded_reconnects_end_with_the_last_error(start_server):
    s = start_server(GRACE)
    with frametree.Client(s.address) as c:
        c.put_static("world", "", Transform())
        watch = c.watch_tree(max_reconnects=2, initial_backoff=0.05, max_backoff=0.1)
        next(watch)
        s.stop()
        t = time.monotonic()
        with pytest.raises(errors.Unavailable):
            next(watch)
        assert time.monotonic() - t < 5


def test_closing_the_client_ends_its_watches(start_server):
    s = start_server()
    c = frametree.Client(s.address)
    c.put_static("world", "", Transform())
    watch = c.watch_tree()
    next(watch)
    c.close()
    with pytest.raises(errors.Cancelled, match="client was closed"):
        next(watch)
    assert list(watch) == []


def test_a_watch_beyond_the_servers_limit_is_resource_exhausted(start_server):
    s = start_server("--max_watchers=1")
    with frametree.Client(s.address) as c:
        c.put_static("world", "", Transform())
        with c.watch_tree() as first:
            assert next(first).snapshot
            with pytest.raises(errors.ResourceExhausted) as info:
                next(c.watch_transform("world", "world"))
            assert "--max_watchers" in info.value.detail.message
