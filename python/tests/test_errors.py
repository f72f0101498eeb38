"""frametree.errors: from_status (the Mirror's entry point), the class per code, and every error
the API documents raised through the Client from a real server, with its ErrorDetail."""

import os
import pickle
import signal
import threading
import time

import grpc
import numpy as np
import pytest

import frametree
from frametree import Batch, Transform, errors
from frametree.v1 import frametree_pb2 as pb

T0 = 1_000_000_000_000_000_000  # a stamp (ns) far from the server's clock


# ------------------------------------------------------------------------------ pure

def test_from_status_picks_the_class_and_parses_the_detail():
    detail = pb.ErrorDetail(code=11, message="m", frame="cam", edge="cam", field="time",
                            revision=7)
    detail.available_from.seconds, detail.available_until.seconds = 1, 2
    detail.requested_time.seconds, detail.requested_time.nanos = 3, 4
    e = errors.from_status(11, "lookup out of range", detail.SerializeToString())
    assert type(e) is errors.OutOfRange
    assert e.code == grpc.StatusCode.OUT_OF_RANGE
    assert e.message == "lookup out of range"
    assert e.detail == errors.ErrorDetail(
        code=grpc.StatusCode.OUT_OF_RANGE, message="m", frame="cam", edge="cam", field="time",
        available_from_ns=1_000_000_000, available_until_ns=2_000_000_000,
        requested_time_ns=3_000_000_004, revision=7)
    assert "OUT_OF_RANGE: lookup out of range" in str(e) and "edge='cam'" in str(e)


def test_every_code_has_its_class():
    names = {
        3: "InvalidArgument", 5: "NotFound", 6: "AlreadyExists", 9: "FailedPrecondition",
        11: "OutOfRange", 10: "Aborted", 14: "Unavailable", 4: "DeadlineExceeded",
        7: "PermissionDenied", 16: "Unauthenticated", 8: "ResourceExhausted", 1: "Cancelled",
        13: "Internal", 2: "Unknown", 12: "Unimplemented", 15: "DataLoss",
    }
    for code, name in names.items():
        e = errors.from_status(code, "x", None)
        assert type(e).__name__ == name and e.detail is None
        assert e.code.value[0] == code
        assert isinstance(e, frametree.FrametreeError)
        assert getattr(frametree, name) is type(e)
    assert isinstance(errors.from_status(3, "x", b""), ValueError)
    assert isinstance(errors.from_status(5, "x", None), LookupError)
    unknown = errors.from_status(99, "x", None)
    assert type(unknown) is errors.Unknown
    with pytest.raises(ValueError, match="OK"):
        errors.from_status(0, "x", None)
    with pytest.raises(Exception):
        errors.from_status(5, "x", b"\xff\xff\xff")


def test_errors_pickle_with_their_detail():
    detail = pb.ErrorDetail(code=5, message="gone", frame="f", field="name")
    e = errors.from_status(5, "gone", detail.SerializeToString())
    back = pickle.loads(pickle.dumps(e))
    assert type(back) is errors.NotFound
    assert back.detail == e.detail and back.message == "gone"


# ------------------------------------------------------------------------------ server

@pytest.fixture
def small(start_server):
    """world ── arm ── cam (dynamic, one sample at T0); moon, a second root. On a server that
    retains 2 revisions and takes batches of at most 3 operations."""
    s = start_server("--retained_revisions=2", "--max_batch=3")
    c = frametree.Client(s.address)
    c.put_static("world", "", Transform())
    c.put_static("arm", "world", Transform(translation=(1, 0, 0)))
    c.put_static("moon", "", Transform())
    c.put_sample("cam", "arm", Transform(), T0)
    yield c
    c.close()


def raises(cls, f):
    with pytest.raises(cls) as info:
        f()
    e = info.value
    assert type(e) is cls
    assert e.detail is not None, "the server's ErrorDetail was not parsed"
    assert e.detail.code == e.code == cls.CODE
    assert e.detail.message == e.message
    return e.detail


def test_invalid_argument(small):
    d = raises(errors.InvalidArgument, lambda: small.put_static("/bad", "", Transform()))
    assert (d.frame, d.field) == ("/bad", "operations[0].upsert.name")
    d = raises(errors.InvalidArgument,
               lambda: small.put_samples("cam", "arm", [T0], np.zeros((1, 8))))
    assert d.frame == "cam"
    assert d.field == "operations[0].upsert.samples[0].pose.dual_quaternion.real"
    d = raises(errors.InvalidArgument, lambda: small.put_frames(Batch()))
    assert d.field == "operations"
    twice = Batch().put_static("a", "world", Transform()).put_static("a", "world", Transform())
    d = raises(errors.InvalidArgument, lambda: small.put_frames(twice))
    assert (d.frame, d.field) == ("a", "operations[1].upsert.name")
    d = raises(errors.InvalidArgument,
               lambda: small.put_frames(Batch().upsert("b", parent="world")))
    assert (d.frame, d.field) == ("b", "operations[0].upsert.pose")
    d = raises(errors.InvalidArgument,
               lambda: small.lookup("world", "cam", fixed_frame="world", source_time=T0))
    assert d.field == "fixed_frame"


def test_not_found(small):
    cases = [
        (lambda: small.lookup("world", "nope"), "nope", "source_frame"),
        (lambda: small.lookup("nope", "world"), "nope", "target_frame"),
        (lambda: small.get_frame("nope"), "nope", "name"),
        (lambda: small.put_static("x", "nope", Transform()), "nope",
         "operations[0].upsert.parent"),
        (lambda: small.delete(["arm", "nope"], recursive=True), "nope", "names[1]"),
        (lambda: small.list_frames("nope"), "nope", "root"),
    ]
    for call, frame, field in cases:
        d = raises(errors.NotFound, call)
        assert (d.frame, d.field) == (frame, field)


def test_failed_precondition(small):
    d = raises(errors.FailedPrecondition, lambda: small.lookup("world", "moon"))
    assert (d.frame, d.field) == ("moon", "source_frame")
    assert "world" in d.message and "moon" in d.message
    d = raises(errors.FailedPrecondition,
               lambda: small.put_frames(Batch().upsert("world", parent="arm")))
    assert (d.frame, d.field) == ("world", "operations[0].upsert.parent")
    d = raises(errors.FailedPrecondition, lambda: small.delete("world"))
    assert (d.frame, d.field) == ("world", "names[0]")


def test_out_of_range_in_time_names_the_edge_and_its_range(small):
    d = raises(errors.OutOfRange, lambda: small.lookup("world", "cam", 5))
    assert (d.frame, d.edge, d.field) == ("cam", "cam", "time")
    assert d.available_from_ns == d.available_until_ns == T0
    assert d.requested_time_ns == 5
    assert d.revision == small.stats().revision


def test_out_of_range_revision_and_overflow(small):
    current = small.stats().revision
    d = raises(errors.OutOfRange, lambda: small.lookup("world", "arm", at_revision=1))
    assert d.field == "at_revision" and d.revision == current
    d = raises(errors.OutOfRange, lambda: small.list_frames(at_revision=1))
    assert d.field == "at_revision"
    d = raises(errors.OutOfRange, lambda: small.apply(Transform(translation=(1e308, 0, 0)),
                                                      np.array([[1e308, 0.0, 0.0]])))
    assert d.field == "points[0]"


def test_aborted_names_the_actual_revision(small):
    current = small.stats().revision
    d = raises(errors.Aborted,
               lambda: small.put_static("y", "world", Transform(), expected_revision=1))
    assert (d.field, d.revision) == ("expected_revision", current)
    d = raises(errors.Aborted, lambda: small.delete("arm", recursive=True, expected_revision=1))
    assert d.revision == current
    assert small.get_frame("arm").frame.name == "arm"  # nothing applied


def test_resource_exhausted(small, start_server):
    batch = Batch()
    for i in range(4):
        batch.put_static(f"a{i}", "world", Transform())
    d = raises(errors.ResourceExhausted, lambda: small.put_frames(batch))
    assert d.field == "operations"
    # Refused by gRPC before the server's code runs: no ErrorDetail.
    s = start_server("--max_message_mb=1")
    with frametree.Client(s.address) as c:
        with pytest.raises(errors.ResourceExhausted) as info:
            c.apply(Transform(), np.zeros((100_000, 3)))
        assert info.value.detail is None


def wait_stopped(pid, timeout=5.0):
    """Until the process `pid` is stopped (state T in /proc/PID/stat)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with open(f"/proc/{pid}/stat") as f:
            state = f.read().rsplit(")", 1)[1].split()[0]
        if state in ("T", "t"):
            return
        time.sleep(0.01)
    raise AssertionError(f"process {pid} did not stop")


def test_deadline_exceeded_on_a_stopped_server(start_server):
    s = start_server()
    with frametree.Client(s.address) as c:
        assert c.health() == "SERVING"  # connected
        os.kill(s.pid, signal.SIGSTOP)
        try:
            wait_stopped(s.pid)  # the signal is delivered asynchronously
            t = time.monotonic()
            with pytest.raises(errors.DeadlineExceeded):
                c.lookup("a", "b", timeout=0.3)
            assert 0.25 < time.monotonic() - t < 5
        finally:
            os.kill(s.pid, signal.SIGCONT)


def test_unavailable_reads_retry_until_the_server_is_back_writes_do_not(start_server):
    s = start_server()
    with frametree.Client(s.address) as c:
        c.put_static("world", "", Transform())
        s.stop()
        t = time.monotonic()
        with pytest.raises(errors.Unavailable) as info:
            c.put_static("world", "", Transform(), timeout=5)
        assert time.monotonic() - t < 0.5, "a write was retried"
        assert info.value.detail is None
        t = time.monotonic()
        with pytest.raises(errors.Unavailable):
            c.get_frame("world", timeout=0.5)
        assert time.monotonic() - t >= 0.1, "a read was not retried"
    # The server comes back while a read is retrying (here until the call's deadline, so that
    # a slow restart on a busy machine still falls inside it): the read succeeds. (A fresh
    # client: the channel's own reconnect backoff starts at 100 ms.)
    with frametree.Client(s.address, retry=frametree.RetryPolicy(max_attempts=0)) as c:
        restart = threading.Thread(target=lambda: (time.sleep(0.2), s.restart()))
        restart.start()
        try:
            assert c.list_frames(timeout=15).frames == []  # a memory store starts empty
        finally:
            restart.join()


def test_a_client_that_only_writes_finds_a_restarted_server(start_server):
    # Writes are not retried, but the channel must still reconnect once the server is back
    # (gRPC's channel stays failed after a refused connection until a call waits for it).
    s = start_server()
    with frametree.Client(s.address) as c:
        c.put_static("world", "", Transform())
        s.stop()
        with pytest.raises(errors.Unavailable):
            c.put_static("world", "", Transform())
        s.restart()
        deadline = time.monotonic() + 5
        while True:
            try:
                c.put_static("world", "", Transform())
                break
            except errors.Unavailable:
                assert time.monotonic() < deadline, "the client never reconnected"
                time.sleep(0.1)
