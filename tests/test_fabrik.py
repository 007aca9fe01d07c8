"""FABRIK against closed-form two-link IK; batched vs per-frame; rotations from positions."""
import numpy as np
import pytest

from physaug import rotations as R
from physaug.kinematics.fabrik import chain_indices, fabrik, ik_skeleton, pivots_to_rotations
from physaug.kinematics.fk import fk
from physaug.types import Skeleton


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def two_link_closed_form(root, target, a, b, pole):
    """Knee of a two-link chain: law of cosines in the plane of (target - root, pole)."""
    rt = target - root
    d = np.linalg.norm(rt, axis=-1)
    u = rt / d[:, None]
    v = pole - np.sum(pole * u, -1, keepdims=True) * u
    v = _unit(v)
    cos_a = (a * a + d * d - b * b) / (2 * a * d)
    sin_a = np.sqrt(1 - cos_a ** 2)
    return root + a[:, None] * (cos_a[:, None] * u + sin_a[:, None] * v)


def random_two_link(rng, n):
    root = rng.normal(size=(n, 3))
    a = rng.uniform(0.2, 0.6, n)
    b = rng.uniform(0.2, 0.6, n)
    # reachable, away from the folded limit (where FABRIK converges slowly: see docs/ik.md)
    lo, hi = np.abs(a - b), a + b
    d = rng.uniform(lo + 0.15 * (hi - lo), hi - 0.02)
    u = _unit(rng.normal(size=(n, 3)))
    target = root + d[:, None] * u
    pole = _unit(np.cross(u, rng.normal(size=(n, 3))))
    # start: effector on the root-target line (so the keep-plane turn is the identity), knee off it
    d0 = rng.uniform(np.abs(a - b) + 0.02, a + b - 0.02)
    k0 = two_link_closed_form(root, root + d0[:, None] * u, a, b, pole)
    e0 = root + d0[:, None] * u
    return np.stack([root, k0, e0], 1), target, a, b, pole


def test_fabrik_matches_closed_form_two_link():
    rng = np.random.default_rng(0)
    P, t, a, b, pole = random_two_link(rng, 2000)
    res = fabrik(P, t, max_iter=1000, tol=1e-10)
    knee = two_link_closed_form(P[:, 0], t, a, b, pole)
    assert res.reachable.all()
    assert np.abs(res.error).max() < 1e-9
    assert np.linalg.norm(res.positions[:, 1] - knee, axis=-1).max() < 1e-6
    L = np.linalg.norm(np.diff(res.positions, axis=1), axis=-1)
    assert np.allclose(L, np.stack([a, b], 1), atol=1e-12)
    assert np.array_equal(res.positions[:, 0], P[:, 0])


def test_general_start_lands_on_closed_form_circle_and_keeps_bend_side():
    rng = np.random.default_rng(1)
    P, t, a, b, pole = random_two_link(rng, 1000)
    # any start pose: turn the start chain randomly about its root
    q = R.from_rotvec(rng.normal(size=(1000, 3)) * 0.8)
    P = P[:, :1] + R.apply(q[:, None], P - P[:, :1])
    res = fabrik(P, t, max_iter=1000, tol=1e-10)
    # the closed-form knee for the pole carried by the smallest turn of the start chain onto the target
    sw = R.between_vectors(P[:, 2] - P[:, 0], t - P[:, 0])
    pole_c = R.apply(sw, P[:, 1] - P[:, 0])
    knee = two_link_closed_form(P[:, 0], t, a, b, pole_c)
    assert np.linalg.norm(res.positions[:, 1] - knee, axis=-1).max() < 1e-6


def test_unreachable_stretches_straight():
    rng = np.random.default_rng(2)
    P, t, a, b, pole = random_two_link(rng, 100)
    far = P[:, 0] + 3.0 * _unit(t - P[:, 0])
    res = fabrik(P, far)
    assert not res.reachable.any()
    u = _unit(far - P[:, 0])
    assert np.allclose(res.positions[:, 1], P[:, 0] + a[:, None] * u, atol=1e-12)
    assert np.allclose(res.positions[:, 2], P[:, 0] + (a + b)[:, None] * u, atol=1e-12)


def test_batched_equals_per_frame():
    rng = np.random.default_rng(3)
    K = 5
    P = np.cumsum(rng.normal(scale=0.2, size=(300, K, 3)), axis=1)
    t = P[:, -1] + rng.normal(scale=0.15, size=(300, 3))
    res = fabrik(P, t, max_iter=50, tol=1e-7)
    for i in range(0, 300, 7):
        one = fabrik(P[i:i + 1], t[i:i + 1], max_iter=50, tol=1e-7)
        assert np.allclose(one.positions[0], res.positions[i], atol=1e-12, rtol=0)
        assert one.iterations[0] == res.iterations[i]
    # leading axes [clips, frames] are kept
    res2 = fabrik(P.reshape(3, 100, K, 3), t.reshape(3, 100, 3), max_iter=50, tol=1e-7)
    assert np.allclose(res2.positions.reshape(300, K, 3), res.positions, atol=1e-12)


def test_long_chains_converge_keep_lengths_and_bend_side():
    rng = np.random.default_rng(4)
    K = 4
    P = np.cumsum(rng.normal(scale=0.25, size=(500, K, 3)), axis=1)
    L = np.linalg.norm(np.diff(P, axis=1), axis=-1)
    t = P[:, -1] + rng.normal(scale=0.2, size=(500, 3))
    res = fabrik(P, t, max_iter=200, tol=1e-8)
    ok = res.reachable
    assert np.allclose(np.linalg.norm(np.diff(res.positions, axis=1), axis=-1), L, atol=1e-12)
    assert np.median(res.error[ok]) < 1e-8
    # bend side: the most bent pivot of the turned start chain and of the result agree in direction
    sw = R.between_vectors(P[:, -1] - P[:, 0], t - P[:, 0])
    init = P[:, :1] + R.apply(sw[:, None], P - P[:, :1])
    axis = _unit(t - P[:, 0])

    def perp(Y):
        v = Y[:, 1:-1] - P[:, None, 0]
        return v - np.sum(v * axis[:, None], -1, keepdims=True) * axis[:, None]

    pi, pr = perp(init), perp(res.positions)
    k = np.argmax(np.linalg.norm(pi, axis=-1), axis=1)
    ar = np.arange(500)
    with np.errstate(invalid="ignore"):  # unreachable frames are straight: no bend side
        c = np.sum(_unit(pi[ar, k]) * _unit(pr[ar, k]), -1)
    assert np.all(c[ok] > 1 - 1e-9)


def arm_skeleton():
    # root -> shoulder -> elbow -> twist -> wrist -> hand end; plus a side branch off the shoulder's parent
    names = ("root", "shoulder", "elbow", "twist", "wrist", "hand_end", "head")
    parents = (-1, 0, 1, 2, 3, 4, 0)
    off = np.array([[0, 1, 0], [0.2, 0.3, 0], [0.3, 0, 0], [0.12, 0, 0], [0.13, 0, 0], [0.08, 0, 0], [0, 0.3, 0.]])
    # bones along x: the elbow bends about z (a hinge), the forearm twist joint turns about x
    return Skeleton(names, parents, off, ("zyx", "zyx", "z", "x", "zx", "", "zyx"))


def test_pivots_to_rotations_puts_pivots_and_keeps_the_rest():
    sk = arm_skeleton()
    rng = np.random.default_rng(5)
    N = 400
    rot = R.from_rotvec(rng.normal(scale=0.5, size=(N, sk.n_joints, 3)))
    rot[:, 2] = R.from_axis_angle(np.array([0, 0, 1.0]), rng.uniform(0.3, 1.5, N))  # elbow hinge
    rot[:, 3] = R.from_axis_angle(np.array([1.0, 0, 0]), rng.uniform(-0.5, 0.5, N))  # forearm twist
    rp = rng.normal(size=(N, 3))
    pos, glob = fk(sk, rot, rp)
    _, piv = chain_indices(sk, ["shoulder", "elbow", "wrist"])
    t = pos[:, piv[-1]] + rng.normal(scale=0.08, size=(N, 3))
    res = fabrik(pos[:, piv], t, max_iter=200, tol=1e-10)
    ok = res.reachable
    for rule in ("swing", "plane"):
        from physaug.kinematics.fabrik import pivot_swings

        new = np.array(rot)
        par = [sk.parents[a] for a in piv[:-1]]
        new[:, piv[:-1]] = pivot_swings(pos[:, piv], glob[:, piv[:-1]], glob[:, par], res.positions, rule=rule)
        osk = ik_skeleton(sk, piv)
        assert osk.rot_orders[2] == "zyx" and osk.rot_orders[3] == "x"  # the elbow pivot, not the twist joint
        p2, g2 = fk(osk, new, rp)
        assert np.abs(p2[:, piv] - res.positions).max() < 1e-9
        assert np.all(np.linalg.norm(p2[ok, piv[-1]] - t[ok], axis=-1) <= res.error[ok] + 1e-9)
        # bone lengths exact, joints off the chain unchanged, locals off the pivots unchanged
        Lb = np.linalg.norm(p2[:, 1:] - p2[:, list(sk.parents[1:])], axis=-1)
        assert np.abs(Lb - np.linalg.norm(sk.offsets[1:], axis=-1)).max() < 1e-12
        assert np.abs(p2[:, [0, 6]] - pos[:, [0, 6]]).max() < 1e-12
        for j in (0, 3, 4, 6):
            assert np.array_equal(new[:, j], rot[:, j])
        if rule == "swing":
            # the chain root's change is a pure swing: its axis is perpendicular to the segment
            D = R.mul(g2[:, 1], R.conj(glob[:, 1]))
            axis = R.to_rotvec(D)
            seg = pos[:, 2] - pos[:, 1]
            big = np.linalg.norm(axis, axis=-1) > 1e-6
            c = np.abs(np.sum(_unit(axis[big]) * _unit(seg[big]), -1))
            assert c.max() < 1e-6
        else:
            # plane rule: the elbow stays a hinge about z
            el = new[:, 2]
            assert np.abs(el[:, 1:3]).max() < 1e-9


def test_pivots_to_rotations_wrapper_and_no_change():
    sk = arm_skeleton()
    rng = np.random.default_rng(6)
    rot = R.from_rotvec(rng.normal(scale=0.4, size=(20, sk.n_joints, 3)))
    pos, glob = fk(sk, rot, np.zeros((20, 3)))
    _, piv = chain_indices(sk, ["shoulder", "elbow", "hand_end"])
    new = pivots_to_rotations(sk, rot, pos, glob, piv, pos[:, piv])
    assert np.all(R.angle_between(new, rot) < 1e-7)


def test_chain_indices_checks_order():
    sk = arm_skeleton()
    with pytest.raises(ValueError, match="not in order"):
        chain_indices(sk, ["shoulder", "wrist", "elbow"])
    with pytest.raises(KeyError):
        chain_indices(sk, ["head", "wrist"])
