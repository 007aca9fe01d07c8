"""Scores of a physics correction (physaug.evaluate.correction) against closed forms and the plausibility
metrics themselves."""
from __future__ import annotations

import numpy as np

from physaug.evaluate.correction import CorrectionScores, root_aligned_error, score_correction
from physaug.evaluate.plausibility import estimate_floor, plausibility
from physaug.io import load_motion
from physaug.kinematics.fk import resample


def test_root_aligned_error_ignores_the_roots_offset_and_averages_the_bodies():
    rng = np.random.default_rng(0)
    ref = rng.normal(size=(5, 16, 3))
    moved = ref + rng.normal(size=(5, 1, 3))  # each frame shifted as a whole: no error once the roots align
    np.testing.assert_allclose(root_aligned_error(moved, ref), 0.0, atol=1e-12)
    one = moved.copy()
    one[:, 7] += [0.0, 0.3, 0.4]  # one body of 16 off by 0.5 m
    np.testing.assert_allclose(root_aligned_error(one, ref), 0.5 / 16, atol=1e-12)
    np.testing.assert_allclose(root_aligned_error(one[:3], ref), 0.5 / 16, atol=1e-12)  # the first frames only


def test_score_correction_is_the_plausibility_of_each_motion_on_its_floor(sample_dir):
    m = load_motion(sample_dir / "hdm05" / "HDM_bd_kickLFront1Reps_001_120.amc")
    m = m.replace(root_pos=m.root_pos[:121], rotations=m.rotations[:121])
    ctrl = resample(m, 30.0)
    out = ctrl.replace(root_pos=ctrl.root_pos + [0.0, 0.02, 0.0])  # a stand-in "corrected" motion, 2 cm up
    x = np.zeros((ctrl.n_frames, 16, 3))
    s = score_correction(m, ctrl, out, xpos=x, ref_xpos=x, floor_sim=0.01)
    assert isinstance(s, CorrectionScores) and s.real == {}
    assert s.floor == float(estimate_floor(m))
    assert s.before == plausibility(ctrl, s.floor) and s.after == plausibility(out, 0.01)
    real = score_correction(m, ctrl, out, xpos=x, ref_xpos=x, floor_sim=0.01, input_floor=0.0, floor_plane=-0.03)
    assert real.real["before_real_floor"] == {k: float(v) for k, v in plausibility(ctrl, 0.0).items()}
    assert real.real["after_real_floor"] == {k: float(v) for k, v in plausibility(out, -0.03).items()}
    row = real.row()
    assert row["mpjpe_m"] == 0.0 and row["floor_m"] == s.floor and row["floor_plane_m"] == -0.03
