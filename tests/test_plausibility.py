"""Plausibility metrics on synthetic motions with known answers."""
from __future__ import annotations

import numpy as np
import pytest

from physaug import rotations as R
from physaug.evaluate.plausibility import (estimate_floor, floating, foot_joints, foot_skating, ground_penetration,
                                           jerk, peak_angular_acceleration, plausibility)


def _translated(motion, root):
    """The motion's first pose, moved rigidly along ``root [T, 3]``."""
    T = root.shape[0]
    rot = np.repeat(motion.rotations[:1], T, axis=0)
    return motion.replace(root_pos=root, rotations=rot)


@pytest.fixture(scope="module")
def still(cmu_walk):
    m = _translated(cmu_walk, np.repeat(cmu_walk.root_pos[:1], 60, axis=0))
    return m, float(m.positions()[..., 1].min())  # floor exactly at the lowest joint


def test_still_pose_is_clean(still):
    m, floor = still
    r = plausibility(m, floor)
    assert r["penetration_mm"] == 0 and r["floating_mm"] == pytest.approx(0, abs=1e-9)
    assert r["skate_mm_per_frame"] == pytest.approx(0, abs=1e-9) and r["skate_ratio"] == 0
    assert r["jerk"] == pytest.approx(0, abs=1e-6) and r["peak_ang_acc"] == pytest.approx(0, abs=1e-6)


def test_floating_and_sinking_known_heights(still):
    m, floor = still
    up = _translated(m, m.root_pos + np.array([0, 0.12, 0]))
    assert plausibility(up, floor)["floating_mm"] == pytest.approx(115.0)  # 120 mm up, 5 mm tolerance
    assert plausibility(up, floor)["penetration_mm"] == 0
    down = _translated(m, m.root_pos - np.array([0, 0.035, 0]))
    r = plausibility(down, floor)
    assert r["penetration_mm"] == pytest.approx(35.0) and r["penetration_max_mm"] == pytest.approx(35.0)
    assert r["floating_mm"] == 0
    # half the frames sunk 2 cm: mean 10 mm, max 20 mm
    root = m.root_pos.copy()
    root[::2, 1] -= 0.02
    pen, mx = ground_penetration(_translated(m, root).positions(), floor)
    assert pen == pytest.approx(10.0) and mx == pytest.approx(20.0)


def test_foot_sliding_known_speed(still):
    m, floor = still
    fps = m.fps
    for v in (0.3, 1.2):  # m/s
        t = np.arange(m.n_frames) / fps
        root = m.root_pos + np.outer(v * t, [1.0, 0.0, 0.0])
        slide = _translated(m, root)
        pos = slide.positions()
        feet = foot_joints(slide.skeleton)
        in_contact = (pos[:, feet, 1] - floor < 0.05).all(axis=0)
        assert in_contact.any()
        mm, ratio = foot_skating(pos[:, feet], fps, floor)
        assert mm == pytest.approx(v / fps * 1000.0)
        assert ratio == (1.0 if v > 0.5 else 0.0)
        # uniform motion has no jerk
        assert jerk(pos, fps) == pytest.approx(0.0, abs=1e-6)


def test_skating_ignores_feet_in_the_air():
    T, fps = 30, 30.0
    p = np.zeros((T, 1, 3))
    p[:, 0, 0] = np.arange(T) * 0.1  # 3 m/s
    p[:, 0, 1] = 0.2  # 20 cm up
    assert foot_skating(p, fps, 0.0) == (0.0, 0.0)
    p[:T // 2, 0, 1] = 0.0  # first half on the floor: 14 contact pairs of 14
    mm, ratio = foot_skating(p, fps, 0.0)
    assert mm == pytest.approx(100.0) and ratio == pytest.approx(14 / 29)


def test_jerk_known_cubic():
    fps = 100.0
    t = np.arange(50) / fps
    a = 2.5
    p = np.zeros((50, 2, 3))
    p[:, 0, 2] = a * t ** 3  # jerk 6a
    assert jerk(p, fps) == pytest.approx(6 * a / 2, rel=1e-6)  # mean over the two joints


def test_peak_angular_acceleration_known():
    fps = 120.0
    t = np.arange(60) / fps
    alpha = 7.0
    ang = 0.5 * alpha * t ** 2
    q = np.repeat(R.identity((1, 2)), 60, axis=0)
    q[:, 1] = R.from_axis_angle(np.array([0, 0, 1.0]), ang)
    assert peak_angular_acceleration(q, fps) == pytest.approx(alpha, rel=1e-6)


def test_real_clip_and_floor(hdm_kick):
    floor = estimate_floor(hdm_kick)
    r = plausibility(hdm_kick, floor)
    assert r["penetration_mm"] < 5 and r["floating_mm"] < 200
    assert 0 <= r["skate_ratio"] <= 1 and r["jerk"] > 0 and r["peak_ang_acc"] > 0


def test_contact_skating_counts_only_labelled_pairs_closed_form():
    """Closed form: a foot joint sliding 3 mm a frame along x while labelled in contact gives 3 mm/frame;
    pairs with the label in one frame only, and the other foot's joints, do not count."""
    from physaug.errors import ValidationError
    from physaug.evaluate.plausibility import contact_skating

    T = 6
    p = np.zeros((T, 2, 3))
    p[:, 0, 0] = 0.003 * np.arange(T)  # left foot joint slides 3 mm a frame
    p[:, 1, 2] = 0.5 * np.arange(T)  # right foot joint moves fast, never labelled
    p[:, :, 1] = np.linspace(0.0, 1.0, T)[:, None]  # vertical motion never counts
    contact = np.zeros((T, 2))
    contact[1:5, 0] = 1.0  # pairs (1,2), (2,3), (3,4) labelled on both ends; (0,1) and (4,5) on one end
    assert contact_skating(p, contact, [0, 1]) == pytest.approx(3.0)
    p[0, 0, 0] = -1.0  # a jump into a half-labelled pair changes nothing
    p[5, 0, 0] = 9.0
    assert contact_skating(p, contact, [0, 1]) == pytest.approx(3.0)
    assert contact_skating(p, np.zeros((T, 2)), [0, 1]) == 0.0
    with pytest.raises(ValidationError):
        contact_skating(p, contact[:-1], [0, 1])


def test_plausibility_reports_contact_skating_when_given_labels(cmu_walk):
    from physaug.evaluate.plausibility import contact_skating, estimate_floor, foot_joints, plausibility

    m = cmu_walk
    floor = estimate_floor(m)
    assert "skate_contact_mm_per_frame" not in plausibility(m, floor)
    contact = np.ones((m.n_frames, 2))
    got = plausibility(m, floor, contact=contact)["skate_contact_mm_per_frame"]
    want = contact_skating(m.positions()[:, foot_joints(m.skeleton)], contact, [0, 0, 0, 1, 1, 1])
    assert got == pytest.approx(want) and got > 0
