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
(``pose_err``, ``vel_err``, ``com_err``).
"""
from __future__ import annotations

from typing import Mapping

import numpy as np

WEIGHTS = (0.6, 0.2, 0.2)  #: (pose, velocity, CoM)
SCALES = (2.0, 0.1, 10.0)  #: exponent scales (pose, velocity, CoM)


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
                     scales=SCALES) -> tuple[np.ndarray, Mapping[str, np.ndarray]]:
    """Eqs. 14-17 from joint quaternions ``[..., K, 4]``, angular velocities ``[..., K, 3]`` and CoMs ``[..., 3]``."""
    ep = pose_error(quats, ref_quats)
    ev = velocity_error(angvel, ref_angvel)
    ec = com_error(com, ref_com)
    rp = np.exp(-scales[0] * ep)
    rv = np.exp(-scales[1] * ev)
    rc = np.exp(-scales[2] * ec)
    total = weights[0] * rp + weights[1] * rv + weights[2] * rc
    return total, {"pose": rp, "vel": rv, "com": rc, "pose_err": ep, "vel_err": ev, "com_err": ec}


def split_state(qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Humanoid ``qpos [..., 67]``, ``qvel [..., 51]`` -> quaternions ``[..., 16, 4]`` (root, then the 15
    ball joints) and angular velocities ``[..., 16, 3]`` (root body frame, then joint frames)."""
    qpos = np.asarray(qpos)
    qvel = np.asarray(qvel)
    lead = qpos.shape[:-1]
    quats = qpos[..., 3:].reshape(lead + (16, 4))
    angvel = qvel[..., 3:].reshape(lead + (16, 3))
    return quats, angvel


def humanoid_reward(qpos, qvel, com, ref_qpos, ref_qvel, ref_com, **kw) -> tuple[np.ndarray, Mapping[str, np.ndarray]]:
    """:func:`imitation_reward` from humanoid states (see :func:`split_state`)."""
    q, w = split_state(qpos, qvel)
    rq, rw = split_state(ref_qpos, ref_qvel)
    return imitation_reward(q, rq, w, rw, com, ref_com, **kw)
