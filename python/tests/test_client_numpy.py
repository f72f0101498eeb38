"""numpy in and out of the Client: dtypes, memory orders and shapes of points, vectors, stamps
and poses; wrong shapes rejected with an error naming the argument and the shape."""

import numpy as np
import pytest

import frametree
from frametree import Query, Transform

S = 1_000_000_000
T0 = 1_700_000_000 * S
X_WORLD_A = Transform.from_rpy(0.4, -0.3, 1.2, translation=(10.0, -2.0, 0.5))


@pytest.fixture(scope="module")
def c(server):
    with frametree.Client(server.address) as client:
        client.put_static("world", "", Transform())
        client.put_static("a", "world", X_WORLD_A)
        yield client


def rng_points(n, seed=1):
    return np.random.default_rng(seed).uniform(-100, 100, size=(n, 3))


@pytest.mark.parametrize("dtype", [np.float64, np.float32, np.int32])
@pytest.mark.parametrize("order", ["C", "F"])
def test_points_of_each_dtype_and_order(c, dtype, order):
    p = np.asarray(rng_points(50), dtype=dtype, order=order)
    assert p.flags.f_contiguous if order == "F" else p.flags.c_contiguous
    r = c.apply(Query("world", "a"), p, vectors=p)
    want = X_WORLD_A.apply(p.astype(np.float64))
    np.testing.assert_allclose(r.points, want, rtol=0, atol=1e-10)
    np.testing.assert_allclose(r.vectors, X_WORLD_A.apply_vectors(p.astype(np.float64)),
                               rtol=0, atol=1e-10)
    for out in (r.points, r.vectors):
        assert out.dtype == np.float64 and out.shape == (50, 3)
        assert out.flags.c_contiguous and out.flags.writeable


def test_strided_views_and_lists(c):
    base = rng_points(40)
    view = base[::2]  # every other row: not contiguous
    assert not view.flags.c_contiguous
    np.testing.assert_allclose(c.apply(X_WORLD_A, view).points, X_WORLD_A.apply(view),
                               atol=1e-10)
    transposed = rng_points(7).T.copy().T  # Fortran-ordered (7, 3)
    np.testing.assert_allclose(c.apply(X_WORLD_A, transposed).points,
                               X_WORLD_A.apply(transposed), atol=1e-10)
    as_list = [[1.0, 2.0, 3.0], [4, 5, 6]]
    np.testing.assert_allclose(c.apply(X_WORLD_A, as_list).points,
                               X_WORLD_A.apply(np.array(as_list, dtype=float)), atol=1e-10)


def test_a_single_point_and_empty_arrays(c):
    one = c.apply(X_WORLD_A, np.array([1.0, 2.0, 3.0]), vectors=(0.0, 0.0, 1.0))
    assert one.points.shape == (3,) and one.vectors.shape == (3,)
    np.testing.assert_allclose(one.points, X_WORLD_A.apply(np.array([1.0, 2.0, 3.0])),
                               atol=1e-10)
    empty = c.apply(X_WORLD_A, np.empty((0, 3)))
    assert empty.points.shape == (0, 3) and empty.vectors.shape == (0, 3)
    none = c.apply(X_WORLD_A)
    assert none.points.shape == (0, 3) and none.poses == []


def test_many_points_survive_the_packed_path_bit_for_bit_in_count_and_order(c):
    p = rng_points(200_000, seed=7)
    r = c.apply(X_WORLD_A, p)
    assert r.points.shape == p.shape
    np.testing.assert_allclose(r.points, X_WORLD_A.apply(p), rtol=0, atol=1e-9)
    # The identity returns the very doubles sent.
    same = c.apply(Transform(), p)
    assert np.array_equal(same.points, p)


@pytest.mark.parametrize("bad", [
    np.zeros((4, 2)), np.zeros((3, 3, 1)), np.zeros(4), np.zeros((0,)), np.float64(1.0),
    np.zeros((2, 4)),
])
def test_wrong_shapes_are_a_value_error_naming_argument_and_shape(c, bad):
    shape = str(np.asarray(bad).shape)
    with pytest.raises(ValueError) as info:
        c.apply(X_WORLD_A, bad)
    assert "points" in str(info.value) and shape in str(info.value)
    with pytest.raises(ValueError) as info:
        c.apply(X_WORLD_A, None, vectors=bad)
    assert "vectors" in str(info.value) and shape in str(info.value)


def test_non_numeric_arrays_are_a_type_error(c):
    with pytest.raises(TypeError, match="points"):
        c.apply(X_WORLD_A, np.zeros((2, 3), dtype=complex))
    with pytest.raises(TypeError, match="points"):
        c.apply(X_WORLD_A, np.array([["a", "b", "c"]]))


def test_pose_arrays_as_matrices_and_dual_quaternions(c):
    X = [Transform.from_rpy(0.1 * i, 0.2, -0.1 * i, translation=(i, 2 * i, 1.0))
         for i in range(4)]
    matrices = np.stack([x.as_matrix() for x in X])
    dqs = np.stack([x.dual_quaternion for x in X])
    for poses in (X, matrices, np.asfortranarray(matrices), dqs, dqs.astype(np.float32)):
        r = c.apply(X_WORLD_A, poses=poses)
        assert len(r.poses) == 4
        for got, x in zip(r.poses, X):
            assert got.isclose(X_WORLD_A @ x, atol=1e-6)
    with pytest.raises(ValueError, match=r"poses.*\(4, 7\)"):
        c.apply(X_WORLD_A, poses=np.zeros((4, 7)))
    with pytest.raises(ValueError, match=r"poses\[0\].*\(3, 3\)"):
        c.apply(X_WORLD_A, poses=[np.eye(3)])


def test_put_samples_from_numpy_stamps_and_pose_arrays(c):
    X = [Transform(translation=(i, 0, 0)) for i in range(5)]
    stamps_ms = np.array([T0 // 1_000_000 + 100 * i for i in range(5)], dtype="datetime64[ms]")
    c.put_samples("d_ms", "world", stamps_ms, np.stack([x.as_matrix() for x in X]),
                  history_window=3600 * S)
    stamps_ns = np.array([T0 + 100_000_000 * i for i in range(5)], dtype=np.int64)
    c.put_samples("d_ns", "world", stamps_ns, np.stack([x.dual_quaternion for x in X]),
                  history_window=3600 * S)
    for name in ("d_ms", "d_ns"):
        f = c.get_frame(name).frame
        assert f.sample_count == 5
        assert (f.oldest_stamp_ns, f.newest_stamp_ns) == (T0, T0 + 400_000_000)
        mid = c.lookup("world", name, np.datetime64(T0 + 150_000_000, "ns"))
        np.testing.assert_allclose(mid.transform.translation, [1.5, 0, 0], atol=1e-12)
    with pytest.raises(ValueError, match="differ in length"):
        c.put_samples("d_ns", "world", stamps_ns[:3], X)
    with pytest.raises(ValueError, match=r"stamps.*1-D"):
        c.put_samples("d_ns", "world", stamps_ns.reshape(5, 1), X)
    with pytest.raises(TypeError, match="float64"):
        c.put_samples("d_ns", "world", stamps_ns.astype(np.float64), X)


def test_a_non_finite_coordinate_is_named_by_its_packed_index(c):
    p = np.zeros((3, 3))
    p[1, 0] = np.nan  # point 1, x: the packed double 3
    with pytest.raises(frametree.InvalidArgument) as info:
        c.apply(X_WORLD_A, p)
    assert info.value.detail.field == "points[3]"
    v = np.zeros((2, 3), dtype=np.float32)
    v[1, 2] = np.inf  # vector 1, z: the packed double 5
    with pytest.raises(frametree.InvalidArgument) as info:
        c.apply(X_WORLD_A, vectors=v)
    assert info.value.detail.field == "vectors[5]"
