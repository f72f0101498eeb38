"""The conformance vectors (tests/data/vectors_public.json: `tree` cases, timed_public.json:
`timed_tree` cases) through frametree.Client: put_frames in, lookup_batch and apply out, with
each file's comparison rule, as tests/interop/vectors_via_api.py runs them through raw stubs.

Each case gets its own frame-name prefix ("c<N>/"); dynamic frames keep an hour of history
(the timed vectors span 14 s of stamps, the server's default window is 10 s). The other case
kinds test the core's math alone (test_core*.py runs them through frametree.core)."""

import json
import math
import os


import frametree
from frametree import Batch, Query, Transform, errors

HOUR_NS = 3600 * 1_000_000_000


def load(repo_dir, name, kind):
    with open(os.path.join(repo_dir, "tests", "data", name)) as f:
        cases = [c for c in json.load(f)["cases"] if c["kind"] == kind]
    assert cases, f"{name} holds no {kind} case"
    return cases


def transform(q_xyzw, t):
    # The vectors store quaternions as [x, y, z, w]; named here, never by position.
    return Transform.from_quaternion(q_xyzw, t, order="xyzw")


def put_case(client, prefix, frames):
    batch = Batch(authority="vectors")
    for f in frames:
        name = prefix + f["name"]
        parent = prefix + f["parent"] if f["parent"] is not None else ""
        if f.get("type") == "dynamic":
            batch.put_samples(name, parent, [s["stamp_ns"] for s in f["samples"]],
                              [transform(s["q"], s["t"]) for s in f["samples"]],
                              history_window=HOUR_NS)
        else:
            batch.put_static(name, parent, transform(f["q"], f["t"]))
    client.put_frames(batch, timeout=60)


def rotation_angle(got, q_xyzw):
    """The angle (rad) between the rotation of `got` and the expected quaternion [x, y, z, w]
    (the sign of the quaternion does not matter)."""
    w, x, y, z = (float(v) for v in got.rotation)
    g = (x, y, z, w)  # in the file's order, by name
    sign = 1.0 if sum(a * b for a, b in zip(g, q_xyzw)) >= 0 else -1.0
    # |q - q'| from the components (not from the dot product, which loses digits near 1).
    d = math.sqrt(sum((a - sign * b) ** 2 for a, b in zip(g, q_xyzw)))
    return 2 * math.asin(min(1.0, d / 2))


def pose_error(got, expected, tol):
    angle = rotation_angle(got, expected["q"])
    dist = math.dist(got.translation.tolist(), expected["t"])
    t_tol = tol["trans_abs"] + tol["trans_rel"] * math.hypot(*expected["t"])
    if angle > tol["rot_rad"] or dist > t_tol:
        return (f"rotation off by {angle:.3g} rad (tol {tol['rot_rad']:.3g}), translation by "
                f"{dist:.3g} m (tol {t_tol:.3g})")
    return None


def test_tree_vectors_through_the_client(server, repo_dir):
    failures = []
    with frametree.Client(server.address, timeout=60) as client:
        for index, case in enumerate(load(repo_dir, "vectors_public.json", "tree")):
            prefix = f"tree{index}/"
            put_case(client, prefix, case["input"]["frames"])
            queries = case["input"]["queries"]
            expected = case["expected"]["results"]
            assert len(queries) == len(expected) and queries, case["id"]
            batch = client.lookup_batch(
                [(prefix + q["target"], prefix + q["source"]) for q in queries])
            assert len(batch.results) == len(queries)
            for i, (q, result, want) in enumerate(zip(queries, batch.results, expected)):
                where = f"{case['id']} query {i}"
                if isinstance(result, errors.FrametreeError):
                    failures.append(f"{where}: {result}")
                    continue
                e = pose_error(result.transform, want["pose"], case["tol"])
                if e:
                    failures.append(f"{where}: {e}")
                applied = client.apply(Query(prefix + q["target"], prefix + q["source"]),
                                       [q["point"]])
                dist = math.dist(applied.points[0].tolist(), want["point"])
                t_tol = case["tol"]["trans_abs"] + case["tol"]["trans_rel"] * math.hypot(
                    *want["point"])
                if dist > t_tol:
                    failures.append(f"{where}: point off by {dist:.3g} m (tol {t_tol:.3g})")
    assert not failures, "\n".join(failures[:20])


def test_timed_vectors_through_the_client(server, repo_dir):
    failures = []
    checked = 0
    with frametree.Client(server.address, timeout=60) as client:
        for index, case in enumerate(load(repo_dir, "timed_public.json", "timed_tree")):
            prefix = f"timed{index}/"
            put_case(client, prefix, case["input"]["frames"])
            queries = case["input"]["queries"]
            expected = case["expected"]["results"]
            assert len(queries) == len(expected) and queries, case["id"]
            for method, key in (("sclerp", "pose"), ("slerp_lerp", "expected_slerp_lerp")):
                batch = client.lookup_batch([
                    Query(prefix + q["target"], prefix + q["source"],
                          time={"at": q.get("time_ns"), "latest": None,
                                "latest_common": "latest_common"}[q["mode"]],
                          interpolation=method)
                    for q in queries])
                assert len(batch.results) == len(queries)
                for i, (q, result, want) in enumerate(zip(queries, batch.results, expected)):
                    where = f"{case['id']} query {i} ({q['mode']}, {method})"
                    checked += 1
                    if "error" in want:
                        if not isinstance(result, errors.OutOfRange):
                            failures.append(f"{where}: expected OutOfRange, got {result!r}")
                            continue
                        edges = [prefix + e for e in want["edges"]]
                        if result.detail.edge not in edges:
                            failures.append(f"{where}: edge {result.detail.edge!r} not in "
                                            f"{edges}")
                        if (q["mode"] == "latest_common"
                                and result.detail.requested_time_ns != want["time_used_ns"]):
                            failures.append(f"{where}: requested time "
                                            f"{result.detail.requested_time_ns}, expected "
                                            f"{want['time_used_ns']}")
                        continue
                    if isinstance(result, errors.FrametreeError):
                        failures.append(f"{where}: {result}")
                        continue
                    e = pose_error(result.transform, want[key], case["tol"])
                    if e:
                        failures.append(f"{where}: {e}")
                    if q["mode"] == "latest_common" and result.time_ns != want["time_used_ns"]:
                        failures.append(f"{where}: time used {result.time_ns}, expected "
                                        f"{want['time_used_ns']}")
    assert checked > 0
    assert not failures, "\n".join(failures[:20])


def test_a_wrong_expectation_fails_the_comparison():
    # The comparison can fail: a pose 1 mm and 1 mrad off is outside the vectors' tolerance.
    tol = {"rot_rad": 1e-9, "trans_abs": 1e-9, "trans_rel": 1e-12}
    exact = {"q": [0.0, 0.0, 0.0, 1.0], "t": [1.0, 2.0, 3.0]}
    assert pose_error(Transform(translation=(1, 2, 3)), exact, tol) is None
    assert pose_error(Transform(translation=(1, 2, 3.001)), exact, tol) is not None
    assert pose_error(Transform.from_rpy(0.001, 0, 0, translation=(1, 2, 3)), exact,
                      tol) is not None
    # q and -q are the same rotation.
    assert pose_error(Transform(translation=(1, 2, 3)),
                      {"q": [0.0, 0.0, 0.0, -1.0], "t": [1.0, 2.0, 3.0]}, tol) is None
