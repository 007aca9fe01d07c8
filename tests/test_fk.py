"""Forward kinematics and friends: fast paths against slow references and closed forms."""
import numpy as np
import pytest

from physaug import Motion, Skeleton
from physaug import rotations as R
from physaug.kinematics import (angular_velocity, canonicalize, fk, fk_reference, heading, linear_velocity,
                                resample, rest_forward)

rng = np.random.default_rng(0)


def tree():
    """A branching tree: root with a 2-link arm and a 3-link leg, an end site and a zero offset."""
    names = ("root", "a1", "a2", "a_end", "b0", "b1", "b2")
    parents = (-1, 0, 1, 2, 0, 4, 5)
    off = np.array([[0, 1, 0], [0.1, 0.2, 0], [0.3, 0, 0], [0.2, 0, 0], [0, 0, 0], [0, -0.4, 0.1], [0, -0.4, 0]])
    return Skeleton(names, parents, off, ("zyx", "zyx", "x", "", "zyx", "y", "zx"))


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_fk_matches_matrix_reference(backend, hdm_kick):
    for sk, q, rp in [(tree(), R.normalize(rng.normal(size=(3, 5, 7, 4))), rng.normal(size=(3, 5, 3))),
                      (hdm_kick.skeleton, hdm_kick.rotations[:20], hdm_kick.root_pos[:20])]:
        p, g = fk(sk, q, rp, backend=backend, chunk=7)
        pr, gr = fk_reference(sk, q, rp)
        np.testing.assert_allclose(p, pr, atol=1e-12)
        np.testing.assert_allclose(R.angle_between(g, gr), 0, atol=1e-6)
        assert p.shape == q.shape[:-1] + (3,)


def test_fk_backends_agree_bitwise(hdm_kick):
    a = fk(hdm_kick.skeleton, hdm_kick.rotations, hdm_kick.root_pos, backend="numba")
    b = fk(hdm_kick.skeleton, hdm_kick.rotations, hdm_kick.root_pos, backend="numpy")
    np.testing.assert_array_equal(a[0], b[0])


def test_two_link_closed_form():
    sk = Skeleton(("base", "elbow", "tip"), (-1, 0, 1), np.array([[0, 0, 0], [1.0, 0, 0], [0.5, 0, 0]]),
                  ("z", "z", ""))
    t1, t2 = 0.7, -1.1
    q = np.stack([R.from_euler([[t1]], "z")[0], R.from_euler([[t2]], "z")[0], R.identity()])
    p, _ = fk(sk, q[None], np.zeros((1, 3)))
    expect = [np.cos(t1) + 0.5 * np.cos(t1 + t2), np.sin(t1) + 0.5 * np.sin(t1 + t2), 0]
    np.testing.assert_allclose(p[0, 2], expect, atol=1e-14)


def test_bone_lengths_constant(cmu_kick):
    p = cmu_kick.positions()
    sk = cmu_kick.skeleton
    L = np.linalg.norm(p[:, 1:] - p[:, list(sk.parents[1:])], axis=-1)
    np.testing.assert_allclose(L, np.broadcast_to(sk.bone_lengths()[1:], L.shape), atol=1e-9)


def test_resample_exact_decimation_and_midpoints(cmu_walk):
    m30 = resample(cmu_walk, 30)
    assert m30.fps == 30 and m30.n_frames == (cmu_walk.n_frames - 1) // 4 + 1
    np.testing.assert_allclose(m30.root_pos, cmu_walk.root_pos[::4], atol=1e-12)
    np.testing.assert_allclose(R.angle_between(m30.rotations, cmu_walk.rotations[::4]), 0, atol=1e-7)
    m240 = resample(cmu_walk.slice(0, 3), 240)
    assert m240.n_frames == 5
    mid = R.slerp(cmu_walk.rotations[0], cmu_walk.rotations[1], np.full(cmu_walk.skeleton.n_joints, 0.5))
    np.testing.assert_allclose(R.angle_between(m240.rotations[1], mid), 0, atol=1e-7)
    np.testing.assert_allclose(m240.root_pos[1], cmu_walk.root_pos[:2].mean(0), atol=1e-12)


def test_canonicalize_heading_and_origin(hdm_kick):
    p, g = fk(hdm_kick.skeleton, hdm_kick.rotations, hdm_kick.root_pos)
    c = canonicalize(hdm_kick.skeleton, p, g[:, 0])
    np.testing.assert_allclose(c[:, 0, [0, 2]], 0, atol=1e-12)
    np.testing.assert_allclose(c[..., 1], p[..., 1], atol=1e-12)
    # rotating the whole motion about the vertical axis changes nothing in the canonical frame
    turn = R.from_axis_angle(np.array([0, 1.0, 0]), 1.234)
    rot2 = hdm_kick.rotations.copy()
    rot2[:, 0] = R.mul(turn, rot2[:, 0])
    m2 = hdm_kick.replace(rotations=rot2, root_pos=R.apply(turn, hdm_kick.root_pos) + [3, 0, -2])
    p2, g2 = fk(m2.skeleton, m2.rotations, m2.root_pos)
    np.testing.assert_allclose(canonicalize(m2.skeleton, p2, g2[:, 0]), c, atol=1e-9)
    h = heading(hdm_kick.skeleton, g[:, 0])
    np.testing.assert_allclose(np.angle(np.exp(1j * (heading(m2.skeleton, g2[:, 0]) - h))), 1.234, atol=1e-9)


def test_rest_forward_faces_plus_z_for_asf(hdm_kick):
    f = rest_forward(hdm_kick.skeleton)
    assert abs(f[1]) < 1e-9 and abs(np.linalg.norm(f) - 1) < 1e-12


def test_velocities_known_answers():
    T, fps, w = 50, 100.0, 2.0
    t = np.arange(T) / fps
    q = R.from_axis_angle(np.array([0, 0, 1.0]), w * t)[:, None, :]
    om = angular_velocity(q, fps)
    np.testing.assert_allclose(om[..., 2], w, atol=1e-9)
    np.testing.assert_allclose(om[..., :2], 0, atol=1e-12)
    pos = np.stack([3 * t, t * 0, -t], -1)[:, None, :]
    np.testing.assert_allclose(linear_velocity(pos, fps)[:, 0], np.broadcast_to([3, 0, -1], (T, 3)), atol=1e-9)
