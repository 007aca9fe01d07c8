"""The paper's reward (eqs. 14-17) against hand-computed cases."""
from __future__ import annotations

import numpy as np
import pytest

from physaug import rotations as R
from physaug.errors import ValidationError
from physaug.physics.rewards import (com_error, humanoid_reward, imitation_reward, pose_error, quat_angle_sq,
                                     reward_from_errors, velocity_error)


def test_perfect_tracking_gives_one():
    q = R.normalize(np.random.default_rng(0).normal(size=(16, 4)))
    w = np.random.default_rng(1).normal(size=(16, 3))
    c = np.array([0.1, 0.2, 0.9])
    total, t = imitation_reward(q, q, w, w, c, c)
    assert total == pytest.approx(1.0)
    assert t["pose"] == t["vel"] == t["com"] == pytest.approx(1.0)


def test_hand_computed_case():
    # two joints: one turned 0.3 rad about x, one 0.4 rad about z (and sign-flipped: same rotation)
    ref = R.identity((2,))
    q = np.stack([R.from_axis_angle(np.array([1.0, 0, 0]), 0.3), -R.from_axis_angle(np.array([0, 0, 1.0]), 0.4)])
    assert pose_error(q, ref) == pytest.approx(0.3 ** 2 + 0.4 ** 2)
    w_ref = np.zeros((2, 3))
    w = np.array([[1.0, 2.0, 0.0], [0.0, 0.0, 3.0]])  # |dw|^2 = 1 + 4 + 9 = 14
    c_ref = np.zeros(3)
    c = np.array([0.1, 0.0, 0.2])  # |dc|^2 = 0.05
    total, t = imitation_reward(q, ref, w, w_ref, c, c_ref)
    rp, rv, rc = np.exp(-2 * 0.25), np.exp(-0.1 * 14), np.exp(-10 * 0.05)
    assert t["pose"] == pytest.approx(rp)
    assert t["vel"] == pytest.approx(rv)
    assert t["com"] == pytest.approx(rc)
    assert t["pose_err"] == pytest.approx(0.25) and t["vel_err"] == pytest.approx(14) and t["com_err"] == pytest.approx(0.05)
    assert total == pytest.approx(0.6 * rp + 0.2 * rv + 0.2 * rc)


def test_pi_rotation_and_weights():
    q = R.from_axis_angle(np.array([0, 1.0, 0]), np.pi)
    assert quat_angle_sq(q, R.identity()) == pytest.approx(np.pi ** 2)
    total, t = imitation_reward(q[None], R.identity((1,)), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(3), np.zeros(3),
                                weights=(1.0, 0.0, 0.0), scales=(1.0, 0.1, 10.0))
    assert total == pytest.approx(np.exp(-np.pi ** 2))


def test_batched_and_state_split():
    rng = np.random.default_rng(2)
    qpos = rng.normal(size=(5, 67))
    qpos[:, 3:] = R.normalize(qpos[:, 3:].reshape(5, 16, 4)).reshape(5, 64)
    qvel = rng.normal(size=(5, 51))
    com = rng.normal(size=(5, 3))
    ref_q, ref_v, ref_c = qpos[::-1].copy(), qvel[::-1].copy(), com[::-1].copy()
    total, t = humanoid_reward(qpos, qvel, com, ref_q, ref_v, ref_c)
    assert total.shape == (5,)
    for i in range(5):
        # one by one with explicit loops (slow oracle)
        ep = sum((2 * np.arccos(min(1.0, abs(float(np.dot(qpos[i, 3 + 4 * j:7 + 4 * j], ref_q[i, 3 + 4 * j:7 + 4 * j])))))) ** 2
                 for j in range(16))
        ev = sum(float(np.sum((qvel[i, 3 + 3 * j:6 + 3 * j] - ref_v[i, 3 + 3 * j:6 + 3 * j]) ** 2)) for j in range(16))
        ec = float(np.sum((com[i] - ref_c[i]) ** 2))
        assert t["pose_err"][i] == pytest.approx(ep)
        assert t["vel_err"][i] == pytest.approx(ev)
        assert t["com_err"][i] == pytest.approx(ec)
        assert total[i] == pytest.approx(0.6 * np.exp(-2 * ep) + 0.2 * np.exp(-0.1 * ev) + 0.2 * np.exp(-10 * ec))
    assert velocity_error(qvel[:, 3:].reshape(5, 16, 3), qvel[:, 3:].reshape(5, 16, 3)).max() == 0
    assert com_error(com, com).max() == 0


def test_mean_reading_divides_the_joint_sums_by_the_joint_count():
    # the hand-computed case of two joints read as DeepMimic's code does: errors averaged over the joints
    ref = R.identity((2,))
    q = np.stack([R.from_axis_angle(np.array([1.0, 0, 0]), 0.3), R.from_axis_angle(np.array([0, 0, 1.0]), 0.4)])
    w = np.array([[1.0, 2.0, 0.0], [0.0, 0.0, 3.0]])
    c = np.array([0.1, 0.0, 0.2])
    total, t = imitation_reward(q, ref, w, np.zeros((2, 3)), c, np.zeros(3), joints="mean")
    rp, rv, rc = np.exp(-2 * 0.25 / 2), np.exp(-0.1 * 14 / 2), np.exp(-10 * 0.05)
    assert t["pose"] == pytest.approx(rp) and t["vel"] == pytest.approx(rv) and t["com"] == pytest.approx(rc)
    assert t["pose_err"] == pytest.approx(0.25) and t["vel_err"] == pytest.approx(14)  # the sums, in either reading
    assert total == pytest.approx(0.6 * rp + 0.2 * rv + 0.2 * rc)
    for j in ("sum", "mean"):
        tot, tt = imitation_reward(q, ref, w, np.zeros((2, 3)), c, np.zeros(3), joints=j)
        assert reward_from_errors(tt["pose_err"], tt["vel_err"], tt["com_err"], 2, joints=j) == pytest.approx(tot)
    # the default is the formula as printed, bit for bit
    assert imitation_reward(q, ref, w, np.zeros((2, 3)), c, np.zeros(3))[0] == \
        imitation_reward(q, ref, w, np.zeros((2, 3)), c, np.zeros(3), joints="sum")[0]
    with pytest.raises(ValidationError, match="reward joints must be one of"):
        imitation_reward(q, ref, w, np.zeros((2, 3)), c, np.zeros(3), joints="avg")
    with pytest.raises(ValidationError, match="'weighted'"):
        reward_from_errors(0.0, 0.0, 0.0, 16, joints="weighted")
