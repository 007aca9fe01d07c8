"""Physical plausibility of a motion: penetration, floating, foot skating, jerk, angular acceleration.

Pure functions of joint positions (a :class:`~physaug.types.Motion`) and the
floor height, so that kinematic clips, augmented clips and simulated (then
back-mapped) clips are scored by the same code. Heights are along physaug's up
axis (Y). Definitions follow UHC (Luo et al., NeurIPS 2021), PhysDiff (Yuan et
al., ICCV 2023) and GMD (Karunratanakul et al., ICCV 2023), on skeleton joints
instead of body-mesh vertices (docs/humanoid.md has the details):

* **penetration** (PhysDiff *Penetrate*, UHC *Pen*): per frame, the depth of the
  lowest joint below the floor, ``max(0, floor - min_j y_j)``; mean over frames,
  in mm (``penetration_max_mm``: the worst frame).
* **floating** (PhysDiff *Float*): per frame, the height of the lowest joint
  above the floor, ``max(0, min_j y_j - floor)``; mean over frames, in mm.
* **foot skating** (UHC/PhysDiff *Skate*): over the foot joints (ankle, toe,
  toe tip) and adjacent frame pairs in which the joint is within
  ``contact_height`` (5 cm, as GMD) of the floor in both frames, the mean
  horizontal displacement, in mm per frame. **Skating ratio** (GMD): the
  fraction of frame pairs in which some foot joint in contact moves
  horizontally faster than ``skid_speed`` (0.5 m/s = GMD's 2.5 cm per frame at
  20 fps).
* **skating on contacts** (when contact labels are given): over each foot's joints (ankle, toe, toe tip)
  and adjacent frame pairs in which *the labels* (e.g. the physics reference's contact weights) have that foot
  in contact in both frames, the mean horizontal displacement, in mm per frame. No height test: an input and
  its corrected version are scored on the same frames and joints (the height test above selects different
  joints when two skeletons' feet sit at different heights above their floors).
* **jerk**: mean over frames and joints of ``|d^3 p / dt^3|`` (m/s^3, third
  finite differences of global joint positions).
* **peak angular acceleration**: the largest ``|d omega / dt|`` (rad/s^2) over
  frames and joints, ``omega`` the local (relative to parent) angular velocity.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from physaug.conventions import UP_AXIS
from physaug.errors import ValidationError
from physaug.kinematics.fk import angular_velocity, fk
from physaug.types import Motion

CONTACT_HEIGHT = 0.05  #: m (GMD)
SKID_SPEED = 0.5  #: m/s (GMD: 2.5 cm per frame at 20 fps)

_FOOT_KEYS = ("ankle_l", "toe_l", "toe_end_l", "ankle_r", "toe_r", "toe_end_r")


def foot_joints(skeleton) -> list[int]:
    """Indices of the ankle, toe and toe-tip joints (via :mod:`physaug.humanoid.mapping`'s name tables)."""
    from physaug.humanoid.mapping import detect_convention

    conv = detect_convention(skeleton)
    return [skeleton.index(conv.keypoints[k]) for k in _FOOT_KEYS]


def ground_penetration(positions: np.ndarray, floor: float) -> tuple[float, float]:
    """``(mean, max)`` depth (mm) of the lowest joint below ``floor``; positions ``[T, J, 3]``."""
    low = np.asarray(positions)[..., UP_AXIS].min(axis=-1)
    d = np.maximum(0.0, floor - low) * 1000.0
    return float(d.mean()), float(d.max())


def floating(positions: np.ndarray, floor: float) -> float:
    """Mean height (mm) of the lowest joint above ``floor``; positions ``[T, J, 3]``."""
    low = np.asarray(positions)[..., UP_AXIS].min(axis=-1)
    return float((np.maximum(0.0, low - floor) * 1000.0).mean())


def foot_skating(foot_positions: np.ndarray, fps: float, floor: float, *, contact_height: float = CONTACT_HEIGHT,
                 skid_speed: float = SKID_SPEED) -> tuple[float, float]:
    """``(mm per frame, skating ratio)`` of foot joints ``[T, F, 3]`` (see the module docstring)."""
    p = np.asarray(foot_positions, dtype=float)
    if p.shape[0] < 2:
        return 0.0, 0.0
    h = p[..., UP_AXIS] - floor
    contact = h < contact_height
    both = contact[1:] & contact[:-1]  # [T-1, F]
    horiz = [a for a in range(3) if a != UP_AXIS]
    disp = np.linalg.norm(p[1:, :, horiz] - p[:-1, :, horiz], axis=-1)  # m per frame
    mm = float(disp[both].mean() * 1000.0) if both.any() else 0.0
    skid = both & (disp > skid_speed / fps)
    ratio = float(skid.any(axis=-1).mean())
    return mm, ratio


def contact_skating(foot_positions: np.ndarray, contact: np.ndarray, side: Sequence[int]) -> float:
    """Mean horizontal displacement (mm per frame) of foot joints ``[T, F, 3]`` over the frame pairs in which
    their foot is labelled in contact (``contact [T, S]`` >= 0.5 in both frames; joint ``f`` belongs to foot
    ``side[f]``); 0 when no pair is labelled."""
    p = np.asarray(foot_positions, dtype=float)
    c = np.asarray(contact, dtype=float)
    if c.ndim != 2 or c.shape[0] != p.shape[0]:
        raise ValidationError(f"contact_skating: contact shape {c.shape} does not match {p.shape[0]} frames")
    if p.shape[0] < 2:
        return 0.0
    on = c >= 0.5
    both = (on[1:] & on[:-1])[:, list(side)]  # [T-1, F]
    horiz = [a for a in range(3) if a != UP_AXIS]
    disp = np.linalg.norm(p[1:, :, horiz] - p[:-1, :, horiz], axis=-1)
    return float(disp[both].mean() * 1000.0) if both.any() else 0.0


def jerk(positions: np.ndarray, fps: float) -> float:
    """Mean ``|d^3 p/dt^3|`` (m/s^3) over frames and joints; positions ``[T, J, 3]``."""
    p = np.asarray(positions, dtype=float)
    if p.shape[0] < 4:
        return 0.0
    j = np.diff(p, n=3, axis=0) * fps ** 3
    return float(np.linalg.norm(j, axis=-1).mean())


def peak_angular_acceleration(rotations: np.ndarray, fps: float, joints: Sequence[int] | None = None) -> float:
    """Largest ``|d omega/dt|`` (rad/s^2) over frames and joints; local rotations ``[T, J, 4]``.

    ``omega_t = log(q_{t+1} conj(q_t)) fps``; the acceleration is its forward
    difference. The root (joint 0) is included."""
    q = np.asarray(rotations, dtype=float)
    if q.shape[0] < 3:
        return 0.0
    w = angular_velocity(q, fps)[:-1]  # drop the repeated last frame
    a = np.diff(w, axis=0) * fps
    n = np.linalg.norm(a, axis=-1)
    if joints is not None:
        n = n[:, list(joints)]
    return float(n.max())


def plausibility(motion: Motion, floor: float, *, feet: Sequence[int] | None = None,
                 contact_height: float = CONTACT_HEIGHT, skid_speed: float = SKID_SPEED,
                 contact: np.ndarray | None = None) -> dict[str, float]:
    """All metrics of ``motion`` above a floor at height ``floor`` (m, physaug Y).

    Args:
        feet: foot joint indices for skating (default: :func:`foot_joints`).
        contact: optional ``[T, 2]`` contact labels (left, right foot) per frame of ``motion``: adds
            ``skate_contact_mm_per_frame`` (:func:`contact_skating` on the default foot joints).

    Returns:
        ``penetration_mm``, ``penetration_max_mm``, ``floating_mm``, ``skate_mm_per_frame``,
        ``skate_ratio``, ``jerk`` (m/s^3), ``peak_ang_acc`` (rad/s^2), ``fps``, ``frames``
        (and ``skate_contact_mm_per_frame`` with ``contact``).
    """
    if not np.isfinite(floor):
        raise ValidationError(f"plausibility: floor must be finite, got {floor}")
    pos, _ = fk(motion.skeleton, motion.rotations, motion.root_pos)
    own_feet = foot_joints(motion.skeleton)  # ankle, toe, toe tip: left, then right
    feet = own_feet if feet is None else list(feet)
    pen, pen_max = ground_penetration(pos, floor)
    sk_mm, sk_ratio = foot_skating(pos[:, feet], motion.fps, floor, contact_height=contact_height,
                                   skid_speed=skid_speed)
    moving = [j for j, o in enumerate(motion.skeleton.rot_orders) if o or j == 0]
    out = {
        "penetration_mm": pen, "penetration_max_mm": pen_max, "floating_mm": floating(pos, floor),
        "skate_mm_per_frame": sk_mm, "skate_ratio": sk_ratio, "jerk": jerk(pos, motion.fps),
        "peak_ang_acc": peak_angular_acceleration(motion.rotations, motion.fps, moving),
        "fps": motion.fps, "frames": motion.n_frames,
    }
    if contact is not None:
        out["skate_contact_mm_per_frame"] = contact_skating(pos[:, own_feet], contact, [0, 0, 0, 1, 1, 1])
    return out


def estimate_floor(motion: Motion, q: float = 1.0) -> float:
    """Floor of a kinematic clip: the ``q``-th percentile of each frame's lowest joint height (m)."""
    from physaug.kinematics.fk import floor_height

    return floor_height(motion.positions(), q)
