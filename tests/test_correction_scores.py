"""Scores of a physics correction (physaug.evaluate.correction) against closed forms and the plausibility
metrics themselves."""
from __future__ import annotations

import numpy as np
import pytest

from physaug.evaluate.correction import CorrectionScores, root_aligned_error, score_correction
from physaug.evaluate.plausibility import estimate_floor, plausibility
from physaug.io import load_motion


def test_root_aligned_error_ignores_the_roots_offset_and_averages_the_bodies():
    rng = np.random.default_rng(0)
    ref = rng.normal(size=(5, 16, 3))
    moved = ref + rng.normal(size=(5, 1, 3))  # each frame shifted as a whole: no error once the roots align
    np.testing.assert_allclose(root_aligned_error(moved, ref), 0.0, atol=1e-12)
    one = moved.copy()
    one[:, 7] += [0.0, 0.3, 0.4]  # one body of 16 off by 0.5 m
    np.testing.assert_allclose(root_aligned_error(one, ref), 0.5 / 16, atol=1e-12)
    np.testing.assert_allclose(root_aligned_error(one[:3], ref), 0.5 / 16, atol=1e-12)  # the first frames only


def test_score_correction_is_the_judge_figures_of_each_motion_on_its_own_floor(sample_dir):
    """Each motion is scored at its own frame rate on its own floor (the judge's reading): a corrected motion that
    is the input moved 2 cm up scores as the input itself, with a global MPJPE of exactly 2 cm."""
    m = load_motion(sample_dir / "hdm05" / "HDM_bd_kickLFront1Reps_001_120.amc")
    m = m.replace(root_pos=m.root_pos[:121], rotations=m.rotations[:121])
    out = m.replace(root_pos=m.root_pos + [0.0, 0.02, 0.0])  # a stand-in "corrected" motion, 2 cm up
    x = np.zeros((31, 16, 3))
    s = score_correction(m, out, xpos=x, ref_xpos=x)
    assert isinstance(s, CorrectionScores) and s.real == {}
    assert s.floor == float(estimate_floor(m)) and s.floor_out == pytest.approx(s.floor + 0.02)
    assert s.before == plausibility(m) and s.after == plausibility(out)
    for k in ("skate_mm_per_frame", "skate_ratio", "jerk", "penetration_mm", "floating_mm"):
        assert s.after[k] == pytest.approx(s.before[k], abs=1e-9)
    np.testing.assert_allclose(s.g_mpjpe, 0.02, atol=1e-9)
    real = score_correction(m, out, xpos=x, ref_xpos=x, input_floor=0.0, floor_plane=-0.03)
    assert real.real["before_real_floor"] == {k: float(v) for k, v in plausibility(m, 0.0).items()}
    assert real.real["after_real_floor"] == {k: float(v) for k, v in plausibility(out, -0.03).items()}
    row = real.row()
    assert row["mpjpe_m"] == 0.0 and row["floor_m"] == s.floor and row["floor_plane_m"] == -0.03
    assert row["g_mpjpe_m"] == pytest.approx(0.02) and row["jerk_ratio"] == pytest.approx(1.0)


def test_contact_labels_follow_the_frames_they_score():
    from physaug.evaluate.correction import contact_at

    c = np.array([[1, 0], [0, 1], [1, 1]], dtype=float)  # 30 Hz labels
    got = contact_at(c, 30.0, 120.0, 9)  # 120 Hz frames: each takes the nearest 30 Hz label
    np.testing.assert_array_equal(got[:, 0], [1, 1, 1, 0, 0, 0, 1, 1, 1])


def test_verdicts_name_the_direction():
    from physaug.evaluate.correction import verdicts

    v = {label.split(" (")[0]: verdict for label, _, _, verdict in
         verdicts({"skate_mm_per_frame": 2.0, "jerk": 100.0, "skate_ratio": 0.1},
                  {"skate_mm_per_frame": 6.0, "jerk": 50.0, "skate_ratio": 0.11})}
    assert v == {"foot skating": "worse", "jerk": "better", "skating ratio": "same"}
