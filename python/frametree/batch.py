"""`Batch`: several writes applied atomically, as one revision, by :meth:`Client.put_frames`.

::

    batch = (frametree.Batch(expected_revision=41, authority="calibration")
             .put_static("camera", "arm", X_arm_camera)
             .put_samples("arm", "world", stamps, poses, history_window=60 * 10**9)
             .move("tool", delta, expressed_in="frame")
             .delete("old_marker", recursive=True))
    client.put_frames(batch)

Operations apply in the order they were added; the whole batch applies or nothing does.
``expected_revision`` makes it a compare-and-set (``frametree.errors.Aborted`` when the tree's
revision differs; 0 means "only if nothing was ever written").

Poses are ``X_PC`` (P the parent, C the frame): p_P = X_PC · p_C (docs/conventions.md).
"""

from __future__ import annotations

from typing import Any, List, Optional, Sequence, Union

from . import _wire
from ._proto import pb
from .times import DurationLike, TimeLike, duration_ns, to_ns, to_ns_list

__all__ = ["Batch"]

_KINDS = {"static": pb.FRAME_KIND_STATIC, "dynamic": pb.FRAME_KIND_DYNAMIC}
_EXPRESSED = {"parent": pb.MoveFrame.EXPRESSED_IN_PARENT,
              "frame": pb.MoveFrame.EXPRESSED_IN_FRAME}


def samples_of(stamps: Any, poses: Any, what: str = "") -> List[Any]:
    """Sample messages of parallel stamps and poses (see :meth:`Batch.put_samples`)."""
    prefix = f"{what}." if what else ""
    ns = to_ns_list(stamps, f"{prefix}stamps")
    inputs = _wire.pose_inputs(poses, f"{prefix}poses")
    if len(ns) != len(inputs):
        raise ValueError(f"{prefix}stamps and {prefix}poses differ in length: "
                         f"{len(ns)} stamps, {len(inputs)} poses")
    return [pb.Sample(stamp=_wire.timestamp(t), pose=p) for t, p in zip(ns, inputs)]


class Batch:
    """A builder of one atomic PutFrames batch: upserts of static and dynamic frames (with
    history limits and time-to-live), samples, moves and deletes. Every method returns the
    batch, so calls chain."""

    __slots__ = ("_ops", "expected_revision", "authority")

    def __init__(self, *, expected_revision: Optional[int] = None,
                 authority: Optional[str] = None) -> None:
        self._ops: List[Any] = []
        #: Compare-and-set: apply only if the tree's revision equals this (None: always).
        self.expected_revision: Optional[int] = expected_revision
        #: Who makes the change (None: the Client's authority).
        self.authority: Optional[str] = authority

    def __len__(self) -> int:
        return len(self._ops)

    def __repr__(self) -> str:
        return (f"Batch({len(self._ops)} operations, expected_revision="
                f"{self.expected_revision!r}, authority={self.authority!r})")

    # -------------------------------------------------------------------------- upserts

    def upsert(self, name: str, *, parent: Optional[str] = None, kind: Optional[str] = None,
               X_PC: Any = None, stamps: Any = None, poses: Any = None,
               ttl: Optional[DurationLike] = None,
               history_window: Optional[DurationLike] = None,
               max_samples: Optional[int] = None) -> "Batch":
        """Create frame `name` or update it; only what is given changes.

        ``parent``: None keeps the frame's parent (a new frame: a root), ``""`` makes it a
        root, a name re-parents it. ``kind``: ``"static"`` / ``"dynamic"`` (None: what
        ``X_PC`` or the samples imply, else the stored kind). ``X_PC``: a static frame's pose
        (Transform or 4x4 matrix). ``stamps`` and ``poses``: a dynamic frame's samples (see
        :meth:`put_samples`). ``ttl``: delete the frame when no sample arrived for this long
        (0: remove the time-to-live). ``history_window``, ``max_samples``: the dynamic
        frame's history limits.
        """
        what = f"operations[{len(self._ops)}].upsert"
        up = pb.UpsertFrame(name=name)
        if parent is not None:
            up.parent = parent
        if kind is not None:
            if kind not in _KINDS:
                raise ValueError(f"{what}.kind: expected 'static' or 'dynamic', not {kind!r}")
            up.kind = _KINDS[kind]
        if X_PC is not None:
            up.pose.CopyFrom(_wire.transform_input(X_PC, f"{what}.X_PC"))
        if (stamps is None) != (poses is None):
            raise ValueError(f"{what}: samples need both stamps and poses")
        if stamps is not None:
            up.samples.extend(samples_of(stamps, poses, what))
        if ttl is not None:
            up.time_to_live.CopyFrom(_wire.duration(duration_ns(ttl, f"{what}.ttl")))
        if history_window is not None:
            up.history_window.CopyFrom(
                _wire.duration(duration_ns(history_window, f"{what}.history_window")))
        if max_samples is not None:
            up.max_samples = int(max_samples)
        self._ops.append(pb.FrameOperation(upsert=up))
        return self

    def put_static(self, name: str, parent: str, X_PC: Any) -> "Batch":
        """Static frame `name` under `parent` (``""``: a root) with pose ``X_PC``."""
        return self.upsert(name, parent=parent, kind="static", X_PC=X_PC)

    def put_sample(self, name: str, parent: str, X_PC: Any, stamp: Optional[TimeLike] = None,
                   **limits: Any) -> "Batch":
        """One sample ``X_PC`` of dynamic frame `name` under `parent` at `stamp` (None: the
        server's commit time). `limits`: ``ttl``, ``history_window``, ``max_samples``."""
        what = f"operations[{len(self._ops)}].upsert"
        sample = pb.Sample(pose=_wire.transform_input(X_PC, f"{what}.X_PC"))
        if stamp is not None:
            sample.stamp.CopyFrom(_wire.timestamp(to_ns(stamp, f"{what}.stamp")))
        self.upsert(name, parent=parent, kind="dynamic", **limits)
        self._ops[-1].upsert.samples.append(sample)
        return self

    def put_samples(self, name: str, parent: Optional[str], stamps: Any, poses: Any,
                    **limits: Any) -> "Batch":
        """Many samples of dynamic frame `name`: ``stamps[i]`` with ``poses[i]`` (X_PC).

        ``stamps``: a sequence of times, or a numpy array of datetime64 (any unit) or int64 ns.
        ``poses``: a sequence of Transforms (or 4x4 matrices), or an ndarray (N, 4, 4) of
        homogeneous matrices or (N, 8) of dual quaternions (real w, x, y, z, then dual
        w, x, y, z). ``parent`` None keeps the frame's parent. `limits`: ``ttl``,
        ``history_window``, ``max_samples``.
        """
        return self.upsert(name, parent=parent, kind="dynamic", stamps=stamps, poses=poses,
                           **limits)

    # -------------------------------------------------------------------------- moves, deletes

    def move(self, name: str, delta: Any, *, expressed_in: str = "parent",
             stamp: Optional[TimeLike] = None) -> "Batch":
        """Move frame `name` by ``delta`` (Δ), on its newest value inside the batch:
        ``expressed_in="parent"``: X_PC ← Δ · X_PC; ``"frame"``: X_PC ← X_PC · Δ. A dynamic
        frame gets a new sample at `stamp` (None: the commit time)."""
        what = f"operations[{len(self._ops)}].move"
        if expressed_in not in _EXPRESSED:
            raise ValueError(f"{what}.expressed_in: expected 'parent' or 'frame', "
                             f"not {expressed_in!r}")
        move = pb.MoveFrame(name=name, delta=_wire.transform_input(delta, f"{what}.delta"),
                            expressed_in=_EXPRESSED[expressed_in])
        if stamp is not None:
            move.stamp.CopyFrom(_wire.timestamp(to_ns(stamp, f"{what}.stamp")))
        self._ops.append(pb.FrameOperation(move=move))
        return self

    def delete(self, name: Union[str, Sequence[str]], *, recursive: bool = False) -> "Batch":
        """Delete frame `name` (or each of several); with ``recursive`` its whole subtree (a
        frame with children is FAILED_PRECONDITION without it)."""
        names = [name] if isinstance(name, str) else list(name)
        for n in names:
            self._ops.append(pb.FrameOperation(delete=pb.DeleteFrame(name=n,
                                                                     recursive=recursive)))
        return self

    # -------------------------------------------------------------------------- wire

    def to_request(self, default_authority: str = "") -> Any:
        """The frametree.v1.PutFramesRequest of this batch."""
        request = pb.PutFramesRequest(operations=self._ops,
                                      authority=self.authority or default_authority)
        if self.expected_revision is not None:
            request.expected_revision.value = int(self.expected_revision)
        return request

