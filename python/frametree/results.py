"""The values frametree's reads and writes return, and :class:`Query`.

All are frozen dataclasses. Times are ``int`` nanoseconds since the Unix epoch (UTC; see
:mod:`frametree.times` for conversions), revisions are ``int``. Transforms are
:class:`frametree.Transform` and follow the frame naming of docs/conventions.md: a lookup of
``(target=A, source=B)`` gives ``X_AB``, which maps coordinates in B to coordinates in A.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, List, Optional, Tuple, Union

import numpy as np

from .times import TimeLike

if TYPE_CHECKING:  # pragma: no cover
    from .errors import FrametreeError
    from .transform import Transform

__all__ = [
    "Query", "LookupResult", "FrameInfo", "FrameList", "FrameAt", "WriteResult", "DeleteResult",
    "TransformResult", "ApplyResult", "LookupBatchResult", "MethodStats", "ServerStats",
    "Sample", "TreeChange", "TreeEvent", "TransformEvent",
]


@dataclass(frozen=True, slots=True)
class Query:
    """A lookup of ``X_target_source`` for :meth:`Client.lookup_batch`, :meth:`Client.compose`
    and :meth:`Client.apply`.

    ``time``: None (each dynamic edge at its newest sample), ``"latest_common"`` (tf2's time 0:
    the newest time every dynamic edge on the path covers) or a time (int ns, datetime,
    numpy.datetime64). ``interpolation``: ``"sclerp"`` (screw-linear, the default) or
    ``"slerp_lerp"`` (tf2's). Time travel: ``target`` at ``time``, ``source`` at
    ``source_time``, through ``fixed_frame`` (assumed not to move).
    """

    target: str
    source: str
    time: Union[None, str, TimeLike] = None
    interpolation: str = "sclerp"
    include_path: bool = False
    fixed_frame: Optional[str] = None
    source_time: Optional[TimeLike] = None


@dataclass(frozen=True, slots=True)
class LookupResult:
    """The answer to a lookup: ``transform`` is ``X_target_source``.

    ``time_ns``: the time used (``"latest_common"``: the time chosen; a time: that time), None
    for the newest samples or a path without dynamic edges. ``source_time_ns``: the source's
    time of a time-travel lookup (None otherwise). ``path``: with ``include_path``, the frames
    from the source up to the common ancestor and down to the target.
    """

    transform: "Transform"
    revision: int
    time_ns: Optional[int] = None
    source_time_ns: Optional[int] = None
    path: Tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class FrameInfo:
    """A frame as stored in one revision. ``transform`` is ``X_PC`` (P the parent, C this
    frame): a static frame's pose, a dynamic frame's newest sample.

    ``kind`` is ``"static"`` or ``"dynamic"``; the stamps, counts and limits are those of a
    dynamic frame (None / 0 for a static one). ``ttl_ns`` is None for "never expires";
    ``history_window_ns`` and ``history_max_samples`` the frame's history limits.
    """

    name: str
    parent: str
    kind: str
    transform: "Transform"
    newest_stamp_ns: Optional[int] = None
    oldest_stamp_ns: Optional[int] = None
    sample_count: int = 0
    ttl_ns: Optional[int] = None
    history_window_ns: Optional[int] = None
    history_max_samples: Optional[int] = None
    authority: str = ""
    modified_revision: int = 0
    depth: int = 0
    child_count: int = 0


@dataclass(frozen=True, slots=True)
class FrameList:
    """Every frame of a listing (parents before children), all from revision ``revision``."""

    revision: int
    frames: List[FrameInfo] = field(default_factory=list)


@dataclass(frozen=True, slots=True)
class FrameAt:
    """One frame, read at ``revision``."""

    revision: int
    frame: FrameInfo


@dataclass(frozen=True, slots=True)
class WriteResult:
    """The revision a write produced and the server's commit time (the stamp of samples
    written without one)."""

    revision: int
    commit_time_ns: int


@dataclass(frozen=True, slots=True)
class DeleteResult:
    """The revision a delete produced and every frame it deleted (subtrees included)."""

    revision: int
    deleted: List[str] = field(default_factory=list)


@dataclass(frozen=True, slots=True)
class TransformResult:
    """A transform computed by the server (:meth:`Client.compose`) and the revision read."""

    transform: "Transform"
    revision: int


@dataclass(frozen=True, slots=True, eq=False)
class ApplyResult:
    """:meth:`Client.apply`'s answer for ``X_AB`` (``transform``): ``points`` = X_AB · p_B
    (ndarray[N, 3] float64), ``vectors`` = R_AB · v_B (ndarray[M, 3]), ``poses`` = X_AB · X_BC
    (each ``X_AC``). (Compared by identity: it holds arrays.)"""

    transform: "Transform"
    points: np.ndarray
    vectors: np.ndarray
    poses: List["Transform"]
    revision: int


@dataclass(frozen=True, slots=True)
class LookupBatchResult:
    """``results[i]`` answers ``queries[i]``: a :class:`LookupResult`, or the lookup's own
    error (a :class:`frametree.errors.FrametreeError`, not raised); all read ``revision``."""

    revision: int
    results: List[Union[LookupResult, "FrametreeError"]] = field(default_factory=list)


@dataclass(frozen=True, slots=True)
class MethodStats:
    """Calls and errors of one RPC method, as counted by the server."""

    method: str
    calls: int
    errors: int


@dataclass(frozen=True, slots=True)
class ServerStats:
    """:meth:`Client.stats`: the server's tree and its counters. ``incarnation`` identifies the
    tree's history (the same across restarts of a durable store)."""

    revision: int
    frames: int
    samples: int
    oldest_retained_revision: int
    retained_revisions: int
    watchers: int
    methods: List[MethodStats]
    start_time_ns: int
    incarnation: str


@dataclass(frozen=True, slots=True)
class Sample:
    """One stamped sample of a dynamic frame: ``transform`` is ``X_PC`` at ``stamp_ns``."""

    stamp_ns: int
    transform: "Transform"


@dataclass(frozen=True, slots=True)
class TreeChange:
    """One frame's change in a revision. ``kind``: ``"created"``, ``"updated"``,
    ``"reparented"``, ``"deleted"``, ``"expired"`` or ``"retyped"``. ``frame``: the frame
    after the change (a deleted one: its name and last parent). ``samples``: the samples the
    change added (dynamic frames)."""

    kind: str
    frame: FrameInfo
    samples: List[Sample] = field(default_factory=list)


@dataclass(frozen=True, slots=True)
class TreeEvent:
    """One committed revision of a :meth:`Client.watch_tree`, or, with ``snapshot``, the whole
    (watched) tree at ``revision``, every frame as ``"created"``, parents first."""

    revision: int
    commit_time_ns: int
    authority: str
    snapshot: bool
    changes: List[TreeChange] = field(default_factory=list)


@dataclass(frozen=True, slots=True)
class TransformEvent:
    """One value of a :meth:`Client.watch_transform`: at ``revision`` either ``value`` (the
    lookup's answer) or ``error`` (the lookup's error then, e.g. a frame was deleted; the
    watch goes on)."""

    revision: int
    value: Optional[LookupResult] = None
    error: Optional["FrametreeError"] = None
