"""`Mirror`: an in-process copy of a frametree server's tree (or of one subtree), kept current
by one WatchTree stream and answered by the C++ engine (client/mirror.h), not by Python.

    client = frametree.Client("127.0.0.1:50051")
    with frametree.Mirror(client, root="robot") as mirror:
        mirror.wait_until_synced(5.0)
        X_WC = mirror.lookup("world", "camera").transform     # no round trip
        w = client.put_static("tool", "flange", X_FT)
        mirror.wait_for_revision(w.revision, 1.0)              # read your write

The read methods take the arguments of the Client's and return the same result types
(frametree.results) and raise the same exceptions (frametree.errors); each answer equals what
the server answers at the revision it reports. A Mirror reads `address`, `tls` and `token` from
the Client it is given and opens a channel of its own.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass
from typing import Any, Iterable, List, Optional, Sequence, Tuple, Union

import numpy as np

from frametree import _mirror
from frametree import core as _core
from frametree import errors as _errors
from frametree import results as _results
from frametree import times as _times
from frametree.results import Query
from frametree.transform import Transform

_mirror.set_result_types(
    transform=Transform, lookup_result=_results.LookupResult, frame_info=_results.FrameInfo,
    frame_list=_results.FrameList, frame_at=_results.FrameAt,
    transform_result=_results.TransformResult, apply_result=_results.ApplyResult,
    lookup_batch_result=_results.LookupBatchResult)

__all__ = ["Mirror", "MirrorStatus"]

Seconds = Union[float, int, _dt.timedelta]


@dataclass(frozen=True, slots=True)
class MirrorStatus:
    """Where a Mirror is. ``state``: ``"connecting"`` (no copy yet), ``"live"``,
    ``"resyncing"`` (a fresh copy is being built; reads use the old one) or
    ``"disconnected"`` (reconnecting). Durations are seconds (``age`` is ``math.inf`` before
    the mirror was first confirmed current); ``last_error`` is why the last stream ended (a
    FrametreeError) or None."""

    state: str
    revision: int
    server_revision: int
    behind: int
    behind_for: float
    age: float
    commit_time_ns: int
    frames: int
    approximate_bytes: int
    resyncs: int
    reconnects: int
    incarnation: str
    last_error: Optional[_errors.FrametreeError]
    first_sync: float
    largest_message_bytes: int


def _seconds(value: Seconds, what: str) -> float:
    if isinstance(value, _dt.timedelta):
        return value.total_seconds()
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{what}: expected seconds (a number or a timedelta), not "
                        f"{type(value).__name__}")
    return float(value)


def _max_history(value: Any) -> Optional[Tuple[int, int]]:
    """None, an int (samples kept per frame) or (window, samples)."""
    if value is None:
        return None
    window = (1 << 62)
    if isinstance(value, tuple):
        if len(value) != 2:
            raise ValueError("max_history: expected samples or (window, samples)")
        window = _times.duration_ns(value[0], "max_history window")
        value = value[1]
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError("max_history: expected samples (int) or (window, samples)")
    if value < 1 or window <= 0:
        raise ValueError("max_history: the samples and the window must be positive")
    return window, int(value)


def _tls(tls: Any) -> Optional[Tuple[str, str, str, str]]:
    if tls is None or tls is False:
        return None
    if tls is True:
        return ("", "", "", "")
    return (getattr(tls, "ca", None) or "", getattr(tls, "cert", None) or "",
            getattr(tls, "key", None) or "", getattr(tls, "server_name", None) or "")


def _query(q: Any, what: str) -> tuple:
    """The engine's lookup tuple of a Query or of (target, source[, time])."""
    if isinstance(q, Query):
        return (q.target, q.source, q.time, q.interpolation, q.include_path, q.fixed_frame,
                q.source_time)
    if isinstance(q, tuple) and len(q) in (2, 3) and all(isinstance(s, str) for s in q[:2]):
        return (q[0], q[1], q[2] if len(q) == 3 else None, "sclerp", False, None, None)
    raise TypeError(f"{what}: expected a Query or a tuple (target, source[, time]), not {q!r}")


def _transform(x: Any, what: str) -> Transform:
    if isinstance(x, Transform):
        return x
    if isinstance(x, (np.ndarray, list)):
        m = np.asarray(x, dtype=np.float64)
        if m.shape != (4, 4):
            raise ValueError(f"{what}: expected a Transform or a 4x4 matrix, got shape {m.shape}")
        return Transform.from_matrix(m)
    raise TypeError(f"{what}: expected a Transform or a 4x4 matrix, not {type(x).__name__}")


def _term(term: Any, what: str) -> tuple:
    """(Transform | lookup tuple, invert) of a compose term."""
    invert = False
    if (isinstance(term, tuple) and len(term) == 2 and isinstance(term[1], bool)
            and not isinstance(term[0], str)):
        term, invert = term
    if isinstance(term, (Query, tuple)):
        return (_query(term, what), invert)
    return (_transform(term, what), invert)


def _poses(poses: Any) -> List[Transform]:
    if poses is None:
        return []
    if isinstance(poses, np.ndarray):
        if poses.dtype.kind not in "fiu":
            raise TypeError(f"poses: expected a real array, not dtype {poses.dtype}")
        if poses.ndim == 2 and poses.shape[1] == 8:
            return [Transform.from_dual_quaternion(row[:4], row[4:]) for row in poses]
        if poses.ndim == 3 and poses.shape[1:] == (4, 4):
            return [Transform.from_matrix(m) for m in poses]
        raise ValueError(f"poses: expected an array of shape (N, 4, 4) (matrices) or (N, 8) "
                         f"(dual quaternions w, x, y, z, w, x, y, z), got shape {poses.shape}")
    if isinstance(poses, Transform):
        raise TypeError("poses: expected a sequence of poses, got one Transform")
    return [_transform(p, f"poses[{i}]") for i, p in enumerate(poses)]


class Mirror:
    """A copy of the tree of the server `client` talks to (``root``: only that frame's
    subtree), answering the Client's read methods in this process.

    ``retained_revisions``: how many revisions stay readable with ``at_revision``.
    ``max_history``: keep at most this many samples per dynamic frame (an int) or
    ``(window, samples)`` (window in int ns or a timedelta); None: the server's limits.
    ``staleness_bound``: seconds; once the mirror has not been confirmed current for longer,
    reads raise Unavailable instead of answering from an old tree (None: no bound).
    ``keepalive``: how often the server confirms an idle stream (seconds).
    ``initial_backoff``, ``max_backoff``: reconnection backoff (seconds).

    Reads raise Unavailable until the first copy is complete (:meth:`wait_until_synced`).
    """

    __slots__ = ("_m", "address", "root")

    def __init__(self, client: Any, *, root: str = "", retained_revisions: int = 64,
                 max_history: Any = None, staleness_bound: Optional[Seconds] = None,
                 keepalive: Seconds = 1.0, initial_backoff: Seconds = 0.1,
                 max_backoff: Seconds = 2.0) -> None:
        self.address: str = client.address
        self.root: str = root
        timeout = float(getattr(client, "timeout", 10.0) or 10.0)
        self._m = _mirror.MirrorCore(
            address=client.address, tls=_tls(getattr(client, "tls", None)),
            token=getattr(client, "token", None) or "", timeout=timeout, root=root,
            retained_revisions=retained_revisions, max_history=_max_history(max_history),
            staleness_bound=(None if staleness_bound is None
                             else _seconds(staleness_bound, "staleness_bound")),
            keepalive=_seconds(keepalive, "keepalive"),
            initial_backoff=_seconds(initial_backoff, "initial_backoff"),
            max_backoff=_seconds(max_backoff, "max_backoff"))

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Stops the stream (reads afterwards raise ValueError). Idempotent."""
        self._m.close()

    def __enter__(self) -> "Mirror":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Mirror({self.address!r}, root={self.root!r})"

    @property
    def revision(self) -> int:
        """The revision reads answer at (0 before the first copy)."""
        return self._m.revision

    def wait_until_synced(self, timeout: Seconds) -> None:
        """Blocks (without the GIL) until the first copy is in place; DeadlineExceeded with
        the last stream error after `timeout` seconds."""
        self._m.wait_until_synced(_seconds(timeout, "timeout"))

    def wait_for_revision(self, revision: int, timeout: Seconds) -> None:
        """Blocks (without the GIL) until the mirror has `revision` (e.g. a write's
        WriteResult.revision); DeadlineExceeded naming both revisions after `timeout`."""
        self._m.wait_for_revision(int(revision), _seconds(timeout, "timeout"))

    def status(self) -> MirrorStatus:
        return MirrorStatus(**self._m.status())

    def snapshot(self, at_revision: int = 0) -> Any:
        """The copy itself at `at_revision` (0 = the newest), as a frametree.core.Snapshot."""
        return self._m.snapshot(at_revision)

    # ------------------------------------------------------------------ reads
    def lookup(self, target: str, source: str, time: Any = None, *,
               interpolation: str = "sclerp", include_path: bool = False, at_revision: int = 0,
               fixed_frame: Optional[str] = None, source_time: Any = None,
               timeout: Optional[float] = None) -> _results.LookupResult:
        """``X_target_source`` as Client.lookup (``timeout`` is ignored: nothing waits)."""
        return self._m.lookup(target, source, time, interpolation, include_path, at_revision,
                              fixed_frame, source_time)

    def lookup_batch(self, queries: Iterable[Any], *, at_revision: int = 0,
                     timeout: Optional[float] = None) -> _results.LookupBatchResult:
        """Many lookups on one revision, as Client.lookup_batch (errors returned, not
        raised)."""
        return self._m.lookup_batch([_query(q, f"queries[{i}]") for i, q in enumerate(queries)],
                                    at_revision)

    def compose(self, terms: Iterable[Any], *, at_revision: int = 0,
                timeout: Optional[float] = None) -> _results.TransformResult:
        """``terms[0] · terms[1] · …`` as Client.compose."""
        return self._m.compose([_term(t, f"terms[{i}]") for i, t in enumerate(terms)],
                               at_revision)

    def apply(self, transform_or_query: Any, points: Any = None, vectors: Any = None,
              poses: Optional[Sequence[Any]] = None, *, at_revision: int = 0,
              timeout: Optional[float] = None) -> _results.ApplyResult:
        """X_AB applied to points (N, 3) or (3,), vectors and poses, as Client.apply (one C++
        loop over the points)."""
        return self._m.apply(_term(transform_or_query, "transform_or_query"), points, vectors,
                             _poses(poses), at_revision)

    def list_frames(self, root: str = "", *, at_revision: int = 0,
                    timeout: Optional[float] = None) -> _results.FrameList:
        """Every frame of the copy (or of `root`'s subtree), parents before children."""
        return self._m.list_frames(root, at_revision)

    def get_frame(self, name: str, *, at_revision: int = 0,
                  timeout: Optional[float] = None) -> _results.FrameAt:
        return self._m.get_frame(name, at_revision)
