"""frametree.core: DualQuaternion's algebra, RigidTransform's factories, and the FrameTree
(commit of PutFrame / MoveFrame / DeleteFrame batches, snapshots, lookups in every mode, errors
as frametree.errors exceptions with their ErrorDetail)."""

import math
import sys
import time

import numpy as np
import pytest

from frametree import core, errors
from frametree.transform import Transform

RT = core.RigidTransform
S = 1_000_000_000


def hamilton(p, q):
    """The Hamilton product of (w, x, y, z) arrays, written out here as a reference."""
    w1, x1, y1, z1 = p
    w2, x2, y2, z2 = q
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


# ------------------------------------------------------------------ DualQuaternion


def test_dual_quaternion_product_and_conjugates():
    a = core.DualQuaternion((1.0, 2.0, -1.0, 0.5), (0.3, -0.2, 0.1, 4.0))
    b = core.DualQuaternion((0.5, -1.0, 2.0, 1.5), (1.0, 0.0, -3.0, 0.25))
    ab = a * b
    np.testing.assert_allclose(ab.real_wxyz, hamilton(a.real_wxyz, b.real_wxyz))
    np.testing.assert_allclose(ab.dual_wxyz, hamilton(a.real_wxyz, b.dual_wxyz) +
                               hamilton(a.dual_wxyz, b.real_wxyz))
    # (ab)† = b† a†, (ab)_ε = a_ε b_ε (does not reverse), (ab)_ε† = b_ε† a_ε†.
    np.testing.assert_allclose(ab.quaternion_conjugate().as_array(),
                               (b.quaternion_conjugate() * a.quaternion_conjugate()).as_array())
    np.testing.assert_allclose(ab.dual_conjugate().as_array(),
                               (a.dual_conjugate() * b.dual_conjugate()).as_array())
    np.testing.assert_allclose(ab.combined_conjugate().as_array(),
                               (b.combined_conjugate() * a.combined_conjugate()).as_array())
    n2 = a.squared_norm()
    assert n2[0] == pytest.approx(np.dot(a.real_wxyz, a.real_wxyz))
    assert n2[1] == pytest.approx(2 * np.dot(a.real_wxyz, a.dual_wxyz))
    inv = a.inverse()
    np.testing.assert_allclose((a * inv).as_array(), [1, 0, 0, 0, 0, 0, 0, 0], atol=1e-15)
    np.testing.assert_allclose((a + b - b).as_array(), a.as_array())
    np.testing.assert_allclose((2.0 * a).as_array(), 2 * a.as_array())
    with pytest.raises(ValueError):
        core.DualQuaternion((0, 0, 0, 0), (1, 0, 0, 0)).inverse()
    assert "DualQuaternion(" in repr(a)


def test_rigid_transform_point_action_is_the_combined_conjugate_sandwich():
    X = RT.from_rpy(0.3, -0.4, 1.1, (1.0, -2.0, 0.5))
    p = np.array([0.7, 0.1, -0.3])
    Q = X.as_dual_quaternion()
    V = core.DualQuaternion((1, 0, 0, 0), (0, *p))
    out = Q * V * Q.combined_conjugate()
    np.testing.assert_allclose(out.real_wxyz, [1, 0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(out.dual_wxyz[1:], X.apply_points(p), atol=1e-14)


def test_log_exp_power_and_interpolations():
    a = RT.from_rpy(0.1, 0.2, 0.3, (1.0, 0.0, 0.0))
    b = RT.from_rpy(-0.4, 0.5, 1.3, (0.0, 2.0, 1.0))
    w, v = a.log()
    assert RT.exp(w, v).is_approx(a, 1e-12, 1e-12)
    assert (a.power(0.5) * a.power(0.5)).is_approx(a, 1e-12, 1e-12)
    mid = RT.sclerp(a, b, 0.5)
    assert mid.is_approx(a * (a.inverse() * b).power(0.5), 1e-12, 1e-12)
    sl = RT.slerp_lerp(a, b, 0.5)
    np.testing.assert_allclose(sl.translation, (a.translation + b.translation) / 2, atol=1e-15)
    assert sl.rotation_angle_to(mid) < 1e-12  # the same rotation, another translation
    assert sl.translation_distance_to(mid) > 1e-3
    c = RT.from_dual_quaternion(-a.dual_quaternion()[:4], -a.dual_quaternion()[4:])
    assert c.canonicalized().exactly_equal(a.canonicalized())
    assert RT.from_stored_dual_quaternion(a.dual_quaternion()[:4],
                                          a.dual_quaternion()[4:]).exactly_equal(a)


# ------------------------------------------------------------------ FrameTree


def make_tree(clock_ns=None):
    clock = (lambda: clock_ns[0]) if clock_ns is not None else None
    tree = core.FrameTree(clock=clock) if clock else core.FrameTree()
    X_WB = Transform.from_rpy(0, 0, math.pi / 2, (1.0, 0.0, 0.0))
    samples = [(10 * S, Transform((1, 0, 0, 0), (0, 0, 0))),
               (20 * S, Transform.from_rpy(0, 0, 1.0, (2.0, 0.0, 0.0)))]
    ev = tree.commit([core.PutFrame("world"),
                      core.PutFrame("base", "world", "static", [X_WB]),
                      core.PutFrame("arm", "base", "dynamic", samples),
                      core.PutFrame("cam", "arm", "static", [Transform((1, 0, 0, 0), (0, 0, 1))]),
                      core.PutFrame("cart", "world", "dynamic",
                                    [(12 * S, Transform()), (15 * S, Transform((1, 0, 0, 0),
                                                                               (3, 0, 0)))]),
                      core.PutFrame("island")], authority="tester")
    return tree, ev, X_WB, samples


def test_commit_event_and_records():
    tree, ev, X_WB, _ = make_tree()
    assert ev.revision == 1 == tree.revision and ev.authority == "tester" and ev.source == "batch"
    assert [(c.frame, c.kind, c.parent) for c in ev.changes][:3] == [
        ("world", "created", ""), ("base", "created", "world"), ("arm", "created", "base")]
    snap = tree.snapshot()
    assert snap.revision == 1 and len(snap) == 6 and "arm" in snap and "nope" not in snap
    arm = snap.get_frame("arm")
    assert (arm.name, arm.parent, arm.kind, arm.depth, arm.child_count) == (
        "arm", "base", "dynamic", 2, 1)
    assert [s.stamp_ns for s in arm.samples] == [10 * S, 20 * S]
    assert arm.authority == "tester" and arm.modified_revision == 1
    assert [r.name for r in snap.list_frames()] == sorted(
        ["world", "base", "arm", "cam", "cart", "island"])
    assert [r.name for r in snap.list_frames("arm")] == ["arm", "cam"]
    base = snap.get_frame("base")
    assert Transform._wrap(base.samples[0].transform) == X_WB
    assert snap.newest_sample("arm").stamp_ns == 20 * S
    assert snap.newest_sample("nope") is None


def test_lookup_modes():
    tree, _, X_WB, samples = make_tree()
    snap = tree.snapshot()
    X_AC = Transform((1, 0, 0, 0), (0, 0, 1)).core
    # latest: the newest sample.
    r = snap.lookup("world", "cam")
    assert r.transform.is_approx(X_WB.core * samples[1][1].core * X_AC, 1e-15, 1e-15)
    assert r.time_ns == 20 * S and r.revision == 1 and r.path == ()
    # at a time: ScLERP between the bracketing samples by default, slerp+lerp on request.
    t = 14 * S
    tau = 0.4
    sc = snap.lookup("base", "arm", t)
    assert sc.transform.is_approx(RT.sclerp(samples[0][1].core, samples[1][1].core, tau),
                                  1e-12, 1e-12)
    sl = snap.lookup("base", "arm", t, interpolation="slerp_lerp")
    assert sl.transform.is_approx(RT.slerp_lerp(samples[0][1].core, samples[1][1].core, tau),
                                  1e-12, 1e-12)
    assert sc.time_ns == t
    # latest_common: the newest time both dynamic edges cover (cart ends at 15 s).
    lc = snap.lookup("cam", "cart", "latest_common", include_path=True)
    assert lc.time_ns == 15 * S
    assert lc.path == ("cart", "world", "base", "arm", "cam")
    assert snap.lookup("cam", "cart", core.LookupTime.latest_common()).time_ns == 15 * S
    # time travel: cam at 10 s, then cam at 20 s, through the fixed world.
    tt = snap.lookup_time_travel("cam", 10 * S, "cam", 20 * S, "world")
    expect = (X_WB.core * samples[0][1].core * X_AC).inverse() * (
        X_WB.core * samples[1][1].core * X_AC)
    assert tt.transform.is_approx(expect, 1e-12, 1e-12)
    assert (tt.time_ns, tt.source_time_ns) == (10 * S, 20 * S)
    assert tree.lookup("world", "cam").transform.exactly_equal(r.transform)
    assert snap.path_edges("cam", "cart") == ["cart", "cam", "arm", "base"]


def test_lookup_errors_carry_their_detail():
    tree, _, _, _ = make_tree()
    snap = tree.snapshot()
    with pytest.raises(errors.NotFound) as e:
        snap.lookup("world", "nope")
    assert (e.value.detail.frame, e.value.detail.field, e.value.detail.revision) == (
        "nope", "source_frame", 1)
    with pytest.raises(errors.FailedPrecondition):
        snap.lookup("world", "island")
    with pytest.raises(errors.OutOfRange) as e:
        snap.lookup("world", "cam", 25 * S)
    d = e.value.detail
    assert (d.edge, d.available_from_ns, d.available_until_ns, d.requested_time_ns, d.field) == (
        "arm", 10 * S, 20 * S, 25 * S, "time")
    with pytest.raises(ValueError, match="interpolation"):
        snap.lookup("world", "cam", interpolation="linear")
    with pytest.raises(ValueError, match="latest_common"):
        snap.lookup("world", "cam", "now")
    with pytest.raises(TypeError):
        snap.lookup("world", "cam", 1.5)
    with pytest.raises(errors.NotFound) as e:
        snap.get_frame("nope")
    assert e.value.detail.frame == "nope"
    with pytest.raises(errors.NotFound):
        snap.list_frames("nope")


def test_moves_deletes_and_snapshots_stay_as_they_were():
    tree, _, _, _ = make_tree()
    before = tree.snapshot()
    delta = Transform((1, 0, 0, 0), (0, 0, 5))
    ev = tree.commit([core.MoveFrame("cam", delta, "in_frame"),
                      core.MoveFrame("base", delta, "in_parent")])
    assert ev.revision == 2 and {c.kind for c in ev.changes} == {"updated"}
    now = tree.snapshot()
    np.testing.assert_allclose(Transform._wrap(now.get_frame("cam").samples[0].transform)
                               .translation, [0, 0, 6])
    np.testing.assert_allclose(Transform._wrap(now.get_frame("base").samples[0].transform)
                               .translation, [1, 0, 5])
    # The old snapshot is unchanged.
    np.testing.assert_allclose(Transform._wrap(before.get_frame("cam").samples[0].transform)
                               .translation, [0, 0, 1])
    assert tree.snapshot_at(1).revision == 1
    with pytest.raises(errors.FailedPrecondition):
        tree.commit([core.DeleteFrame("arm")])  # it has a child
    ev = tree.commit([core.DeleteFrame("arm", recursive=True)])
    assert {(c.frame, c.kind) for c in ev.changes} == {("arm", "deleted"), ("cam", "deleted")}
    assert "arm" not in tree.snapshot() and "arm" in before
    assert [e.revision for e in tree.changes_since(1)] == [2, 3]


def test_commit_errors_leave_the_tree_unchanged():
    tree, _, _, _ = make_tree()
    with pytest.raises(errors.NotFound) as e:
        tree.commit([core.PutFrame("x", "nope", "dynamic", [(1, Transform())])])
    assert e.value.detail.frame == "nope" and e.value.detail.field == "ops[0].parent"
    with pytest.raises(errors.Aborted) as e:
        tree.commit([core.PutFrame("y", "world", "static", [Transform()])], expected_revision=7)
    assert e.value.detail.field == "expected_revision" and e.value.detail.revision == 1
    with pytest.raises(errors.InvalidArgument):
        tree.commit([])
    with pytest.raises(errors.FailedPrecondition):
        tree.commit([core.PutFrame("base", "cam", "static")])  # a cycle
    with pytest.raises(TypeError):
        tree.commit(["not an op"])
    with pytest.raises(ValueError, match="kind"):
        core.PutFrame("z", "world", "kinematic")
    with pytest.raises(ValueError, match="side"):
        core.MoveFrame("cam", Transform(), "sideways")
    with pytest.raises(TypeError, match="poses"):
        core.PutFrame("z", "world", "static", [np.eye(4)])
    assert tree.revision == 1


def test_retention_clock_and_expiry():
    now = [100 * S]
    tree = core.FrameTree(retained_revisions=2, clock=lambda: now[0])
    tree.commit([core.PutFrame("w")])
    ev = tree.commit([core.PutFrame("d", "w", "dynamic", [Transform()], ttl_ns=5 * S)])
    assert ev.commit_time_ns == 100 * S
    assert tree.snapshot().get_frame("d").samples[0].stamp_ns == 100 * S  # unstamped: clock
    assert tree.snapshot().get_frame("d").ttl_ns == 5 * S
    tree.commit([core.PutFrame("s", "w", "static", [Transform()])])
    assert tree.retained_count == 2 and tree.oldest_retained_revision == 2
    with pytest.raises(errors.OutOfRange):
        tree.snapshot_at(1)
    assert tree.expire_stale(104 * S) is None
    ev = tree.expire_stale(105 * S)
    assert ev.source == "expiry" and [(c.frame, c.kind) for c in ev.changes] == [("d", "expired")]
    with pytest.raises(ValueError):
        core.FrameTree(retained_revisions=0)


def test_a_clock_that_raises_is_reported_and_the_system_clock_used(monkeypatch):
    seen = []
    monkeypatch.setattr(sys, "unraisablehook", lambda u: seen.append(u.exc_type))

    def clock():
        raise KeyError("no time")

    tree = core.FrameTree(clock=clock)
    before = time.time_ns()
    ev = tree.commit([core.PutFrame("w")])
    assert seen == [KeyError]
    assert before <= ev.commit_time_ns <= time.time_ns()
    with pytest.warns(RuntimeWarning, match="did not return an int"):
        ev = core.FrameTree(clock=lambda: "noon").commit([core.PutFrame("w")])
    assert ev.commit_time_ns >= before
