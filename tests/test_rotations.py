"""Rotation maths against scipy's Rotation as the oracle."""
import itertools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from physaug import rotations as R

rng = np.random.default_rng(0)


def sp(q):  # wxyz -> scipy
    return Rotation.from_quat(np.asarray(q)[..., [1, 2, 3, 0]])


def rand_quat(n):
    return R.normalize(rng.normal(size=(n, 4)))


@pytest.mark.parametrize("order", ["".join(p) for p in itertools.permutations("xyz")])
def test_from_euler_matches_scipy_intrinsic(order):
    a = rng.uniform(-3, 3, size=(50, 3))
    q = R.from_euler(a, order)
    # product order R_a R_b R_c == scipy intrinsic upper-case sequence
    ref = Rotation.from_euler(order.upper(), a).as_matrix()
    np.testing.assert_allclose(R.to_matrix(q), ref, atol=1e-12)


@pytest.mark.parametrize("order", ["".join(p) for p in itertools.permutations("xyz")])
def test_to_euler_round_trip(order):
    q = rand_quat(200)
    a = R.to_euler(q, order)
    assert np.all(np.abs(a[:, 1]) <= np.pi / 2 + 1e-12)
    np.testing.assert_allclose(R.angle_between(R.from_euler(a, order), q), 0, atol=1e-7)


def test_to_euler_gimbal_lock():
    a = np.array([[0.3, np.pi / 2, 0.0], [0.3, -np.pi / 2, 0.0]])
    q = R.from_euler(a, "zyx")
    np.testing.assert_allclose(R.angle_between(R.from_euler(R.to_euler(q, "zyx"), "zyx"), q), 0, atol=1e-6)


def test_subset_orders():
    a = rng.uniform(-2, 2, size=(10, 2))
    ref = Rotation.from_euler("ZX", a).as_matrix()
    np.testing.assert_allclose(R.to_matrix(R.from_euler(a, "zx")), ref, atol=1e-12)
    np.testing.assert_allclose(R.from_euler(np.zeros((3, 0)), ""), R.identity((3,)))


def test_mul_apply_matrix_against_scipy():
    a, b = rand_quat(100), rand_quat(100)
    v = rng.normal(size=(100, 3))
    np.testing.assert_allclose(R.to_matrix(R.mul(a, b)), (sp(a) * sp(b)).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(R.apply(a, v), sp(a).apply(v), atol=1e-12)
    np.testing.assert_allclose(R.to_matrix(a), sp(a).as_matrix(), atol=1e-12)
    back = R.from_matrix(R.to_matrix(a))
    np.testing.assert_allclose(R.angle_between(back, a), 0, atol=1e-7)
    assert np.all(back[:, 0] >= 0)


def test_from_matrix_all_branches():
    # half turns about each axis and the identity exercise every branch
    qs = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    np.testing.assert_allclose(R.angle_between(R.from_matrix(R.to_matrix(qs)), qs), 0, atol=1e-7)


def test_rotvec_round_trip_and_scipy():
    r = rng.normal(size=(100, 3))
    r *= (rng.uniform(0, np.pi, size=(100, 1)) / np.linalg.norm(r, axis=1, keepdims=True))
    q = R.from_rotvec(r)
    np.testing.assert_allclose(R.to_matrix(q), Rotation.from_rotvec(r).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(R.to_rotvec(q), r, atol=1e-10)
    np.testing.assert_allclose(R.from_rotvec(np.zeros(3)), [1, 0, 0, 0])


def test_slerp_against_scipy():
    a, b = rand_quat(1)[0], rand_quat(1)[0]
    t = np.linspace(0, 1, 7)
    ref = Slerp([0, 1], sp(np.stack([a, b])))(t).as_matrix()
    got = R.slerp(np.broadcast_to(a, (7, 4)), np.broadcast_to(b, (7, 4)), t)
    np.testing.assert_allclose(R.to_matrix(got), ref, atol=1e-10)


def test_between_vectors():
    u = rng.normal(size=(50, 3))
    v = rng.normal(size=(50, 3))
    q = R.between_vectors(u, v)
    got = R.apply(q, u / np.linalg.norm(u, axis=1, keepdims=True))
    np.testing.assert_allclose(got, v / np.linalg.norm(v, axis=1, keepdims=True), atol=1e-10)
    # smallest rotation: its angle equals the angle between the vectors
    ang = np.arccos(np.clip(np.sum(u * v, 1) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1), -1, 1))
    np.testing.assert_allclose(R.angle_between(q, R.identity((50,))), ang, atol=1e-8)
    anti = R.between_vectors(np.array([1.0, 0, 0]), np.array([-1.0, 0, 0]))
    np.testing.assert_allclose(R.apply(anti, np.array([1.0, 0, 0])), [-1, 0, 0], atol=1e-12)
