"""Conversions between frametree.v1 messages and the package's Python types (Transform,
results, times), and the packed ``repeated double`` fast path of Apply."""

from __future__ import annotations

from typing import Any, Iterable, List, Optional, Tuple, Union

import numpy as np

from . import core as _core
from . import errors
from ._proto import pb
from .results import FrameInfo, LookupResult, Query, Sample
from .times import TimeLike, to_ns
from .transform import Transform

_NS = 1_000_000_000
_from_dual_quaternion = _core.RigidTransform.from_dual_quaternion
_wrap = Transform._wrap
_Timestamp = pb.google_dot_protobuf_dot_timestamp__pb2.Timestamp
_Duration = pb.google_dot_protobuf_dot_duration__pb2.Duration

INTERPOLATIONS = {"sclerp": pb.INTERPOLATION_SCLERP, "slerp_lerp": pb.INTERPOLATION_SLERP_LERP}
KINDS = {pb.FRAME_KIND_STATIC: "static", pb.FRAME_KIND_DYNAMIC: "dynamic"}
CHANGE_KINDS = {
    pb.FrameChange.KIND_CREATED: "created",
    pb.FrameChange.KIND_UPDATED: "updated",
    pb.FrameChange.KIND_REPARENTED: "reparented",
    pb.FrameChange.KIND_DELETED: "deleted",
    pb.FrameChange.KIND_EXPIRED: "expired",
    pb.FrameChange.KIND_RETYPED: "retyped",
}


# ------------------------------------------------------------------------------ times

def timestamp(ns: int) -> Any:
    """int64 ns -> google.protobuf.Timestamp (seconds floored, 0 <= nanos < 1e9)."""
    seconds, nanos = divmod(ns, _NS)
    return _Timestamp(seconds=seconds, nanos=nanos)


def timestamp_ns(t: Any) -> int:
    return t.seconds * _NS + t.nanos


def duration(ns: int) -> Any:
    """int64 ns -> google.protobuf.Duration (seconds and nanos of the same sign)."""
    seconds = -((-ns) // _NS) if ns < 0 else ns // _NS  # (integers only: exact at any size)
    return _Duration(seconds=seconds, nanos=ns - seconds * _NS)


def duration_ns(d: Any) -> int:
    return d.seconds * _NS + d.nanos


# ------------------------------------------------------------------------------ transforms

def transform_from_proto(t: Any) -> Transform:
    """A wire Transform -> Transform: its dual quaternion (the exact form of the two),
    checked and normalised as the C++ client does (wire::FromProto), so that the Client, the
    C++ client and a Mirror read the same bits."""
    q = t.dual_quaternion
    r = q.real
    d = q.dual
    try:
        rt = _from_dual_quaternion((r.w, r.x, r.y, r.z), (d.w, d.x, d.y, d.z))
    except (ValueError, RuntimeError) as e:
        raise errors.Internal(f"the server sent a transform that is not rigid: {e}") from None
    return _wrap(rt)


def as_transform(x: Any, what: str) -> Transform:
    """A Transform, or a 4x4 homogeneous matrix (array-like) made into one."""
    if isinstance(x, Transform):
        return x
    if isinstance(x, (np.ndarray, list, tuple)):
        m = np.asarray(x, dtype=np.float64)
        if m.shape != (4, 4):
            raise ValueError(f"{what}: expected a Transform or a 4x4 matrix, got shape {m.shape}")
        return Transform.from_matrix(m)
    raise TypeError(f"{what}: expected a Transform or a 4x4 matrix, not {type(x).__name__}")


def dq_input(dq: Iterable[float]) -> Any:
    """A TransformInput from 8 numbers: real w, x, y, z, then dual w, x, y, z."""
    rw, rx, ry, rz, dw, dx, dy, dz = (float(v) for v in dq)
    return pb.TransformInput(dual_quaternion=pb.DualQuaternion(
        real=pb.Quaternion(w=rw, x=rx, y=ry, z=rz), dual=pb.Quaternion(w=dw, x=dx, y=dy, z=dz)))


def transform_input(x: Any, what: str) -> Any:
    """A TransformInput (the dual-quaternion form: the transform's exact value)."""
    return dq_input(as_transform(x, what).dual_quaternion)


def pose_inputs(poses: Any, what: str) -> List[Any]:
    """TransformInputs of many poses: a sequence of Transforms (or 4x4 matrices), an ndarray
    (N, 4, 4) of homogeneous matrices or (N, 8) of dual quaternions (real w, x, y, z, then
    dual w, x, y, z)."""
    if isinstance(poses, np.ndarray):
        if poses.dtype.kind not in "fiu":
            raise TypeError(f"{what}: expected a real array, not dtype {poses.dtype}")
        if poses.ndim == 2 and poses.shape[1] == 8:
            return [dq_input(row) for row in poses.astype(np.float64).tolist()]
        if poses.ndim == 3 and poses.shape[1:] == (4, 4):
            return [transform_input(m, f"{what}[{i}]") for i, m in enumerate(poses)]
        raise ValueError(f"{what}: expected an array of shape (N, 4, 4) (matrices) or (N, 8) "
                         f"(dual quaternions w, x, y, z, w, x, y, z), got shape {poses.shape}")
    if isinstance(poses, Transform):
        raise TypeError(f"{what}: expected a sequence of poses, got one Transform")
    return [transform_input(p, f"{what}[{i}]") for i, p in enumerate(poses)]


# ------------------------------------------------------------------------------ frames

def frame_from_proto(f: Any) -> FrameInfo:
    dynamic = f.kind == pb.FRAME_KIND_DYNAMIC
    return FrameInfo(
        name=f.name, parent=f.parent, kind=KINDS.get(f.kind, "static"),
        transform=transform_from_proto(f.pose) if f.HasField("pose") else Transform.identity(),
        newest_stamp_ns=timestamp_ns(f.newest_stamp) if f.HasField("newest_stamp") else None,
        oldest_stamp_ns=timestamp_ns(f.oldest_stamp) if f.HasField("oldest_stamp") else None,
        sample_count=f.sample_count,
        ttl_ns=duration_ns(f.time_to_live) if f.HasField("time_to_live") else None,
        history_window_ns=(duration_ns(f.history_window)
                           if dynamic and f.HasField("history_window") else None),
        history_max_samples=f.max_samples if dynamic and f.max_samples > 0 else None,
        authority=f.authority, modified_revision=f.modified_revision, depth=f.depth,
        child_count=f.child_count)


def sample_from_proto(s: Any) -> Sample:
    return Sample(stamp_ns=timestamp_ns(s.stamp), transform=transform_from_proto_input(s.pose))


def transform_from_proto_input(t: Any) -> Transform:
    """A TransformInput (either form) -> Transform, through the core's checks."""
    if t.HasField("dual_quaternion"):
        r, d = t.dual_quaternion.real, t.dual_quaternion.dual
        return Transform.from_dual_quaternion((r.w, r.x, r.y, r.z), (d.w, d.x, d.y, d.z))
    rt_in = t.rotation_translation
    q, v = rt_in.rotation, rt_in.translation
    return Transform(rotation_wxyz=(q.w, q.x, q.y, q.z), translation=(v.x, v.y, v.z))


# ------------------------------------------------------------------------------ lookups

def time_fields(time: Union[None, str, TimeLike], what: str) -> Tuple[int, Optional[int]]:
    """(TimeMode, ns or None) of a lookup's `time` argument."""
    if time is None:
        return pb.TIME_MODE_LATEST, None
    if isinstance(time, str):
        if time == "latest":
            return pb.TIME_MODE_LATEST, None
        if time == "latest_common":
            return pb.TIME_MODE_LATEST_COMMON, None
        raise ValueError(f"{what}: expected None, 'latest', 'latest_common' or a time, "
                         f"not {time!r}")
    return pb.TIME_MODE_AT, to_ns(time, what)


def interpolation(name: str) -> int:
    try:
        return INTERPOLATIONS[name]
    except (KeyError, TypeError):
        raise ValueError(f"interpolation: expected 'sclerp' or 'slerp_lerp', not {name!r}") \
            from None


def lookup_request(target: str, source: str, time: Any, interp: str, include_path: bool,
                   fixed_frame: Optional[str], source_time: Any, at_revision: int,
                   what: str = "time") -> Tuple[Any, Optional[int]]:
    """A LookupRequest, and the source time in ns of a time-travel lookup (else None)."""
    mode, ns = time_fields(time, what)
    request = pb.LookupRequest(target_frame=target, source_frame=source, mode=mode,
                               interpolation=interpolation(interp), include_path=include_path,
                               at_revision=at_revision)
    if ns is not None:
        request.time.CopyFrom(timestamp(ns))
    source_ns = None
    if fixed_frame is not None or source_time is not None:
        if fixed_frame is None or source_time is None:
            raise ValueError("time travel needs both fixed_frame and source_time")
        source_ns = to_ns(source_time, "source_time")
        request.fixed_frame = fixed_frame
        request.source_time.CopyFrom(timestamp(source_ns))
    return request, source_ns


def query_request(q: Any, what: str) -> Tuple[Any, Optional[int]]:
    """A LookupRequest from a Query, or a tuple (target, source) / (target, source, time)."""
    if isinstance(q, Query):
        return lookup_request(q.target, q.source, q.time, q.interpolation, q.include_path,
                              q.fixed_frame, q.source_time, 0, f"{what}.time")
    if isinstance(q, tuple) and len(q) in (2, 3) and all(isinstance(s, str) for s in q[:2]):
        return lookup_request(q[0], q[1], q[2] if len(q) == 3 else None, "sclerp", False,
                              None, None, 0, f"{what}.time")
    raise TypeError(f"{what}: expected a Query or a tuple (target, source[, time]), "
                    f"not {q!r}")


def lookup_result(r: Any, source_ns: Optional[int]) -> LookupResult:
    """A LookupResponse -> LookupResult (the hot path of every lookup: kept lean)."""
    if r.HasField("time_used"):
        t = r.time_used
        time_ns: Optional[int] = t.seconds * _NS + t.nanos
    else:
        time_ns = None
    path = r.path
    return LookupResult(transform_from_proto(r.transform), r.revision, time_ns, source_ns,
                        tuple(path) if path else ())


def compose_term(term: Any, what: str) -> Any:
    """A ComposeTerm from a Transform, a Query (or lookup tuple), or (either, invert: bool)."""
    invert = False
    if (isinstance(term, tuple) and len(term) == 2 and isinstance(term[1], bool)
            and not isinstance(term[0], str)):
        term, invert = term
    if isinstance(term, (Query, tuple)):
        request, _ = query_request(term, what)
        return pb.ComposeTerm(lookup=request, invert=invert)
    return pb.ComposeTerm(transform=transform_input(term, what), invert=invert)


# ------------------------------------------------------------------------------ packed doubles

def triples(x: Any, what: str) -> Tuple[Optional[np.ndarray], bool]:
    """The little-endian float64 C-ordered (N, 3) array of points or vectors `x` (None: none),
    and whether `x` was a single (3,) vector. float32, integer, Fortran-ordered and strided
    input is converted here, in one numpy operation (no per-point Python loop)."""
    if x is None:
        return None, False
    a = np.asarray(x)
    if a.dtype.kind not in "fiu":
        raise TypeError(f"{what}: expected real numbers, not dtype {a.dtype}")
    single = a.shape == (3,)
    if single:
        a = a.reshape(1, 3)
    elif a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{what}: expected an array of shape (N, 3) or (3,), got shape "
                         f"{a.shape}")
    return np.ascontiguousarray(a, dtype="<f8"), single


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        byte = n & 0x7F
        n >>= 7
        if n:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


def packed_field(number: int, a: np.ndarray) -> List[Any]:
    """The wire bytes of packed ``repeated double`` field `number` holding `a` (float64 LE,
    C-contiguous): tag, length, then the array's own bytes (as a buffer, not copied)."""
    if a.size == 0:
        return []
    return [_varint(number << 3 | 2), _varint(a.nbytes), a.data.cast("B")]


def _read_varint(data: bytes, pos: int) -> Tuple[int, int]:
    result = shift = 0
    while True:
        if pos >= len(data):
            raise ValueError("truncated varint")
        byte = data[pos]
        pos += 1
        result |= (byte & 0x7F) << shift
        if byte < 0x80:
            return result, pos
        shift += 7
        if shift > 63:
            raise ValueError("malformed varint")


def split_packed(data: bytes, numbers: Tuple[int, ...]) -> Tuple[List[np.ndarray], bytes]:
    """Splits the top-level ``repeated double`` fields `numbers` out of a serialized message:
    returns their values (float64 arrays, in order of `numbers`) and the message's other
    fields' bytes, which parse as the same message type without those fields. Reads both
    encodings a parser must accept (packed, and one fixed64 field per value)."""
    chunks: List[List[np.ndarray]] = [[] for _ in numbers]
    rest = bytearray()
    pos, end = 0, len(data)
    view = memoryview(data)
    while pos < end:
        start = pos
        key, pos = _read_varint(data, pos)
        number, wire_type = key >> 3, key & 7
        if wire_type == 0:
            _, pos = _read_varint(data, pos)
        elif wire_type == 1:
            pos += 8
        elif wire_type == 2:
            length, pos = _read_varint(data, pos)
            pos += length
        elif wire_type == 5:
            pos += 4
        else:
            raise ValueError(f"unsupported wire type {wire_type} of field {number}")
        if pos > end:
            raise ValueError("truncated message")
        if number in numbers and wire_type in (1, 2):
            i = numbers.index(number)
            body_start = pos - 8 if wire_type == 1 else pos - length
            if (pos - body_start) % 8:
                raise ValueError(f"field {number}: {pos - body_start} bytes is not doubles")
            chunks[i].append(np.frombuffer(view[body_start:pos], dtype="<f8"))
        else:
            rest += view[start:pos]
    out = [np.concatenate(c) if len(c) > 1 else (c[0].copy() if c else np.empty(0))
           for c in chunks]
    return out, bytes(rest)
