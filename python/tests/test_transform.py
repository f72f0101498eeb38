"""frametree.Transform: every constructor and property, numpy shapes and dtypes, quaternion
order names, errors. Expected values come from independent numpy formulas (rotation matrices
built from axis and angle), not from the code under test."""

import copy
import math
import pickle

import numpy as np
import pytest

from frametree import core
from frametree.transform import Transform


def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def homogeneous(r, t):
    m = np.eye(4)
    m[:3, :3] = r
    m[:3, 3] = t
    return m


# 90° about z: q = (cos 45°, 0, 0, sin 45°) in (w, x, y, z).
H = math.sqrt(0.5)
Q_Z90_WXYZ = (H, 0.0, 0.0, H)
Q_Z90_XYZW = (0.0, 0.0, H, H)


def test_default_is_identity():
    t = Transform()
    np.testing.assert_array_equal(t.rotation, [1, 0, 0, 0])
    np.testing.assert_array_equal(t.translation, [0, 0, 0])
    assert t == Transform.identity()
    np.testing.assert_array_equal(t.as_matrix(), np.eye(4))


def test_constructor_rotation_then_translation():
    t = Transform(Q_Z90_WXYZ, (1.0, 2.0, 3.0))
    # p ↦ R p + t: x axis goes to y, then the translation.
    np.testing.assert_allclose(t.apply([1.0, 0.0, 0.0]), [1.0, 3.0, 3.0], atol=1e-15)
    np.testing.assert_allclose(t.rotation, Q_Z90_WXYZ, atol=1e-15)
    np.testing.assert_allclose(t.quaternion_wxyz, Q_Z90_WXYZ, atol=1e-15)
    np.testing.assert_allclose(t.quaternion_xyzw, Q_Z90_XYZW, atol=1e-15)
    np.testing.assert_allclose(t.translation, [1, 2, 3], atol=1e-15)
    np.testing.assert_allclose(t.as_matrix(), homogeneous(rot_z(math.pi / 2), [1, 2, 3]),
                               atol=1e-15)


def test_from_quaternion_orders():
    a = Transform.from_quaternion(Q_Z90_WXYZ, (1, 2, 3))
    b = Transform.from_quaternion(Q_Z90_XYZW, (1, 2, 3), order="xyzw")
    c = Transform.from_quaternion(Q_Z90_WXYZ, (1, 2, 3), order="wxyz")
    assert a == b == c
    with pytest.raises(ValueError, match="order"):
        Transform.from_quaternion(Q_Z90_WXYZ, order="zyxw")
    with pytest.raises(TypeError):
        Transform.from_quaternion(Q_Z90_WXYZ, (0, 0, 0), "xyzw")  # order is keyword-only


def test_quaternion_is_normalised_within_tolerance_and_rejected_beyond():
    t = Transform((0.7071, 0.0, 0.0, 0.7071))  # four decimals: within 1e-3 of unit
    assert abs(np.linalg.norm(t.rotation) - 1.0) < 1e-15
    with pytest.raises(ValueError):
        Transform((2.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        Transform((0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        Transform((math.nan, 0.0, 0.0, 1.0))
    with pytest.raises(ValueError):
        Transform((1.0, 0.0, 0.0, 0.0), (0.0, math.inf, 0.0))


@pytest.mark.parametrize("roll,pitch,yaw", [(0.1, -0.2, 0.3), (1.0, 0.5, -2.5), (0, 0, 0),
                                            (-3.0, 1.2, 3.1)])
def test_from_rpy_is_zyx(roll, pitch, yaw):
    t = Transform.from_rpy(roll, pitch, yaw, (4.0, 5.0, 6.0))
    expected = rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)
    np.testing.assert_allclose(t.as_matrix()[:3, :3], expected, atol=1e-14)
    np.testing.assert_allclose(t.translation, [4, 5, 6])
    r, p, y = t.rpy()
    np.testing.assert_allclose([r, p, y], [roll, pitch, yaw], atol=1e-12)


def test_rpy_gimbal_lock_puts_rotation_into_yaw():
    t = Transform.from_rpy(0.3, math.pi / 2, 0.2)
    r, p, y = t.rpy()
    assert r == 0.0
    assert p == pytest.approx(math.pi / 2, abs=1e-9)
    back = Transform.from_rpy(r, p, y)
    assert back.isclose(t, 1e-7)


def test_from_rpy_rejects_non_finite():
    with pytest.raises(ValueError):
        Transform.from_rpy(math.nan, 0, 0)


def test_from_matrix_4x4_and_3x4():
    m = homogeneous(rot_x(0.4) @ rot_z(-1.1), [0.5, -0.25, 2.0])
    a = Transform.from_matrix(m)
    b = Transform.from_matrix(m[:3, :])
    assert a == b
    np.testing.assert_allclose(a.as_matrix(), m, atol=1e-15)
    # Fortran order and float32 are accepted.
    c = Transform.from_matrix(np.asfortranarray(m))
    assert c == a
    d = Transform.from_matrix(m.astype(np.float32))
    assert d.isclose(a, 1e-6)


def test_from_matrix_rejects_non_rotations_and_bad_shapes():
    m = np.eye(4)
    m[0, 0] = 2.0
    with pytest.raises(ValueError):
        Transform.from_matrix(m)
    mirror = np.diag([1.0, 1.0, -1.0, 1.0])
    with pytest.raises(ValueError):
        Transform.from_matrix(mirror)
    bottom = np.eye(4)
    bottom[3, 0] = 1.0
    with pytest.raises(ValueError):
        Transform.from_matrix(bottom)
    with pytest.raises(ValueError, match=r"matrix must have shape .*got \(3, 3\)"):
        Transform.from_matrix(np.eye(3))


def test_dual_quaternion_round_trip_and_layout():
    t = Transform(Q_Z90_WXYZ, (1.0, 2.0, 3.0))
    dq = t.dual_quaternion
    assert dq.shape == (8,) and dq.dtype == np.float64
    real, dual = dq[:4], dq[4:]
    np.testing.assert_allclose(real, Q_Z90_WXYZ, atol=1e-15)
    # d = ½ t r with t the pure quaternion (0, t): Hamilton product, computed here by hand.
    w1, x1, y1, z1 = 0.0, 1.0, 2.0, 3.0
    w2, x2, y2, z2 = real
    tr = np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                   w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                   w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                   w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])
    np.testing.assert_allclose(dual, 0.5 * tr, atol=1e-15)
    assert Transform.from_dual_quaternion(real, dual) == t
    with pytest.raises(ValueError):
        Transform.from_dual_quaternion(real, dual + np.array([1.0, 0, 0, 0]) * 0.1)  # r·d ≠ 0
    with pytest.raises(ValueError, match=r"dual_wxyz must have shape \(4,\), got \(3,\)"):
        Transform.from_dual_quaternion(real, dual[:3])


def test_composition_order_and_inverse():
    X_AB = Transform.from_rpy(0.1, 0.2, 0.3, (1.0, 0.0, 0.0))
    X_BC = Transform.from_rpy(-0.5, 0.4, 1.0, (0.0, 2.0, -1.0))
    X_AC = X_AB @ X_BC
    np.testing.assert_allclose(X_AC.as_matrix(), X_AB.as_matrix() @ X_BC.as_matrix(),
                               atol=1e-14)
    p_C = np.array([0.3, -0.7, 2.0])
    np.testing.assert_allclose(X_AC.apply(p_C), X_AB.apply(X_BC.apply(p_C)), atol=1e-14)
    X_BA = X_AB.inverse()
    np.testing.assert_allclose(X_BA.as_matrix(), np.linalg.inv(X_AB.as_matrix()), atol=1e-14)
    assert (X_AB @ X_BA).isclose(Transform.identity(), 1e-15)
    with pytest.raises(TypeError):
        X_AB @ np.eye(4)


def test_apply_points_shapes_dtypes_and_orders():
    X = Transform.from_rpy(0.3, -0.1, 2.0, (1.0, -2.0, 0.5))
    rng = np.random.default_rng(7)
    pts = rng.normal(size=(1000, 3))
    expected = pts @ X.as_matrix()[:3, :3].T + X.as_matrix()[:3, 3]
    out = X.apply(pts)
    assert out.shape == (1000, 3) and out.dtype == np.float64 and out.flags.c_contiguous
    np.testing.assert_allclose(out, expected, atol=1e-13)
    np.testing.assert_array_equal(X.apply(np.asfortranarray(pts)), out)
    np.testing.assert_allclose(X.apply(pts.astype(np.float32)), expected, atol=1e-5)
    np.testing.assert_array_equal(X.apply(pts[::2]), out[::2])  # a strided view
    np.testing.assert_array_equal(X.apply(pts.tolist()), out)
    single = X.apply(pts[0])
    assert single.shape == (3,)
    np.testing.assert_array_equal(single, out[0])
    assert X.apply(np.zeros((0, 3))).shape == (0, 3)
    # The input is not modified.
    before = pts.copy()
    X.apply(pts)
    np.testing.assert_array_equal(pts, before)


def test_apply_vectors_rotates_only():
    X = Transform(Q_Z90_WXYZ, (10.0, 20.0, 30.0))
    np.testing.assert_allclose(X.apply_vectors([[1.0, 0.0, 0.0], [0.0, 0.0, 2.0]]),
                               [[0.0, 1.0, 0.0], [0.0, 0.0, 2.0]], atol=1e-15)
    np.testing.assert_allclose(X.apply_vectors(np.array([0.0, 1.0, 0.0], np.float32)),
                               [-1.0, 0.0, 0.0], atol=1e-7)


@pytest.mark.parametrize("shape", [(4, 2), (3, 3, 1), (2,), (4,), (), (1, 4)])
def test_apply_rejects_wrong_shapes_naming_them(shape):
    X = Transform.identity()
    bad = np.zeros(shape)
    with pytest.raises(ValueError) as e:
        X.apply(bad)
    assert "points" in str(e.value) and str(shape).replace(",)", ",)") in str(e.value)
    with pytest.raises(ValueError, match="vectors"):
        X.apply_vectors(bad)


def test_apply_rejects_non_numbers():
    with pytest.raises((TypeError, ValueError)):
        Transform.identity().apply([["a", "b", "c"]])
    with pytest.raises(TypeError):
        Transform.identity().apply(None)


def test_isclose_ignores_double_cover_eq_does_not():
    a = Transform(Q_Z90_WXYZ, (1, 2, 3))
    b = Transform.from_dual_quaternion(-a.dual_quaternion[:4], -a.dual_quaternion[4:])
    assert a.isclose(b)
    assert a != b
    c = Transform(Q_Z90_WXYZ, (1, 2, 3 + 1e-6))
    assert not a.isclose(c, 1e-9)
    assert a.isclose(c, 1e-5)
    d = Transform.from_rpy(0, 0, math.pi / 2 + 1e-6, (1, 2, 3))
    assert not a.isclose(d, 1e-9)
    assert a.isclose(d, 1e-9, rot_atol=1e-5)
    assert a == Transform(Q_Z90_WXYZ, (1, 2, 3))
    assert hash(a) == hash(Transform(Q_Z90_WXYZ, (1, 2, 3)))
    assert a != "not a transform"


def test_immutable_and_arrays_are_copies():
    a = Transform(Q_Z90_WXYZ, (1, 2, 3))
    with pytest.raises(AttributeError):
        a.translation = (0, 0, 0)
    with pytest.raises(AttributeError):
        a._rt = None
    t = a.translation
    t[0] = 99.0
    np.testing.assert_allclose(a.translation, [1, 2, 3], atol=1e-15)
    assert copy.copy(a) is a and copy.deepcopy(a) is a


def test_pickle_keeps_the_bits():
    a = Transform.from_rpy(0.1, 0.2, 0.3, (1e6, -2.5, 3.25))
    b = pickle.loads(pickle.dumps(a))
    assert b == a and isinstance(b, Transform)


def test_wrap_shares_the_core_object():
    rt = core.RigidTransform.from_rotation_translation(Q_Z90_WXYZ, (1, 2, 3))
    t = Transform._wrap(rt)
    assert t.core is rt
    assert isinstance(t, Transform)


def test_repr_reads_back():
    a = Transform.from_rpy(0.1, 0.2, 0.3, (1.0, 2.0, 3.0))
    b = eval(repr(a), {"Transform": Transform})
    # The rotation's digits are exact; the translation is recomputed from them (t = 2 d r†).
    np.testing.assert_array_equal(b.rotation, a.rotation)
    assert b.isclose(a, 1e-15)
