"""Motion debiasing: the correction of a real take debiased by its own bias is the take again (1 mm), the
offset follows the normalised time of a motion of another length (closed form), and the nn debiaser,
trained on real (physics -> take) pairs, lowers the error on a held-out take's correction."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from physaug import rotations as R
from physaug.augment.debias import (Bias, NNDebiasConfig, bias_at, debias, debias_linear, debias_nn,
                                    fit_nn_debiaser, normalised_times)
from physaug.errors import ValidationError
from physaug.io import load_motion

ROOT = Path(__file__).resolve().parents[1]
HDM = ROOT / "data" / "sample" / "hdm05"
SECOND = 121  # one second at 120 Hz


def _clip(name: str, start: int = 0, frames: int = SECOND):
    m = load_motion(HDM / name)
    return m.replace(root_pos=m.root_pos[start:start + frames], rotations=m.rotations[start:start + frames])


@pytest.fixture(scope="module")
def corrections():
    """Real physics corrections (tiny MPC) of one-second clips of three recorded takes."""
    pytest.importorskip("mujoco")
    from physaug.correction import MPCConfig, correct_motion

    cfg = MPCConfig(samples=8, horizon=4, retries=0, fallback=None)
    out = {}
    for key, name, start in (("kick1", "HDM_bd_kickLFront1Reps_001_120.amc", 0),
                             ("kick25", "HDM_tr_kickLFront1Reps_025_120.amc", 0),
                             ("kick2", "HDM_bd_kickLFront1Reps_002_120.amc", 0)):
        m = _clip(name, start)
        c = correct_motion(m, config=cfg, seed=0)
        out[key] = Bias(m, c.motion, key)
    return out


def test_debiasing_the_correction_of_a_take_gives_back_the_take(corrections):
    b = corrections["kick1"]
    take, phys = b.original, b.corrected
    assert phys.n_frames == take.n_frames
    before = np.linalg.norm(phys.positions() - take.positions(), axis=-1).max()
    assert before > 0.02  # the corrector did move it
    back = debias_linear(phys, b)
    err = np.linalg.norm(back.positions() - take.positions(), axis=-1).max()
    assert err < 1e-3
    assert back.meta["debias"] == "linear" and back.meta["debias_source"] == "kick1"
    assert back.n_frames == phys.n_frames and back.fps == phys.fps
    assert debias(phys, "none") is phys


def _synthetic(n: int, fps: float = 30.0):
    """A motion on the sample skeleton: constant pose, root walking along +Z."""
    m = load_motion(HDM / "HDM_bd_kickLFront1Reps_001_120.amc")
    rot = np.broadcast_to(m.rotations[0], (n,) + m.rotations.shape[1:]).copy()
    root = np.stack([np.zeros(n), np.full(n, 0.9), np.arange(n) / fps], axis=1)
    return m.replace(root_pos=root, rotations=rot, fps=fps)


def test_offset_follows_normalised_time_of_another_length():
    """Take and correction of 31 frames whose bias grows linearly in time: root offset c u, a rotation offset
    about +Y of angle k u on every joint. A 13-frame motion gets, at frame i, exactly c u_i and Ry(k u_i)."""
    take = _synthetic(31)
    u = normalised_times(31)
    c = np.array([0.04, -0.02, 0.10])
    k = 0.6
    dq = R.from_axis_angle(np.array([0.0, 1.0, 0.0]), k * u)  # [31, 4]
    # the correction is the take with the bias removed: p_phys = p_orig - c u, R_phys = Ry(-k u) R_orig
    phys = take.replace(root_pos=take.root_pos - c * u[:, None],
                        rotations=R.mul(R.conj(dq)[:, None], take.rotations))
    b = Bias(take, phys, "synthetic")
    other = _synthetic(13)
    rng = np.random.default_rng(0)
    other = other.replace(rotations=R.normalize(other.rotations + 0.1 * rng.standard_normal(other.rotations.shape)))
    out = debias_linear(other, b)
    ui = normalised_times(13)
    np.testing.assert_allclose(out.root_pos, other.root_pos + c * ui[:, None], atol=1e-12)
    want = R.mul(R.from_axis_angle(np.array([0.0, 1.0, 0.0]), k * ui)[:, None], other.rotations)
    assert R.angle_between(out.rotations, want).max() < 1e-7
    dp, _ = bias_at(b, np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(dp, np.outer([0.0, 0.5, 1.0], c), atol=1e-12)


def test_bias_covers_the_common_span_of_a_correction_that_stopped_early():
    take = _synthetic(31)
    phys = take.slice(0, 16)  # fell at frame 15: the bias is read over its 0.5 s
    phys = phys.replace(root_pos=phys.root_pos + np.array([0.0, -0.05, 0.0]))
    b = Bias(take, phys, "early")
    assert b.span == pytest.approx(0.5)
    dp, dq = bias_at(b, np.array([0.0, 1.0]))
    np.testing.assert_allclose(dp, [[0.0, 0.05, 0.0]] * 2, atol=1e-12)
    assert R.angle_between(dq, R.identity(dq.shape[:-1])).max() < 1e-9


def test_bad_input_is_one_clear_error(corrections):
    b = corrections["kick1"]
    other = load_motion(HDM / "HDM_bd_kickLFront1Reps_001_120.amc")
    few = other.replace(skeleton=other.skeleton.replace(joint_names=tuple(f"j{i}" for i in range(38))))
    with pytest.raises(ValidationError, match="joints"):
        debias_linear(few, b)
    with pytest.raises(ValidationError, match="unknown method"):
        debias(b.corrected, "quadratic")
    with pytest.raises(ValidationError, match="no bias"):
        debias(b.corrected, "linear")


def _pos_error(a, b) -> float:
    """Mean joint distance (m) over the frames both motions have (a correction that fell is shorter)."""
    n = min(a.n_frames, b.n_frames)
    return float(np.linalg.norm(a.positions()[:n] - b.positions()[:n], axis=-1).mean())


def test_nn_debiaser_lowers_the_error_on_held_out_pairs(corrections):
    """Trained on the three takes' (correction -> take) frames, the network is applied where a debiaser is used:
    to the physics corrections of IK motions made from those takes, none of which it saw. Their kinematic
    inputs are the oracle: debiased, the corrections are closer to them than undebiased."""
    from physaug.augment import augment, load_spec
    from physaug.correction import MPCConfig, correct_motion

    train = [corrections[k] for k in ("kick1", "kick25", "kick2")]
    cfg = NNDebiasConfig(seed=0)
    d = fit_nn_debiaser(train, cfg)
    assert d.log["loss"][-1] < 0.5 * d.log["loss"][0]
    spec = load_spec(ROOT / "configs" / "ik" / "hdm05_kickLFront1Reps.toml")
    mpc = MPCConfig(samples=8, horizon=4, retries=0, fallback=None)
    none, nn_err = [], []
    for key in ("kick1", "kick2"):
        for r in augment(corrections[key].original, spec, n=2, seed=0):
            phys = correct_motion(r.motion, config=mpc, seed=1).motion
            none.append(_pos_error(phys, r.motion))
            nn_err.append(_pos_error(debias_nn(phys, d), r.motion))
    assert np.mean(nn_err) < np.mean(none), (nn_err, none)
    again = fit_nn_debiaser(train, cfg)  # same seed, same network
    x = corrections["kick2"].corrected
    np.testing.assert_array_equal(debias_nn(x, d).rotations, debias_nn(x, again).rotations)
