"""frametree.Mirror against the real server: every read method answers what the Client reads
from the server (the same values, result types and exceptions), read-your-write with
wait_for_revision, the staleness bound, the status fields, subtrees, tokens."""

import dataclasses
import hashlib
import math
import os
import shutil
import subprocess
import sys
import threading
import time
import types

import numpy as np
import pytest

import frametree
from frametree import errors
from frametree.results import (ApplyResult, FrameAt, FrameList, LookupBatchResult, LookupResult,
                               Query, TransformResult)
from frametree.transform import Transform

T0 = 1_700_000_000_000_000_000  # a stamp base, ns
MS = 1_000_000


@pytest.fixture(scope="module")
def tree(client):
    """world ─ base ─ arm (dynamic, 5 samples) ─ camera; world ─ table; world ─ cart (dynamic);
    a second root 'island'."""
    client.put_static("world", "", Transform())
    client.put_static("base", "world", Transform.from_rpy(0.0, 0.0, 0.5, (1.0, 0.0, 0.0)))
    stamps = [T0 + i * 100 * MS for i in range(5)]
    poses = [Transform.from_rpy(0.1 * i, -0.05 * i, 0.3 * i, (0.1 * i, 0.2, 0.5 + 0.01 * i))
             for i in range(5)]
    client.put_samples("arm", "base", stamps, poses)
    client.put_static("camera", "arm", Transform.from_rpy(math.pi, 0.0, 0.1, (0.0, 0.05, 0.1)))
    client.put_static("table", "world", Transform((1, 0, 0, 0), (2.0, 0.0, 0.0)))
    client.put_samples("cart", "world", [T0 + 50 * MS, T0 + 250 * MS],
                       [Transform((1, 0, 0, 0), (0, 0, 0)), Transform((1, 0, 0, 0), (1, 0, 0))])
    w = client.put_static("island", "", Transform())
    return w.revision


@pytest.fixture(scope="module")
def mirror(client, tree):
    with frametree.Mirror(client) as m:
        m.wait_until_synced(10.0)
        m.wait_for_revision(tree, 10.0)
        yield m


def same_error(call_a, call_b, same_message=True, same_revision=True):
    """Both calls raise; the same class, message and detail (`same_message` False: the same
    class and detail field only; `same_revision` False: the detail's revision may differ)."""
    with pytest.raises(errors.FrametreeError) as a:
        call_a()
    with pytest.raises(errors.FrametreeError) as b:
        call_b()
    assert type(a.value) is type(b.value)
    assert a.value.code == b.value.code
    if same_message:
        assert str(a.value) == str(b.value)
        if same_revision:
            assert a.value.detail == b.value.detail
        else:
            assert dataclasses.replace(a.value.detail, revision=0) == dataclasses.replace(
                b.value.detail, revision=0)
    else:
        assert a.value.detail.field == b.value.detail.field
    return a.value


LOOKUPS = [
    dict(target="world", source="camera"),
    dict(target="camera", source="table", include_path=True),
    dict(target="world", source="camera", time=T0 + 150 * MS),
    dict(target="world", source="camera", time=T0 + 150 * MS, interpolation="slerp_lerp"),
    dict(target="camera", source="cart", time="latest_common"),
    dict(target="world", source="arm", time=T0 + 123 * MS, include_path=True),
    dict(target="camera", source="camera", time=T0 + 100 * MS, fixed_frame="world",
         source_time=T0 + 300 * MS),
    dict(target="arm", source="base", time=np.datetime64(T0 + 210 * MS, "ns")),
]


@pytest.mark.parametrize("kwargs", LOOKUPS, ids=lambda k: ",".join(f"{a}" for a in k.values()))
def test_lookup_equals_client(mirror, client, kwargs):
    got = mirror.lookup(**kwargs)
    want = client.lookup(**kwargs)
    assert isinstance(got, LookupResult) and isinstance(got.transform, Transform)
    assert got == want  # every field, the transform bit for bit


def test_lookup_at_an_old_revision_equals_client(mirror, client):
    before = mirror.revision
    w = client.put_samples("arm", None, [T0 + 450 * MS], [Transform((1, 0, 0, 0), (9, 9, 9))])
    mirror.wait_for_revision(w.revision, 5.0)
    got = mirror.lookup("world", "camera", at_revision=before)
    assert got == client.lookup("world", "camera", at_revision=before)
    assert got.revision == before
    assert mirror.lookup("world", "camera") == client.lookup("world", "camera")
    assert mirror.list_frames(at_revision=before) == client.list_frames(at_revision=before)
    # Revisions before the mirror's first copy are not in it (the server has them).
    with pytest.raises(errors.OutOfRange, match="older than the mirror keeps"):
        mirror.lookup("world", "camera", at_revision=1)


@pytest.mark.parametrize("kwargs", [
    dict(target="world", source="nope"),
    dict(target="nope", source="world"),
    dict(target="world", source="island"),                        # different trees
    dict(target="world", source="arm", time=T0 - 1),               # before the first sample
    dict(target="world", source="arm", time=T0 + 10_000 * MS),     # after the last
], ids=["unknown source", "unknown target", "two trees", "too early", "too late"])
def test_lookup_errors_equal_client(mirror, client, kwargs):
    e = same_error(lambda: mirror.lookup(**kwargs), lambda: client.lookup(**kwargs))
    assert e.detail is not None


def test_future_revision_is_out_of_range_as_on_the_server(mirror, client):
    # The mirror says it does not have the revision yet (and that wait_for_revision waits for
    # it); the server says it is not committed: the same class and field.
    e = same_error(lambda: mirror.lookup("world", "arm", at_revision=10_000),
                   lambda: client.lookup("world", "arm", at_revision=10_000), same_message=False)
    assert isinstance(e, errors.OutOfRange)


def test_out_of_range_detail_names_the_edge(mirror):
    with pytest.raises(errors.OutOfRange) as e:
        mirror.lookup("world", "camera", T0 + 1_000 * MS)
    d = e.value.detail
    arm = mirror.get_frame("arm").frame
    assert d.edge == "arm" and d.frame == "arm"
    assert (d.available_from_ns, d.available_until_ns) == (arm.oldest_stamp_ns,
                                                           arm.newest_stamp_ns)
    assert d.available_from_ns == T0
    assert d.requested_time_ns == T0 + 1_000 * MS


def test_bad_arguments_raise_like_the_client(mirror, client):
    for call in (mirror.lookup, client.lookup):
        with pytest.raises(ValueError, match="interpolation"):
            call("world", "camera", interpolation="cubic")
        with pytest.raises(ValueError):
            call("world", "camera", time="yesterday")
        with pytest.raises(ValueError, match="fixed_frame"):
            call("world", "camera", T0, fixed_frame="world")
        with pytest.raises(TypeError):
            call("world", "camera", 1.5)  # float seconds are refused


def test_lookup_batch_equals_client(mirror, client):
    queries = [("world", "camera"), ("world", "camera", T0 + 50 * MS), ("world", "nope"),
               Query("camera", "table", time="latest_common", include_path=True),
               Query("world", "arm", time=T0 + 5_000 * MS),
               Query("camera", "camera", time=T0, fixed_frame="world", source_time=T0 + 40 * MS)]
    got = mirror.lookup_batch(queries)
    want = client.lookup_batch(queries)
    assert isinstance(got, LookupBatchResult)
    assert got.revision == want.revision and len(got.results) == len(queries)
    for g, w in zip(got.results, want.results):
        if isinstance(w, Exception):
            assert type(g) is type(w) and str(g) == str(w) and g.detail == w.detail
        else:
            assert g == w
    assert isinstance(got.results[2], errors.NotFound)
    assert isinstance(got.results[4], errors.OutOfRange)


def test_compose_equals_client(mirror, client):
    lookups = [("world", "arm"), Query("arm", "camera", time=T0 + 10 * MS),
               (("table", "world"), True)]
    got = mirror.compose(lookups)
    assert isinstance(got, TransformResult)
    assert got == client.compose(lookups)
    # Inline transforms: the Python Client sends their dual quaternion, which the server
    # re-normalises; the C++ Mirror takes them as the C++ Client sends them (rotation and
    # translation). The two agree to round-off, not bit for bit.
    X = Transform.from_rpy(0.2, 0.1, -0.3, (0.5, 0.5, 0.5))
    terms = lookups + [(X, True), X.as_matrix()]
    got = mirror.compose(terms)
    want = client.compose(terms)
    assert got.revision == want.revision
    assert got.transform.isclose(want.transform, 1e-14)
    same_error(lambda: mirror.compose([("world", "nope"), X]),
               lambda: client.compose([("world", "nope"), X]))


def test_apply_equals_client(mirror, client):
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(500, 3))
    vecs = rng.normal(size=(7, 3)).astype(np.float32)
    poses = [Transform.from_rpy(0.1, 0.2, 0.3, (1, 2, 3)), Transform()]
    got = mirror.apply(("world", "camera"), pts, vecs, poses)
    want = client.apply(("world", "camera"), pts, vecs, poses)
    assert isinstance(got, ApplyResult)
    assert got.transform == want.transform and got.revision == want.revision
    np.testing.assert_array_equal(got.points, want.points)
    np.testing.assert_array_equal(got.vectors, want.vectors)
    assert len(got.poses) == len(want.poses)
    for g, w in zip(got.poses, want.poses):  # inline poses: see test_compose_equals_client
        assert g.isclose(w, 1e-14)
    assert got.points.shape == (500, 3) and got.points.dtype == np.float64
    # Fortran order, a single point, no points at all.
    f = mirror.apply(("world", "camera"), np.asfortranarray(pts))
    np.testing.assert_array_equal(f.points, want.points)
    one = mirror.apply(("world", "camera"), pts[0])
    assert one.points.shape == (3,)
    np.testing.assert_array_equal(one.points, want.points[0])
    none = mirror.apply(Transform())
    assert none.points.shape == (0, 3) == client.apply(Transform()).points.shape
    with pytest.raises(ValueError, match=r"points.*\(4, 2\)"):
        mirror.apply(Transform(), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="vectors"):
        mirror.apply(Transform(), None, np.zeros((3, 3, 3)))


def test_list_frames_and_get_frame_equal_client(mirror, client, tree):
    got = mirror.list_frames()
    assert isinstance(got, FrameList)
    assert got == client.list_frames()
    assert [f.name for f in got.frames][:1] in (["island"], ["world"])
    assert mirror.list_frames("arm") == client.list_frames("arm")
    for name in ("arm", "camera", "world", "cart"):
        g = mirror.get_frame(name)
        assert isinstance(g, FrameAt)
        assert g == client.get_frame(name)
    # The server's GetFrame and ListFrames leave the detail's revision unset; the mirror
    # reports the revision it read.
    same_error(lambda: mirror.get_frame("nope"), lambda: client.get_frame("nope"),
               same_revision=False)
    same_error(lambda: mirror.list_frames("nope"), lambda: client.list_frames("nope"),
               same_revision=False)


def test_wait_for_revision_reads_a_write(mirror, client):
    w = client.put_static("tool", "camera", Transform((1, 0, 0, 0), (0, 0, 0.25)))
    mirror.wait_for_revision(w.revision, 5.0)
    assert mirror.revision >= w.revision
    r = mirror.lookup("camera", "tool")
    assert r.revision >= w.revision
    np.testing.assert_allclose(r.transform.translation, [0, 0, 0.25])
    with pytest.raises(errors.DeadlineExceeded):
        mirror.wait_for_revision(w.revision + 1000, 0.2)


def test_waits_release_the_gil(mirror):
    counter = [0]
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            counter[0] += 1

    t = threading.Thread(target=spin)
    t.start()
    try:
        with pytest.raises(errors.DeadlineExceeded):
            mirror.wait_for_revision(mirror.revision + 1000, 0.3)
        during = counter[0]
    finally:
        stop.set()
        t.join()
    # The other thread ran meanwhile (with the GIL held by the wait it could not have).
    assert during > 1000


def test_status_fields(mirror, client):
    s = mirror.status()
    assert isinstance(s, frametree.mirror.MirrorStatus)
    assert s.state == "live"
    assert s.revision == mirror.revision == client.list_frames().revision
    assert s.server_revision >= s.revision and s.behind == s.server_revision - s.revision
    assert s.frames == len(client.list_frames().frames)
    assert s.incarnation and s.first_sync > 0 and s.approximate_bytes > 0
    assert s.age < 5.0 and s.last_error is None and s.resyncs == 0 and s.reconnects == 0
    assert s.largest_message_bytes > 0


def test_subtree_mirror(client, tree):
    with frametree.Mirror(client, root="arm") as m:
        m.wait_until_synced(10.0)
        names = [f.name for f in m.list_frames().frames]
        assert set(names) == {"arm", "camera"} | ({"tool"} if "tool" in names else set())
        assert m.lookup("arm", "camera") == client.lookup("arm", "camera")
        with pytest.raises(errors.NotFound) as e:
            m.lookup("world", "camera")
        assert "subtree of 'arm'" in str(e.value)
        assert e.value.detail.frame == "world"


def test_a_subtree_that_does_not_exist_yet_fills_when_created(client, tree):
    with frametree.Mirror(client, root="later") as m:
        m.wait_until_synced(10.0)
        assert m.list_frames().frames == []
        w = client.put_static("later", "world", Transform())
        client.put_static("later_child", "later", Transform((1, 0, 0, 0), (0, 1, 0)))
        m.wait_for_revision(w.revision + 1, 5.0)
        assert m.lookup("later", "later_child") == client.lookup("later", "later_child")


def test_max_history_keeps_the_newest_samples(client, tree):
    # cart has samples at T0 + 50 ms and T0 + 250 ms; the mirror keeps the newest only.
    with frametree.Mirror(client, max_history=1) as m:
        m.wait_until_synced(10.0)
        assert m.get_frame("cart").frame.sample_count == 1
        assert client.get_frame("cart").frame.sample_count == 2
        assert m.lookup("world", "cart", T0 + 250 * MS) == client.lookup("world", "cart",
                                                                          T0 + 250 * MS)
        with pytest.raises(errors.OutOfRange, match="max_history"):
            m.lookup("world", "cart", T0 + 150 * MS)
        client.lookup("world", "cart", T0 + 150 * MS)  # the server has it


def test_closed_mirror_and_options(client, tree):
    m = frametree.Mirror(client, retained_revisions=2)
    m.wait_until_synced(10.0)
    with pytest.raises(errors.OutOfRange):
        m.lookup("world", "camera", at_revision=1)
    m.close()
    m.close()
    with pytest.raises(ValueError, match="closed"):
        m.lookup("world", "camera")
    with pytest.raises(ValueError):
        frametree.Mirror(client, retained_revisions=0)
    with pytest.raises(TypeError):
        frametree.Mirror(client, keepalive="1s")


def test_unreachable_server_times_out():
    c = frametree.Client("127.0.0.1:1", timeout=1.0)
    with frametree.Mirror(c, initial_backoff=0.05, max_backoff=0.1) as m:
        with pytest.raises(errors.DeadlineExceeded):
            m.wait_until_synced(0.5)
        with pytest.raises(errors.Unavailable):
            m.lookup("a", "b")
        assert m.status().state in ("connecting", "disconnected")


def test_staleness_bound_and_reconnect(start_server):
    s = start_server()
    c = frametree.Client(s.address)
    w = c.put_static("world", "", Transform())
    c.put_static("robot", "world", Transform((1, 0, 0, 0), (1, 2, 3)))
    with frametree.Mirror(c, staleness_bound=0.6, keepalive=0.1, initial_backoff=0.05,
                          max_backoff=0.2) as m:
        m.wait_until_synced(10.0)
        assert m.lookup("world", "robot").revision == w.revision + 1
        s.stop()
        time.sleep(1.2)
        with pytest.raises(errors.Unavailable) as e:
            m.lookup("world", "robot")
        assert e.value.code.name == "UNAVAILABLE"
        assert m.status().state == "disconnected"
        # The server's store was in memory: it comes back empty, the mirror starts afresh.
        s.restart()
        c2 = frametree.Client(s.address)
        w2 = c2.put_static("world", "", Transform())
        deadline = time.monotonic() + 10.0
        while True:
            try:
                m.wait_for_revision(w2.revision, 0.2)
                if m.status().state == "live" and m.list_frames().revision == w2.revision:
                    break
            except errors.FrametreeError:
                pass
            assert time.monotonic() < deadline, m.status()
        st = m.status()
        assert st.reconnects >= 1
        assert [f.name for f in m.list_frames().frames] == ["world"]


def test_token_is_taken_from_the_client(start_server, tmp_path):
    token = "mirror-test-token"
    auth = tmp_path / "auth.txt"
    auth.write_text(f"sha256:{hashlib.sha256(token.encode()).hexdigest()} tester admin\n")
    s = start_server(f"--auth_file={auth}")
    good = frametree.Client(s.address, token=token)
    good.put_static("world", "", Transform())
    with frametree.Mirror(good) as m:
        m.wait_until_synced(10.0)
        assert m.lookup("world", "world").revision >= 1
    bad = frametree.Client(s.address, token="wrong", timeout=2.0)
    with frametree.Mirror(bad, initial_backoff=0.05, max_backoff=0.1) as m:
        with pytest.raises(errors.DeadlineExceeded):
            m.wait_until_synced(1.0)
        assert isinstance(m.status().last_error, errors.Unauthenticated)


def test_snapshot_is_a_core_snapshot(mirror):
    snap = mirror.snapshot()
    assert isinstance(snap, frametree.core.Snapshot)
    r = snap.lookup("world", "camera")
    assert Transform._wrap(r.transform).isclose(mirror.lookup("world", "camera").transform,
                                                1e-12)


def test_close_while_another_thread_waits(client, tree):
    m = frametree.Mirror(client)
    m.wait_until_synced(10.0)
    caught = []

    def wait():
        try:
            m.wait_for_revision(m.revision + 1000, 2.0)
        except Exception as e:  # the wait ends with its deadline, on the mirror it held
            caught.append(e)

    t = threading.Thread(target=wait)
    t.start()
    time.sleep(0.2)
    m.close()  # while the other thread waits without the GIL
    with pytest.raises(ValueError, match="closed"):
        m.lookup("world", "camera")
    t.join(10.0)
    assert not t.is_alive()
    assert len(caught) == 1 and isinstance(caught[0], errors.DeadlineExceeded)


def test_a_mirror_left_open_at_exit_does_not_hang(server, tree, build_dir):
    program = ("import frametree\n"
               f"m = frametree.Mirror(frametree.Client({server.address!r}))\n"
               "m.wait_until_synced(10.0)\n"
               "print(m.lookup('world', 'camera').revision > 0)\n")
    env = dict(os.environ, PYTHONPATH=os.path.join(build_dir, "python"))
    r = subprocess.run([sys.executable, "-c", program], env=env, capture_output=True, text=True,
                       timeout=30)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "True"


def test_tls_settings_are_taken_from_the_client(start_server, tmp_path):
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed (scripts/install-deps.sh test installs it)")
    # A self-signed certificate for localhost and 127.0.0.1, made here.
    subprocess.run(["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt",
                    "ec_paramgen_curve:prime256v1", "-nodes", "-days", "1", "-subj",
                    "/CN=localhost", "-addext", "subjectAltName=DNS:localhost,IP:127.0.0.1",
                    "-keyout", str(tmp_path / "tls.key"), "-out", str(tmp_path / "tls.pem")],
                   check=True, capture_output=True, timeout=60)
    s = start_server(f"--tls_cert={tmp_path / 'tls.pem'}", f"--tls_key={tmp_path / 'tls.key'}")
    tls = frametree.Tls(ca=str(tmp_path / "tls.pem"), server_name="localhost")
    client = frametree.Client(s.address, tls=tls)
    w = client.put_static("world", "", Transform((1, 0, 0, 0), (0, 0, 1)))
    with frametree.Mirror(client) as m:
        m.wait_for_revision(w.revision, 10.0)
        assert m.lookup("world", "world") == client.lookup("world", "world")
    # Plaintext to a TLS server never syncs; a CA file that does not exist is refused at once.
    plain = frametree.Client(s.address, timeout=2.0)
    with frametree.Mirror(plain, initial_backoff=0.05, max_backoff=0.1) as m:
        with pytest.raises(errors.DeadlineExceeded):
            m.wait_until_synced(0.5)
    # (The Mirror reads only address, tls, token and timeout of the client it is given.)
    bad = types.SimpleNamespace(address=s.address, tls=frametree.Tls(
        ca=str(tmp_path / "missing.pem")), token=None, timeout=2.0)
    with pytest.raises(errors.NotFound, match="missing.pem"):
        frametree.Mirror(bad)


def test_staleness_bound_on_a_frozen_server(start_server):
    # The stream stays open but nothing arrives, not even keepalives: past the bound, reads
    # fail Unavailable; once the server runs again they answer.
    s = start_server()
    c = frametree.Client(s.address)
    w = c.put_static("world", "", Transform())
    with frametree.Mirror(c, staleness_bound=0.5, keepalive=0.1) as m:
        m.wait_for_revision(w.revision, 10.0)
        assert m.lookup("world", "world").revision == w.revision
        s.pause()
        try:
            time.sleep(1.0)
            with pytest.raises(errors.Unavailable, match="stale|current|confirmed"):
                m.lookup("world", "world")
            assert m.status().age > 0.5
        finally:
            s.resume()
        deadline = time.monotonic() + 10.0
        while True:
            try:
                assert m.lookup("world", "world").revision == w.revision
                break
            except errors.Unavailable:
                assert time.monotonic() < deadline
                time.sleep(0.05)
