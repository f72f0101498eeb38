"""`Transform`: an immutable rigid transform X_AB, a thin wrapper over the C++ core's
`frametree.core.RigidTransform` (a unit dual quaternion). Every formula is the core's.

Conventions (docs/conventions.md): `X_AB` maps coordinates in frame B to frame A,
`p_A = X_AB.apply(p_B)`; composition `X_AC = X_AB @ X_BC`; quaternions are Hamilton and their
component order is always named (`rotation` and `quaternion_wxyz` are (w, x, y, z),
`quaternion_xyzw` is ROS/scipy's (x, y, z, w)).
"""

from __future__ import annotations

from typing import Any, Sequence, Tuple, Union

import numpy as np

from frametree import core as _core

ArrayLike = Union[np.ndarray, Sequence[float], Sequence[Sequence[float]]]

_RigidTransform = _core.RigidTransform
_new = object.__new__
_set = object.__setattr__


class Transform:
    """A rigid transform X_AB (rotation, then translation: p ↦ R p + t), immutable.

    `Transform(rotation_wxyz=(1, 0, 0, 0), translation=(0, 0, 0))`; the quaternion must be
    unit within 1e-3 (it is normalised). Bad values raise ValueError; wrong shapes raise
    ValueError naming the argument and the shape."""

    __slots__ = ("_rt",)
    _rt: Any
    # numpy defers to Transform's own operators (ndarray @ Transform is a TypeError, not an
    # object array).
    __array_ufunc__ = None

    def __init__(self, rotation_wxyz: ArrayLike = (1.0, 0.0, 0.0, 0.0),
                 translation: ArrayLike = (0.0, 0.0, 0.0)) -> None:
        _set(self, "_rt", _RigidTransform.from_quaternion(rotation_wxyz, translation,
                                                          order="wxyz"))

    @classmethod
    def _wrap(cls, rt: Any) -> "Transform":
        """The Transform of a core.RigidTransform, without copying or checking it."""
        t = _new(cls)
        _set(t, "_rt", rt)
        return t

    # ------------------------------------------------------------------ constructors
    @classmethod
    def identity(cls) -> "Transform":
        return cls._wrap(_RigidTransform.identity())

    @classmethod
    def from_matrix(cls, matrix: ArrayLike) -> "Transform":
        """From a homogeneous (4, 4) matrix or a (3, 4) [R | t]; R must be a rotation (1e-6)."""
        return cls._wrap(_RigidTransform.from_matrix(matrix))

    @classmethod
    def from_rpy(cls, roll: float, pitch: float, yaw: float,
                 translation: ArrayLike = (0.0, 0.0, 0.0)) -> "Transform":
        """Z-Y-X angles in radians, as ROS's setRPY: q = qz(yaw) qy(pitch) qx(roll)."""
        return cls._wrap(_RigidTransform.from_rpy(roll, pitch, yaw, translation))

    @classmethod
    def from_quaternion(cls, q: ArrayLike, translation: ArrayLike = (0.0, 0.0, 0.0), *,
                        order: str = "wxyz") -> "Transform":
        """From a unit quaternion in `order` ("wxyz" or "xyzw", as ROS and scipy) and a
        translation."""
        return cls._wrap(_RigidTransform.from_quaternion(q, translation, order=order))

    @classmethod
    def from_dual_quaternion(cls, real: ArrayLike, dual: ArrayLike) -> "Transform":
        """From the real and dual parts, each (w, x, y, z); |r| = 1 within 1e-3 and
        r·d = 0 within 1e-6 (1 + |d|), then re-normalised."""
        return cls._wrap(_RigidTransform.from_dual_quaternion(real, dual))

    # ------------------------------------------------------------------ properties
    @property
    def core(self) -> Any:
        """The wrapped frametree.core.RigidTransform (shared, not a copy)."""
        return self._rt

    @property
    def translation(self) -> np.ndarray:
        """The translation t (B's origin in A), ndarray (3,), a fresh copy."""
        return self._rt.translation

    @property
    def rotation(self) -> np.ndarray:
        """The unit rotation quaternion (w, x, y, z), ndarray (4,)."""
        return self._rt.rotation_wxyz

    @property
    def quaternion_wxyz(self) -> np.ndarray:
        return self._rt.rotation_wxyz

    @property
    def quaternion_xyzw(self) -> np.ndarray:
        """The rotation in ROS/scipy order (x, y, z, w)."""
        return self._rt.quaternion("xyzw")

    @property
    def dual_quaternion(self) -> np.ndarray:
        """ndarray (8,): real part w, x, y, z, then dual part w, x, y, z."""
        return self._rt.dual_quaternion()

    def rpy(self) -> Tuple[float, float, float]:
        """(roll, pitch, yaw) in radians, Z-Y-X, pitch in [−π/2, π/2]."""
        return self._rt.rpy()

    def as_matrix(self) -> np.ndarray:
        """The homogeneous (4, 4) matrix."""
        return self._rt.matrix()

    # ------------------------------------------------------------------ operations
    def inverse(self) -> "Transform":
        """X_BA = X_AB⁻¹."""
        return Transform._wrap(self._rt.inverse())

    def __matmul__(self, other: "Transform") -> "Transform":
        """X_AC = X_AB @ X_BC (X_BC applied first)."""
        if not isinstance(other, Transform):
            return NotImplemented
        return Transform._wrap(self._rt * other._rt)

    def apply(self, points: ArrayLike) -> np.ndarray:
        """p_A = X_AB p_B for points of shape (N, 3) or (3,) (float64 or float32, any memory
        order); returns float64 of the same shape. One C++ loop over the points."""
        return self._rt.apply_points(points)

    def apply_vectors(self, vectors: ArrayLike) -> np.ndarray:
        """v_A = R_AB v_B (directions: rotated, not translated), shapes as apply()."""
        return self._rt.apply_vectors(vectors)

    def isclose(self, other: "Transform", atol: float = 1e-9, *,
                rot_atol: float | None = None) -> bool:
        """Whether the translations are within `atol` metres and the rotation angle between
        the two within `rot_atol` radians (default `atol`); the sign of the quaternions does
        not matter."""
        return self._rt.is_approx(other._rt, atol if rot_atol is None else rot_atol, atol)

    def __eq__(self, other: object) -> bool:
        """Exact: the same dual quaternion, component by component as doubles compare (0.0
        equals -0.0; q and −q differ here: use isclose for the same motion)."""
        if not isinstance(other, Transform):
            return NotImplemented
        return self._rt.exactly_equal(other._rt)

    def __hash__(self) -> int:
        # As __eq__ compares (0.0 == -0.0): the same hash for both zeros.
        return hash((self._rt.dual_quaternion() + 0.0).tobytes())

    def __repr__(self) -> str:
        q = self._rt.rotation_wxyz
        t = self._rt.translation
        return ("Transform(rotation_wxyz=(%r, %r, %r, %r), translation=(%r, %r, %r))"
                % (float(q[0]), float(q[1]), float(q[2]), float(q[3]),
                   float(t[0]), float(t[1]), float(t[2])))

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError("Transform is immutable")

    def __delattr__(self, name: str) -> None:
        raise AttributeError("Transform is immutable")

    def __reduce__(self):
        return (Transform._wrap, (self._rt,))

    def __copy__(self) -> "Transform":
        return self

    def __deepcopy__(self, memo: dict) -> "Transform":
        return self


__all__ = ["Transform"]
