"""frametree.Client against the real server: every method, checked against the core's math
(frametree.Transform) and against what the server stores."""

import datetime as dt
import math

import numpy as np
import pytest

import frametree
from frametree import Batch, Query, Transform, errors

S = 1_000_000_000
T0 = 1_700_000_000 * S  # a stamp (ns)


def close(a, b, atol=1e-9):
    return a.isclose(b, atol=atol)


@pytest.fixture
def c(start_server):
    """A client of a fresh server (each test its own tree)."""
    s = start_server()
    with frametree.Client(s.address, authority="tests") as client:
        yield client


# ------------------------------------------------------------------------------ construction

def test_address_from_argument_environment_or_the_clis_default(monkeypatch, server):
    monkeypatch.delenv("FRAMETREE_SERVER", raising=False)
    assert frametree.Client().address == "127.0.0.1:50051"
    monkeypatch.setenv("FRAMETREE_SERVER", "")
    assert frametree.Client().address == "127.0.0.1:50051"
    monkeypatch.setenv("FRAMETREE_SERVER", server.address)
    with frametree.Client() as c:
        assert c.address == server.address
        assert c.health() == "SERVING"
    assert frametree.Client("unix:/nowhere.sock").address == "unix:/nowhere.sock"


def test_attributes_and_argument_checks():
    c = frametree.Client("127.0.0.1:1", token="s3cret", timeout=2.5)
    assert (c.address, c.tls, c.token, c.timeout) == ("127.0.0.1:1", None, "s3cret", 2.5)
    assert "s3cret" not in repr(c)
    assert frametree.Client("127.0.0.1:1", tls=True).tls == frametree.Tls()
    assert frametree.Client("127.0.0.1:1", tls=False).tls is None
    with pytest.raises(TypeError, match="tls"):
        frametree.Client("127.0.0.1:1", tls="yes")
    with pytest.raises(ValueError, match="timeout"):
        frametree.Client("127.0.0.1:1", timeout=0)
    with pytest.raises(ValueError, match="cert and key"):
        frametree.Client("127.0.0.1:1", tls=frametree.Tls(cert="c.pem"))
    with pytest.raises(FileNotFoundError, match="Tls.ca"):
        frametree.Client("127.0.0.1:1", tls=frametree.Tls(ca="/nonexistent/ca.pem"))


# ------------------------------------------------------------------------------ writes

def test_put_static_and_get_frame(c):
    X_world_arm = Transform.from_rpy(0.1, -0.2, 0.3, translation=(1.0, 2.0, 3.0))
    w1 = c.put_static("world", "", Transform())
    w2 = c.put_static("arm", "world", X_world_arm, authority="calibration")
    assert w2.revision == w1.revision + 1
    assert w2.commit_time_ns >= w1.commit_time_ns > 0
    got = c.get_frame("arm")
    assert got.revision == w2.revision
    f = got.frame
    assert (f.name, f.parent, f.kind, f.depth, f.child_count) == ("arm", "world", "static", 1, 0)
    assert close(f.transform, X_world_arm)
    assert f.authority == "calibration" and f.modified_revision == w2.revision
    assert f.newest_stamp_ns is None and f.sample_count == 0
    assert c.get_frame("world").frame.authority == "tests"  # the client's authority
    # A 4x4 matrix is a pose too.
    c.put_static("arm2", "world", X_world_arm.as_matrix())
    assert close(c.get_frame("arm2").frame.transform, X_world_arm)
    # Reading an older revision.
    assert c.get_frame("world", at_revision=w1.revision).revision == w1.revision


def test_put_sample_with_every_time_form_and_limits(c):
    c.put_static("world", "", Transform())
    X = Transform(translation=(0, 0, 1))
    c.put_sample("cam", "world", X, T0, history_window=dt.timedelta(hours=1), max_samples=5,
                 ttl=np.timedelta64(3600, "s"))
    c.put_sample("cam", "world", X, dt.datetime.fromtimestamp(1_700_000_001, dt.timezone.utc))
    c.put_sample("cam", "world", X, np.datetime64(1_700_000_002_000, "ms"))
    f = c.get_frame("cam").frame
    assert f.kind == "dynamic" and f.sample_count == 3
    assert (f.oldest_stamp_ns, f.newest_stamp_ns) == (T0, T0 + 2 * S)
    assert f.history_window_ns == 3600 * S and f.history_max_samples == 5
    assert f.ttl_ns == 3600 * S
    # Without a stamp: the server's commit time.
    w = c.put_sample("cam", "world", X)
    assert c.get_frame("cam").frame.newest_stamp_ns == w.commit_time_ns


def test_put_samples_interpolates_between_them(c):
    c.put_static("world", "", Transform())
    stamps = np.array([T0, T0 + 2 * S], dtype=np.int64)
    poses = [Transform(translation=(0, 0, 0)), Transform(translation=(2, 4, 0))]
    w = c.put_samples("base", "world", stamps, poses, history_window=3600 * S)
    f = c.get_frame("base").frame
    assert f.sample_count == 2 and f.modified_revision == w.revision
    mid = c.lookup("world", "base", T0 + S)
    assert mid.time_ns == T0 + S
    np.testing.assert_allclose(mid.transform.translation, [1, 2, 0], atol=1e-12)


def test_put_frames_batch_upserts_moves_deletes_atomically(c):
    c.put_static("world", "", Transform())
    base = c.stats().revision
    turn = Transform.from_rpy(0, 0, math.pi / 2)
    batch = (Batch(expected_revision=base, authority="planner")
             .put_static("table", "world", Transform(translation=(1, 0, 0)))
             .upsert("robot", parent="world", kind="dynamic", stamps=[T0],
                     poses=[Transform(translation=(0, 1, 0))], history_window=3600 * S,
                     max_samples=10, ttl=600 * S)
             .put_static("cup", "table", Transform(translation=(0, 0, 1)))
             .move("cup", Transform(translation=(0.5, 0, 0)), expressed_in="parent")
             .move("table", turn, expressed_in="frame")
             .put_static("junk", "world", Transform())
             .put_static("junk/child", "junk", Transform()))
    assert len(batch) == 7
    w = c.put_frames(batch)
    assert w.revision == base + 1  # one revision for the whole batch
    listed = {f.name: f for f in c.list_frames().frames}
    assert listed["robot"].kind == "dynamic" and listed["robot"].ttl_ns == 600 * S
    assert listed["robot"].history_max_samples == 10
    assert listed["cup"].authority == "planner"
    # X_table_cup ← Δ · X_table_cup; X_world_table ← X_world_table · Δ.
    assert close(listed["cup"].transform, Transform(translation=(0.5, 0, 1)))
    assert close(listed["table"].transform, Transform(translation=(1, 0, 0)) @ turn)
    np.testing.assert_allclose(c.lookup("world", "cup").transform.translation, [1, 0.5, 1],
                               atol=1e-12)
    # A recursive delete inside a batch; the compare-and-set now fails on the old revision.
    with pytest.raises(errors.Aborted):
        c.put_frames(Batch(expected_revision=base).delete("junk", recursive=True))
    w2 = c.put_frames(Batch(expected_revision=w.revision).delete("junk", recursive=True))
    assert w2.revision == w.revision + 1
    assert "junk" not in {f.name for f in c.list_frames().frames}
    # A failing batch applies nothing.
    with pytest.raises(errors.NotFound):
        c.put_frames(Batch().put_static("new", "world", Transform()).delete("nope"))
    with pytest.raises(errors.NotFound):
        c.get_frame("new")


def test_batch_argument_checks():
    with pytest.raises(ValueError, match="kind"):
        Batch().upsert("a", kind="moving")
    with pytest.raises(ValueError, match="expressed_in"):
        Batch().move("a", Transform(), expressed_in="world")
    with pytest.raises(ValueError, match="both stamps and poses"):
        Batch().upsert("a", stamps=[1])
    with pytest.raises(ValueError, match="differ in length"):
        Batch().put_samples("a", "w", [1, 2], [Transform()])
    with pytest.raises(TypeError, match="Transform or a 4x4"):
        Batch().put_static("a", "w", "identity")
    with pytest.raises(TypeError, match="Batch"):
        frametree.Client("127.0.0.1:1").put_frames([("a", "w")])


def test_delete_returns_every_frame_deleted(c):
    c.put_static("world", "", Transform())
    c.put_static("a", "world", Transform())
    c.put_static("a/b", "a", Transform())
    c.put_static("c", "world", Transform())
    d = c.delete(["a", "c"], recursive=True)
    assert sorted(d.deleted) == ["a", "a/b", "c"]
    assert d.revision == c.stats().revision
    assert [f.name for f in c.list_frames().frames] == ["world"]
    c.put_static("e", "world", Transform())
    assert c.delete("e", expected_revision=c.stats().revision).deleted == ["e"]


# ------------------------------------------------------------------------------ reads

def test_list_frames_follows_every_page(c, monkeypatch):
    c.put_static("world", "", Transform())
    batch = Batch()
    for i in range(9):
        batch.put_static(f"f{i}", "world" if i < 3 else f"f{i % 3}", Transform())
    c.put_frames(batch)
    before = c.list_frames()
    calls = {m.method: m.calls for m in c.stats().methods}["ListFrames"]
    monkeypatch.setattr(frametree.client, "LIST_PAGE_SIZE", 3)
    paged = c.list_frames()
    assert {m.method: m.calls for m in c.stats().methods}["ListFrames"] == calls + 4
    assert [f.name for f in paged.frames] == [f.name for f in before.frames]
    assert len(paged.frames) == 10 and paged.revision == before.revision
    seen = set()
    for f in paged.frames:  # parents before children, across pages
        assert f.parent == "" or f.parent in seen
        seen.add(f.name)
    sub = c.list_frames("f1")
    assert {f.name for f in sub.frames} == {"f1", "f4", "f7"}
    old = c.list_frames(at_revision=1)
    assert [f.name for f in old.frames] == ["world"] and old.revision == 1


def test_lookup_modes(c):
    X_world_arm = Transform.from_rpy(0.3, 0.2, 0.1, translation=(1, 0, 0))
    X_arm_cam = [Transform(translation=(0, 0, 1)),
                 Transform.from_rpy(0, 0, 1.0, translation=(0, 2, 1))]
    c.put_static("world", "", Transform())
    c.put_static("arm", "world", X_world_arm)
    c.put_samples("cam", "arm", [T0, T0 + S], X_arm_cam, history_window=3600 * S)
    latest = c.lookup("world", "cam")
    assert close(latest.transform, X_world_arm @ X_arm_cam[1])
    assert latest.revision == c.stats().revision and latest.path == ()
    at = c.lookup("world", "cam", T0, include_path=True)
    assert close(at.transform, X_world_arm @ X_arm_cam[0])
    assert at.time_ns == T0 and at.path == ("cam", "arm", "world")
    inverse = c.lookup("cam", "world", T0)
    assert close(inverse.transform, (X_world_arm @ X_arm_cam[0]).inverse())
    common = c.lookup("world", "cam", "latest_common")
    assert common.time_ns == T0 + S
    # The two interpolations differ when rotation and translation both change.
    sclerp = c.lookup("arm", "cam", T0 + S // 2)
    slerp_lerp = c.lookup("arm", "cam", T0 + S // 2, interpolation="slerp_lerp")
    np.testing.assert_allclose(slerp_lerp.transform.translation, [0, 1, 1], atol=1e-12)
    assert not close(sclerp.transform, slerp_lerp.transform, atol=1e-6)
    np.testing.assert_allclose(sclerp.transform.rotation, slerp_lerp.transform.rotation,
                               atol=1e-12)
    with pytest.raises(ValueError, match="interpolation"):
        c.lookup("arm", "cam", interpolation="linear")
    with pytest.raises(ValueError, match="latest_common"):
        c.lookup("arm", "cam", "newest")
    # at_revision: after the arm moves, the revision before still answers with the old pose.
    rev = c.stats().revision
    c.put_static("arm", "world", Transform())
    assert close(c.lookup("world", "cam", at_revision=rev).transform, latest.transform)
    assert close(c.lookup("world", "cam").transform, X_arm_cam[1])


def test_time_travel_lookup(c):
    c.put_static("world", "", Transform())
    c.put_samples("robot", "world", [T0, T0 + S],
                  [Transform(translation=(0, 0, 0)), Transform(translation=(1, 0, 0))],
                  history_window=3600 * S)
    # Where the robot (at T0 + 1 s) sees the point it was at T0, through the fixed world.
    r = c.lookup("robot", "robot", T0 + S, fixed_frame="world", source_time=T0)
    np.testing.assert_allclose(r.transform.translation, [-1, 0, 0], atol=1e-12)
    assert r.source_time_ns == T0 and r.time_ns == T0 + S
    with pytest.raises(ValueError, match="fixed_frame and source_time"):
        c.lookup("robot", "robot", T0, fixed_frame="world")


def test_lookup_batch_answers_each_with_its_own_result(c):
    c.put_static("world", "", Transform())
    c.put_static("a", "world", Transform(translation=(1, 0, 0)))
    c.put_samples("d", "world", [T0], [Transform(translation=(0, 1, 0))])
    result = c.lookup_batch([
        ("world", "a"),
        ("a", "world", None),
        Query("world", "d", time=T0, include_path=True),
        ("world", "nope"),
        Query("world", "d", time=T0 - S),
    ])
    assert result.revision == c.stats().revision
    first, second, third, missing, early = result.results
    np.testing.assert_allclose(first.transform.translation, [1, 0, 0])
    np.testing.assert_allclose(second.transform.translation, [-1, 0, 0])
    assert third.path == ("d", "world") and third.time_ns == T0
    assert isinstance(missing, errors.NotFound)
    assert (missing.detail.frame, missing.detail.field) == ("nope", "lookups[3].source_frame")
    assert isinstance(early, errors.OutOfRange)
    assert early.detail.edge == "d" and early.detail.requested_time_ns == T0 - S
    with pytest.raises(TypeError, match="Query"):
        c.lookup_batch(["world"])


def test_compose_multiplies_inline_transforms_and_lookups(c):
    X_world_a = Transform.from_rpy(0, 0, 0.5, translation=(1, 2, 3))
    c.put_static("world", "", Transform())
    c.put_static("a", "world", X_world_a)
    X_ab = Transform.from_rpy(0.2, 0, 0, translation=(0, 0, 1))
    r = c.compose([Query("world", "a"), X_ab])
    assert close(r.transform, X_world_a @ X_ab) and r.revision == c.stats().revision
    inverted = c.compose([(X_ab, True), (Query("world", "a"), True)])
    assert close(inverted.transform, X_ab.inverse() @ X_world_a.inverse())
    assert close(c.compose([("a", "world"), ("world", "a")]).transform, Transform())


def test_apply_points_vectors_and_poses(c):
    X_world_a = Transform.from_rpy(0.1, 0.2, 0.3, translation=(1, 2, 3))
    c.put_static("world", "", Transform())
    c.put_static("a", "world", X_world_a)
    points = np.array([[0.0, 0, 0], [1, 2, 3]])
    vectors = np.array([[1.0, 0, 0]])
    X_a_c = Transform(translation=(0, 0, 5))
    r = c.apply(Query("world", "a"), points, vectors, poses=[X_a_c])
    np.testing.assert_allclose(r.points, X_world_a.apply(points), atol=1e-12)
    np.testing.assert_allclose(r.vectors, X_world_a.apply_vectors(vectors), atol=1e-12)
    assert len(r.poses) == 1 and close(r.poses[0], X_world_a @ X_a_c)
    assert close(r.transform, X_world_a) and r.revision == c.stats().revision
    # The inverse, as a term with invert=True, and an inline transform.
    back = c.apply((("world", "a"), True), r.points)
    np.testing.assert_allclose(back.points, points, atol=1e-12)
    inline = c.apply(X_world_a, points)
    np.testing.assert_allclose(inline.points, r.points, atol=1e-12)
    assert inline.vectors.shape == (0, 3) and inline.poses == []


def test_stats_and_health(c):
    before = c.stats()
    c.put_static("world", "", Transform())
    c.put_samples("d", "world", [T0, T0 + 1], [Transform(), Transform()])
    s = c.stats()
    assert s.revision == before.revision + 2
    assert s.frames == 2 and s.samples >= 2
    assert s.incarnation and s.start_time_ns > 0
    calls = {m.method: m for m in s.methods}
    assert calls["PutFrames"].calls == 2 and calls["PutFrames"].errors == 0
    assert c.health() == "SERVING"
    assert c.health("frametree.v1.FrameTree") == "SERVING"
    with pytest.raises(errors.NotFound):
        c.health("no.such.Service")


def test_a_call_timeout_overrides_the_default(c):
    c.put_static("world", "", Transform())
    assert c.get_frame("world", timeout=5).frame.name == "world"
    with pytest.raises(ValueError, match="timeout"):
        c.get_frame("world", timeout=0)
    # (A call that runs out of time: test_errors.py, test_deadline_exceeded_on_a_stopped_server.)
