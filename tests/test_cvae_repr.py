"""The CVAE representation: shapes, exact round trips, invariances, windows, dof projection."""
from __future__ import annotations

import numpy as np
import pytest

from physaug import rotations as R
from physaug.augment.cvae.representation import (N_ROOT, Normalizer, ReprSpec, crop_or_pad, decode,
                                                 dof_projection_error, encode, matrix_from_6d, project_to_dofs,
                                                 quat_from_6d, quat_to_6d, sliding_windows)
from physaug.kinematics import heading, resample


@pytest.fixture(scope="module")
def kick30(hdm_kick):
    return resample(hdm_kick, 30.0)


@pytest.fixture(scope="module")
def spec(hdm_kick):
    return ReprSpec.for_skeleton(hdm_kick.skeleton, 30.0, 64)


def _random_quats(rng, n):
    return R.normalize(rng.normal(size=(n, 4)))


def test_spec_models_the_joints_with_dofs(hdm_kick, spec):
    sk = hdm_kick.skeleton
    assert spec.joint_names[0] == sk.joint_names[0]
    assert set(spec.joint_names[1:]) == {n for j, n in enumerate(sk.joint_names) if j and sk.rot_orders[j]}
    assert spec.n_joints == 29 and spec.n_features == N_ROOT + 6 * 29 == 178
    assert ReprSpec.from_dict(spec.to_dict()) == spec


def test_6d_round_trip_and_gram_schmidt():
    rng = np.random.default_rng(0)
    q = _random_quats(rng, 500)
    assert np.max(R.angle_between(quat_from_6d(quat_to_6d(q)), q)) < 1e-6  # arccos precision
    assert np.allclose(R.to_matrix(quat_from_6d(quat_to_6d(q))), R.to_matrix(q), atol=1e-12)
    # Gram-Schmidt of any (non-degenerate) 6-D vector: a proper rotation
    m = matrix_from_6d(rng.normal(size=(500, 6)))
    assert np.allclose(m @ np.swapaxes(m, -1, -2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(m), 1.0)
    # and it keeps the first column's direction
    d6 = rng.normal(size=(50, 6))
    m = matrix_from_6d(d6)
    assert np.allclose(m[:, :, 0], d6[:, :3] / np.linalg.norm(d6[:, :3], axis=-1, keepdims=True))


def test_encode_shape_and_resampling(hdm_kick, kick30, spec):
    f = encode(hdm_kick, spec)  # resampled to 30 Hz inside
    assert f.shape == (kick30.n_frames, spec.n_features)
    assert np.allclose(f, encode(kick30, spec))
    assert np.all(np.isfinite(f))


def test_round_trip_is_exact(kick30, spec):
    f = encode(kick30, spec)
    h0 = float(heading(kick30.skeleton, kick30.rotations[0, 0]))
    m = decode(f, spec, kick30.skeleton, start_xz=kick30.root_pos[0, [0, 2]], start_heading=h0)
    assert m.n_frames == kick30.n_frames and m.fps == 30.0
    assert np.max(np.abs(m.positions() - kick30.positions())) < 1e-9
    assert np.max(R.angle_between(m.rotations, kick30.rotations)) < 1e-6
    assert np.allclose(encode(m, spec), f, atol=1e-9)


def test_features_do_not_depend_on_start_position_and_heading(kick30, spec):
    """Turning and moving the whole motion about the vertical leaves the features unchanged."""
    turn = R.from_axis_angle(np.array([0.0, 1.0, 0.0]), 1.1)
    rot = kick30.rotations.copy()
    rot[:, 0] = R.mul(turn, rot[:, 0])
    root = R.apply(turn, kick30.root_pos) + np.array([3.0, 0.0, -2.0])
    moved = kick30.replace(root_pos=root, rotations=rot)
    assert np.allclose(encode(moved, spec), encode(kick30, spec), atol=1e-9)


def test_decode_onto_another_actor(kick30, spec, sample_dir):
    """Rotations transfer to another HDM05 skeleton; the root path is the same."""
    from physaug.io import load_asf

    tr = load_asf(sample_dir / "hdm05" / "HDM_tr.asf")
    f = encode(kick30, spec)
    a = decode(f, spec, kick30.skeleton)
    b = decode(f, spec, tr)
    assert np.allclose(a.root_pos, b.root_pos)
    assert np.max(R.angle_between(a.rotations, b.rotations)) < 1e-6
    assert not np.allclose(a.positions(), b.positions())  # other bone lengths


def test_windows_crop_and_pad(kick30, spec):
    f = encode(kick30, spec)
    T = f.shape[0]
    rng = np.random.default_rng(1)
    w = crop_or_pad(f, T - 5, rng)
    assert w.shape == (T - 5, spec.n_features)
    long = crop_or_pad(f, T + 20, start=7)
    assert long.shape == (T + 20, spec.n_features)
    assert np.allclose(long[7:7 + T - 1], f[:-1])
    assert np.allclose(long[:7, 3:], f[0, 3:]) and np.allclose(long[7 + T:, 3:], f[-1, 3:])
    # decoded: the held frames stand still
    m = decode(long, spec, kick30.skeleton)
    assert np.allclose(m.root_pos[:8], m.root_pos[0]) and np.allclose(m.root_pos[7 + T - 1:], m.root_pos[-1])
    # and the real part moves as the clip does
    assert np.allclose(np.diff(m.root_pos[7:7 + T], axis=0)[:, 1], np.diff(kick30.root_pos[:, 1]))
    sw = sliding_windows(f, 16, 8)
    assert sw.shape[1:] == (16, spec.n_features)
    assert np.allclose(sw[-1], f[-16:]) and np.allclose(sw[0], f[:16])


def test_projection_onto_dofs(hdm_kick):
    sk = hdm_kick.skeleton
    # rotations read from an AMC already lie on the dofs
    assert dof_projection_error(sk, hdm_kick.rotations)["max"] < 1e-6
    rng = np.random.default_rng(2)
    q = R.normalize(hdm_kick.rotations[:20] + 0.2 * rng.normal(size=hdm_kick.rotations[:20].shape))
    p = project_to_dofs(sk, q)
    assert np.max(R.angle_between(project_to_dofs(sk, p), p)) < 1e-6  # idempotent
    knee = sk.index("ltibia")  # dof rx only: a hinge about the joint's x axis
    axis = R.apply(sk.axes[knee], np.array([1.0, 0.0, 0.0]))
    v = R.to_rotvec(p[:, knee])
    assert np.allclose(np.cross(v, axis), 0.0, atol=1e-9)
    three = [j for j, o in enumerate(sk.rot_orders) if len(o) == 3]
    assert np.max(R.angle_between(p[:, three], q[:, three])) < 1e-6
    assert dof_projection_error(sk, q)["mean"] > 1e-3


def test_decoded_motion_survives_amc(kick30, spec, tmp_path):
    from physaug.io import load_motion, save_motion

    f = encode(kick30, spec)
    rng = np.random.default_rng(3)
    m = decode(f + 0.05 * rng.normal(size=f.shape), spec, kick30.skeleton)  # off the data: dofs projected
    save_motion(m, tmp_path / "x.amc")
    back = load_motion(tmp_path / "x.amc", fps=30.0)
    assert np.max(np.abs(back.positions() - m.positions())) < 1e-5


def test_normalizer_round_trip():
    rng = np.random.default_rng(4)
    xs = [rng.normal(3.0, 2.0, size=(50, 5)), rng.normal(3.0, 2.0, size=(30, 5))]
    xs[0][:, 4] = 1.0
    xs[1][:, 4] = 1.0  # constant feature: std floored
    n = Normalizer.fit(xs)
    assert n.std[4] == pytest.approx(n.eps)
    z = n(np.concatenate(xs))
    assert np.allclose(z[:, :4].mean(0), 0, atol=1e-9) and np.allclose(z[:, :4].std(0), 1, atol=1e-9)
    assert np.allclose(n.inverse(z), np.concatenate(xs))
    assert np.allclose(Normalizer.from_dict(n.to_dict()).mean, n.mean)


# ---------------------------------------------------------------------------
# the torch projection the discriminators see (augment.cvae.manifold)
# ---------------------------------------------------------------------------
def _projector_case(hdm_kick, kick30, spec, noise, seed=5):
    import torch

    from physaug.augment.cvae.manifold import FeatureProjector

    f = crop_or_pad(encode(kick30, spec), spec.length)
    norm = Normalizer.fit([encode(kick30, spec)])
    rng = np.random.default_rng(seed)
    raw = f[None] + noise * rng.normal(size=(3,) + f.shape)  # off the manifold, as a decoder's output is
    proj = FeatureProjector(spec, hdm_kick.skeleton, norm)
    x = torch.tensor(norm(raw), dtype=torch.float32)
    return proj, norm, raw, x


def test_projector_equals_decoding_then_encoding(hdm_kick, kick30, spec):
    """Oracle: what ``encode(decode(f))`` (numpy, float64) gives, frame for frame, except the last
    frame's root channels, which ``encode`` repeats from the frame before at a clip's end."""
    proj, norm, raw, x = _projector_case(hdm_kick, kick30, spec, 0.08)
    got = norm.inverse(proj(x).double().numpy())
    for g, r in zip(got, raw):
        ref = encode(decode(r, spec, hdm_kick.skeleton), spec)
        assert np.max(np.abs(g[:, N_ROOT:] - ref[:, N_ROOT:])) < 2e-5
        assert np.max(np.abs(g[:-1, :N_ROOT] - ref[:-1, :N_ROOT])) < 2e-4
    assert np.max(np.abs(got - raw)) > 0.05  # the noise was projected away, not passed through


def test_projector_keeps_encoded_windows_and_is_idempotent(hdm_kick, kick30, spec):
    import torch

    proj, norm, raw, x = _projector_case(hdm_kick, kick30, spec, 0.08)
    real = torch.tensor(norm(crop_or_pad(encode(kick30, spec), spec.length))[None], dtype=torch.float32)
    assert float((proj(real) - real).abs().max()) < 1e-4  # a real window is on the manifold already
    once = proj(x)
    assert float((proj(once) - once).abs().max()) < 1e-4
    x.requires_grad_(True)
    (proj(x) ** 2).sum().backward()
    assert bool(torch.isfinite(x.grad).all()) and float(x.grad.abs().sum()) > 0
