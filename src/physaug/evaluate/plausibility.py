"""Physical plausibility of a motion: penetration, floating, foot skating, jerk, angular acceleration.

Pure functions of joint positions (a :class:`~physaug.types.Motion`) and the
floor height, so that kinematic clips, augmented clips and simulated (then
back-mapped) clips are scored by the same code. Heights are along physaug's up
axis (Y). Definitions follow UHC (Luo et al., NeurIPS 2021), PhysDiff (Yuan et
al., ICCV 2023) and GMD (Karunratanakul et al., ICCV 2023), on skeleton joints
instead of body-mesh vertices (docs/humanoid.md has the details):

* **penetration** (PhysDiff *Penetrate*, UHC *Pen*): per frame, the depth of the
  lowest foot point (:func:`foot_points`: toe and toe tip of an ASF skeleton, the ankle too for other
  formats, as the reference judge reads each format) below the floor, ``max(0, floor - min_f y_f)``; mean over
  frames, in mm (``penetration_max_mm``: the worst frame).
* **floating** (PhysDiff *Float*): per frame, the height of the lowest foot point above the floor beyond a
  5-mm tolerance, ``max(0, min_f y_f - floor - 5 mm)``; mean over frames, in mm.
* **floor**: where none is given, the motion's own: the 2nd percentile over frames of its lowest foot point
  (:func:`estimate_floor`).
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
FLOAT_TOLERANCE = 0.005  #: m, heights above the floor within this do not count as floating
FLOOR_PERCENTILE = 2.0  #: the percentile of the per-frame lowest foot point that is a motion's own floor
SKID_SPEED = 0.5  #: m/s (GMD: 2.5 cm per frame at 20 fps)

_FOOT_KEYS = ("ankle_l", "toe_l", "toe_end_l", "ankle_r", "toe_r", "toe_end_r")


def foot_points(skeleton) -> list[int]:
    """The foot joints that are points of the skeleton as its file format draws them (skating, penetration and
    floating are measured on them): for an ASF skeleton the toe and the toe tip (the ends of the foot and toe
    bones; the ankle is the shin's end), for any other format the ankle too (:func:`foot_joints`)."""
    feet = foot_joints(skeleton)
    if (skeleton.meta or {}).get("format") == "asf":
        return [j for k, j in enumerate(feet) if k % 3]
    return feet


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


def floating(positions: np.ndarray, floor: float, tolerance: float = 0.0) -> float:
    """Mean height (mm) of the lowest point above ``floor + tolerance``; positions ``[T, J, 3]``."""
    low = np.asarray(positions)[..., UP_AXIS].min(axis=-1)
    return float((np.maximum(0.0, low - floor - tolerance) * 1000.0).mean())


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


def distinct_points(skeleton) -> list[int]:
    """The joints that are distinct points of the skeleton as its file format draws it (jerk is averaged over
    them): for an ASF skeleton (Acclaim bones: the root and each bone's end) the root and one joint per bone end,
    i.e. no joint at zero offset from its parent and one of the siblings that share an offset; for any other
    format (BVH, npz) every joint."""
    if (skeleton.meta or {}).get("format") != "asf":
        return list(range(skeleton.n_joints))
    keep, seen = [0], set()
    for j in range(1, skeleton.n_joints):
        off = np.asarray(skeleton.offsets[j], dtype=float)
        key = (int(skeleton.parents[j]), tuple(np.round(off, 9)))
        if np.linalg.norm(off) < 1e-9 or key in seen:
            continue
        seen.add(key)
        keep.append(j)
    return keep


def plausibility(motion: Motion, floor: float | None = None, *, feet: Sequence[int] | None = None,
                 contact_height: float = CONTACT_HEIGHT, skid_speed: float = SKID_SPEED,
                 contact: np.ndarray | None = None) -> dict[str, float]:
    """All metrics of ``motion`` above a floor at height ``floor`` (m, physaug Y; None: the motion's own,
    :func:`estimate_floor`). With the default feet these are the reference judge's figures
    (``../shared/tools/judge.py metrics``) of the same motion written to a file.

    Args:
        feet: foot joint indices for skating, penetration and floating (default: :func:`foot_points`).
        contact: optional ``[T, 2]`` contact labels (left, right foot) per frame of ``motion``: adds
            ``skate_contact_mm_per_frame`` (:func:`contact_skating` on the default foot joints).

    Returns:
        ``penetration_mm``, ``penetration_max_mm``, ``floating_mm``, ``skate_mm_per_frame``,
        ``skate_ratio``, ``jerk`` (m/s^3), ``peak_ang_acc`` (rad/s^2), ``fps``, ``frames``
        (and ``skate_contact_mm_per_frame`` with ``contact``).
    """
    pos, _ = fk(motion.skeleton, motion.rotations, motion.root_pos)
    own_feet = foot_joints(motion.skeleton)  # ankle, toe, toe tip: left, then right
    feet = foot_points(motion.skeleton) if feet is None else list(feet)
    if floor is None:
        floor = _own_floor(pos[:, feet])
    if not np.isfinite(floor):
        raise ValidationError(f"plausibility: floor must be finite, got {floor}")
    pen, pen_max = ground_penetration(pos[:, feet], floor)
    sk_mm, sk_ratio = foot_skating(pos[:, feet], motion.fps, floor, contact_height=contact_height,
                                   skid_speed=skid_speed)
    moving = [j for j, o in enumerate(motion.skeleton.rot_orders) if o or j == 0]
    out = {
        "penetration_mm": pen, "penetration_max_mm": pen_max, "floating_mm": floating(pos[:, feet], floor, FLOAT_TOLERANCE),
        "skate_mm_per_frame": sk_mm, "skate_ratio": sk_ratio, "jerk": jerk(pos[:, distinct_points(motion.skeleton)], motion.fps),
        "peak_ang_acc": peak_angular_acceleration(motion.rotations, motion.fps, moving),
        "fps": motion.fps, "frames": motion.n_frames,
    }
    if contact is not None:
        out["skate_contact_mm_per_frame"] = contact_skating(pos[:, own_feet], contact, [0, 0, 0, 1, 1, 1])
    return out


def _own_floor(foot_positions: np.ndarray) -> float:
    return float(np.percentile(np.asarray(foot_positions)[..., UP_AXIS].min(axis=-1), FLOOR_PERCENTILE))


def estimate_floor(motion: Motion) -> float:
    """A clip's own floor (m): the 2nd percentile over frames of its lowest foot point (:func:`foot_points`)."""
    return _own_floor(motion.positions()[:, foot_points(motion.skeleton)])


def global_mpjpe(reference: Motion, motion: Motion) -> np.ndarray:
    """``[T]`` m, per frame of ``reference`` the world-frame distance to ``motion`` averaged over the distinct points
    of ``reference`` (:func:`distinct_points`) that both skeletons have by name, with no alignment; ``motion`` is sampled at the nearest frame to each of
    ``reference``'s frame times, and frames past its end are dropped (the judge's ``compare``)."""
    pts = distinct_points(reference.skeleton)
    names = [reference.skeleton.joint_names[j] for j in pts if reference.skeleton.joint_names[j] in motion.skeleton.joint_names]
    if not names:
        raise ValidationError("global_mpjpe: the two skeletons share no joint name")
    ia = [reference.skeleton.index(n) for n in names]
    ib = [motion.skeleton.index(n) for n in names]
    ta = np.arange(reference.n_frames) / reference.fps
    k = np.clip(np.rint(ta * motion.fps).astype(int), 0, motion.n_frames - 1)
    T = int(min(len(ta), np.searchsorted(ta, (motion.n_frames - 1) / motion.fps + 1e-9)))
    pa, pb = reference.positions()[:T, ia], motion.positions()[k[:T]][:, ib]
    return np.linalg.norm(pa - pb, axis=-1).mean(axis=-1)
