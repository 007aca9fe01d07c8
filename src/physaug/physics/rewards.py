"""The imitation reward of MotionAug (Maeda & Ukita, CVPR 2022, eqs. 14-17), as pure functions.

    r   = w_p r_p + w_v r_v + w_c r_c                       (14)   w = (0.6, 0.2, 0.2)
    r_p = exp(-2   * sum_j angle(q_j (-) q^_j)^2)           (15)   pose
    r_v = exp(-0.1 * sum_j |w_j - w^_j|^2)                  (16)   joint angular velocities
    r_c = exp(-10  * |c - c^|^2)                            (17)   centre of mass

``q (-) q^`` is the quaternion difference ``conj(q^) q``; its angle is the
geodesic angle in [0, pi]. Sums run over the 15 ball joints plus the root
orientation (as DeepMimic does). Every function broadcasts over leading axes
(a batch of environments) and returns ``(total, terms)`` where ``terms`` holds
each factor (``pose``, ``vel``, ``com``) and each squared error
(``pose_err``, ``vel_err``: the sums over joints, whichever reading; ``com_err``).

Two readings of the joint sums (``joints``):

* ``"sum"`` (the default): the formula as printed, a plain sum over the K = 16 joints;
* ``"mean"``: the code the paper builds on. DeepMimic's ``cSceneImitate::CalcJointWeights`` divides its
  per-joint weights by their sum, and ``CalcRewardImitate`` (also MotionAug's ``cSceneAug``) adds
  ``w_j * err_j``, so its pose and velocity errors are weighted means over joints. Here the weights are equal:
  the sums divided by K. MotionAug's 0.7 threshold is on that normalised reward.
"""
from __future__ import annotations

from typing import Mapping

import numpy as np

WEIGHTS = (0.6, 0.2, 0.2)  #: (pose, velocity, CoM)
SCALES = (2.0, 0.1, 10.0)  #: exponent scales (pose, velocity, CoM)
JOINT_READINGS = ("sum", "mean")  #: how the pose and velocity errors run over the joints (module doc)


def check_joints(joints: str) -> str:
    """``joints`` if it names a reading of :data:`JOINT_READINGS`, else a ValidationError."""
    if joints not in JOINT_READINGS:
        from physaug.errors import ValidationError

        raise ValidationError(f"reward joints must be one of {JOINT_READINGS}, got {joints!r}")
    return joints


def _factors(pose_err, vel_err, com_err, n_joints: int, joints: str, scales):
    """The pose, velocity and CoM factors (eqs. 15-17) from the errors, in the ``joints`` reading."""
    div = float(n_joints) if check_joints(joints) == "mean" else 1.0
    return (np.exp(-scales[0] * np.asarray(pose_err) / div), np.exp(-scales[1] * np.asarray(vel_err) / div),
            np.exp(-scales[2] * np.asarray(com_err)))


def reward_from_errors(pose_err, vel_err, com_err, n_joints: int, *, joints: str = "sum", weights=WEIGHTS,
                       scales=SCALES) -> np.ndarray:
    """Eq. 14 from the joint sums of squared errors (``pose_err``, ``vel_err``, over ``n_joints`` joints) and the
    CoM's squared error, in the ``joints`` reading."""
    rp, rv, rc = _factors(pose_err, vel_err, com_err, n_joints, joints, scales)
    return weights[0] * rp + weights[1] * rv + weights[2] * rc


def quat_angle_sq(q: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    """Squared geodesic angle (rad^2) between unit quaternions ``[..., 4]``."""
    q = np.asarray(q, dtype=float)
    r = np.asarray(q_ref, dtype=float)
    # difference conj(r) q, computed componentwise; angle = 2 atan2(|xyz|, |w|) (accurate near 0 and pi)
    w = np.abs(np.sum(q * r, axis=-1))
    rw, rx, ry, rz = r[..., 0], r[..., 1], r[..., 2], r[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    x = rw * qx - rx * qw - ry * qz + rz * qy
    y = rw * qy + rx * qz - ry * qw - rz * qx
    z = rw * qz - rx * qy + ry * qx - rz * qw
    ang = 2.0 * np.arctan2(np.sqrt(x * x + y * y + z * z), w)
    return ang * ang


def pose_error(quats: np.ndarray, ref_quats: np.ndarray) -> np.ndarray:
    """``[...]`` sum over joints of squared quaternion-difference angles; inputs ``[..., K, 4]``."""
    return quat_angle_sq(quats, ref_quats).sum(axis=-1)


def velocity_error(angvel: np.ndarray, ref_angvel: np.ndarray) -> np.ndarray:
    """``[...]`` sum over joints of squared angular-velocity differences; inputs ``[..., K, 3]``."""
    d = np.asarray(angvel) - np.asarray(ref_angvel)
    return np.sum(d * d, axis=(-2, -1))


def com_error(com: np.ndarray, ref_com: np.ndarray) -> np.ndarray:
    """``[...]`` squared distance between centres of mass ``[..., 3]``."""
    d = np.asarray(com) - np.asarray(ref_com)
    return np.sum(d * d, axis=-1)


def imitation_reward(quats, ref_quats, angvel, ref_angvel, com, ref_com, *, weights=WEIGHTS,
                     scales=SCALES, joints: str = "sum") -> tuple[np.ndarray, Mapping[str, np.ndarray]]:
    """Eqs. 14-17 from joint quaternions ``[..., K, 4]``, angular velocities ``[..., K, 3]`` and CoMs ``[..., 3]``,
    with the joint errors read as ``joints`` (module doc)."""
    ep = pose_error(quats, ref_quats)
    ev = velocity_error(angvel, ref_angvel)
    ec = com_error(com, ref_com)
    rp, rv, rc = _factors(ep, ev, ec, np.shape(quats)[-2], joints, scales)
    total = weights[0] * rp + weights[1] * rv + weights[2] * rc
    return total, {"pose": rp, "vel": rv, "com": rc, "pose_err": ep, "vel_err": ev, "com_err": ec}


HUMANOID_JOINTS = 16  #: the humanoid's joints in the reward: the root orientation and the 15 ball joints


def split_state(qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Humanoid ``qpos [..., 67]``, ``qvel [..., 51]`` -> quaternions ``[..., 16, 4]`` (root, then the 15
    ball joints) and angular velocities ``[..., 16, 3]`` (root body frame, then joint frames)."""
    qpos = np.asarray(qpos)
    qvel = np.asarray(qvel)
    lead = qpos.shape[:-1]
    quats = qpos[..., 3:].reshape(lead + (HUMANOID_JOINTS, 4))
    angvel = qvel[..., 3:].reshape(lead + (HUMANOID_JOINTS, 3))
    return quats, angvel


def humanoid_reward(qpos, qvel, com, ref_qpos, ref_qvel, ref_com, **kw) -> tuple[np.ndarray, Mapping[str, np.ndarray]]:
    """:func:`imitation_reward` from humanoid states (see :func:`split_state`)."""
    q, w = split_state(qpos, qvel)
    rq, rw = split_state(ref_qpos, ref_qvel)
    return imitation_reward(q, rq, w, rw, com, ref_com, **kw)
