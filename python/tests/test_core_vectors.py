"""The conformance vectors (tests/data/vectors_public.json, timed_public.json) through
frametree.core, with the comparison and tolerances of the C++ runner (tests/conformance/):
a pose is right iff the rotation angle to the expected one is <= tol.rot_rad and the
translation error <= tol.trans_abs + tol.trans_rel * |t_expected|. The files store quaternions
as [x, y, z, w]; they are read with order="xyzw"."""

import json
import math
import os

import numpy as np
import pytest

from frametree import core, errors

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "tests", "data")


def load(name):
    with open(os.path.join(DATA, name), encoding="utf-8") as f:
        return json.load(f)["cases"]


VECTORS = load("vectors_public.json")
TIMED = load("timed_public.json")


def pose(p):
    return core.RigidTransform.from_quaternion(p["q"], p["t"], order="xyzw")


def pose_error(got, expected, tol):
    """None, or what is wrong (the C++ runner's ComparePose)."""
    q_exp = np.array(expected["q"], dtype=float)  # x, y, z, w
    t_exp = np.array(expected["t"], dtype=float)
    q_got = got.quaternion("xyzw")
    q_got = q_got / np.linalg.norm(q_got)
    s = -1.0 if np.dot(q_got, q_exp) < 0 else 1.0
    chord = np.linalg.norm(q_got - s * q_exp)
    angle = 2.0 * math.asin(min(1.0, chord / 2.0))
    t_err = np.linalg.norm(got.translation - t_exp)
    t_bound = tol["trans_abs"] + tol["trans_rel"] * np.linalg.norm(t_exp)
    if angle <= tol["rot_rad"] and t_err <= t_bound:
        return None
    return f"rotation error {angle:.3g} (tol {tol['rot_rad']:.3g}), translation error " \
           f"{t_err:.3g} (tol {t_bound:.3g})"


def point_error(got, expected, tol, scale):
    err = np.linalg.norm(np.asarray(got) - np.asarray(expected, dtype=float))
    bound = tol["trans_abs"] + tol["trans_rel"] * scale
    return None if err <= bound else f"point error {err:.3g} (tol {bound:.3g})"


def check(case):
    """None if the case passes through frametree.core, else what failed."""
    kind, tol, inp, exp = case["kind"], case.get("tol"), case["input"], case["expected"]
    if kind == "compose":
        a, b = pose(inp["a"]), pose(inp["b"])
        if (e := pose_error(a * b, exp["c"], tol)):
            return e
        t_bound = tol["trans_abs"] + tol["trans_rel"] * np.linalg.norm(a.translation)
        if not (a * a.inverse()).is_approx(core.RigidTransform.identity(), tol["rot_rad"],
                                           t_bound):
            return "a * inverse(a) is not the identity"
        return None
    if kind == "inverse":
        return pose_error(pose(inp["a"]).inverse(), exp["inv"], tol)
    if kind == "apply":
        # All the points in one call (the one C++ loop), compared point by point.
        got = pose(inp["a"]).apply_points(np.array(inp["points"], dtype=float))
        for i, (g, e) in enumerate(zip(got, exp["points"])):
            if (err := point_error(g, e, tol, tol.get("point_scale", 1.0))):
                return f"point {i}: {err}"
        return None if len(got) == len(exp["points"]) else "point count"
    if kind == "sclerp":
        a, b = pose(inp["a"]), pose(inp["b"])
        for tau, want in zip(inp["taus"], exp["poses"]):
            if (e := pose_error(core.RigidTransform.sclerp(a, b, tau), want, tol)):
                return f"tau {tau}: {e}"
        if not (core.RigidTransform.sclerp(a, b, 0).is_approx(a, tol["rot_rad"], tol["trans_abs"])
                and core.RigidTransform.sclerp(a, b, 1).is_approx(b, tol["rot_rad"],
                                                                  tol["trans_abs"])):
            return "sclerp at 0 or 1 is not a or b"
        if "relative_angle_rad" in exp:
            if not abs(a.rotation_angle_to(b) - exp["relative_angle_rad"]) <= tol["rot_rad"]:
                return "relative angle"
        return None
    if kind == "chain":
        P = core.RigidTransform.identity()
        checked = 0
        for k, p in enumerate(inp["poses"], start=1):
            P = P * pose(p)
            if str(k) in exp["prefix"]:
                checked += 1
                if (e := pose_error(P, exp["prefix"][str(k)], tol)):
                    return f"prefix {k}: {e}"
        return None if checked == len(exp["prefix"]) else "a prefix exceeds the chain"
    if kind in ("tree", "timed_tree"):
        return check_tree(case)
    return f"unknown kind {kind}"


def parents_first(frames):
    done, out, pending = set(), [], list(frames)
    while pending:
        nxt = [f for f in pending if not (f["parent"] is None or f["parent"] in done)]
        for f in pending:
            if f not in nxt:
                out.append(f)
                done.add(f["name"])
        assert len(nxt) < len(pending), "orphans or a cycle"
        pending = nxt
    return out


def build(frames):
    """One FrameTree with the case's frames in one batch, as the C++ runner does."""
    ops = []
    for f in parents_first(frames):
        parent = f["parent"] or ""
        if f.get("type") == "dynamic":
            ops.append(core.PutFrame(f["name"], parent, "dynamic",
                                     [(s["stamp_ns"], pose(s)) for s in f["samples"]],
                                     history_window_ns=(1 << 62), history_max_samples=1000))
        else:
            ops.append(core.PutFrame(f["name"], parent, "static", [pose(f)]))
    tree = core.FrameTree()
    tree.commit(ops, authority="frametree-vectors")
    return tree.snapshot()


def check_tree(case):
    snap = build(case["input"]["frames"])
    tol = case["tol"]
    for i, (q, want) in enumerate(zip(case["input"]["queries"], case["expected"]["results"])):
        target, source = q["target"], q["source"]
        if case["kind"] == "tree":
            r = snap.lookup(target, source)
            if (e := pose_error(r.transform, want["pose"], tol)):
                return f"query {i}: {e}"
            p = r.transform.apply_points(np.array(q["point"], dtype=float))
            if (e := point_error(p, want["point"], tol, np.linalg.norm(want["point"]))):
                return f"query {i} point: {e}"
            continue
        mode = q["mode"]
        time = {"at": q.get("time_ns"), "latest": None, "latest_common": "latest_common"}[mode]
        for method, key in (("sclerp", "pose"), ("slerp_lerp", "expected_slerp_lerp")):
            if "error" in want:
                try:
                    snap.lookup(target, source, time, interpolation=method)
                except errors.OutOfRange as e:
                    edges = want["edges"]
                    if e.detail.edge != edges[0]:
                        return f"query {i}: OUT_OF_RANGE names {e.detail.edge}, want {edges}"
                    if e.detail.requested_time_ns != want["time_used_ns"]:
                        return f"query {i}: OUT_OF_RANGE at {e.detail.requested_time_ns}"
                    continue
                return f"query {i} ({method}): expected {want['error']}, got a pose"
            r = snap.lookup(target, source, time, interpolation=method)
            if (e := pose_error(r.transform, want[key], tol)):
                return f"query {i} ({method}): {e}"
            if mode != "latest" and r.time_ns != want["time_used_ns"]:
                return f"query {i}: time used {r.time_ns}, want {want['time_used_ns']}"
    return None


def test_the_files_have_every_kind():
    kinds = {c["kind"] for c in VECTORS + TIMED}
    assert kinds == {"compose", "inverse", "apply", "sclerp", "chain", "tree", "timed_tree"}
    assert len(VECTORS) >= 300 and len(TIMED) >= 50


@pytest.mark.parametrize("case", VECTORS + TIMED, ids=lambda c: c["id"])
def test_vector(case):
    assert check(case) is None, check(case)


def corrupted(case, path, delta):
    c = json.loads(json.dumps(case))
    node = c
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = node[path[-1]] + delta
    return c


@pytest.mark.parametrize("kind,path", [
    ("compose", ("expected", "c", "t", 0)),
    ("inverse", ("expected", "inv", "q", 0)),
    ("apply", ("expected", "points", 0, 1)),
    ("sclerp", ("expected", "poses", 0, "t", 2)),
    ("tree", ("expected", "results", 0, "pose", "t", 1)),
])
def test_a_wrong_expectation_fails(kind, path):
    # The comparison can fail: an expected value moved by 1e-3 is reported.
    case = next(c for c in VECTORS if c["kind"] == kind)
    assert check(case) is None
    assert check(corrupted(case, path, 1e-3)) is not None


def test_a_wrong_timed_expectation_fails():
    case = next(c for c in TIMED if any("pose" in r for r in c["expected"]["results"]))
    i = next(i for i, r in enumerate(case["expected"]["results"]) if "pose" in r)
    assert check(corrupted(case, ("expected", "results", i, "pose", "t", 0), 1e-3)) is not None
