"""benchmarks/prediction_motionaug.py: 30 Hz windows in the last observed frame, the paired summary against
hand-computed figures, the leakage check, and a tiny end-to-end run on the sample takes that resumes."""
from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import prediction_motionaug as B  # noqa: E402

KICK = ROOT / "data" / "sample" / "hdm05" / "HDM_bd_kickLFront1Reps_001_120.amc"


def test_windows_at_30hz_in_the_last_observed_frame():
    from physaug.evaluate.prediction.data import select_joints
    from physaug.io import load_motion

    m = load_motion(KICK)
    joints = select_joints(m.skeleton)
    w = B.windows([m], joints, stride=3)
    n30 = (m.n_frames - 1) // 4 + 1
    assert w.shape == ((n30 - 24) // 3 + 1, 24, 3 * len(joints))
    root = w[:, :, :3]
    np.testing.assert_allclose(root[:, 11, [0, 2]], 0.0, atol=1e-6)  # root over the origin at frame 12
    # frame k of window i is 30 Hz frame 3 i + k, i.e. 120 Hz frame 4 (3 i + k): its root height
    np.testing.assert_allclose(root[2, 5, 1], m.root_pos[4 * (3 * 2 + 5), 1], atol=1e-6)


def _runs():
    out = []
    curve = lambda v: [v] * 11 + [v]  # noqa: E731
    vals = {"noaug": {("bd", 0): 100.0, ("bd", 1): 110.0, ("tr", 0): 120.0, ("tr", 1): 90.0},
            "noise": {("bd", 0): 101.0, ("bd", 1): 108.0, ("tr", 0): 118.0, ("tr", 1): 93.0},
            "ik": {("bd", 0): 90.0, ("bd", 1): 99.0, ("tr", 0): 120.0, ("tr", 1): 81.0}}
    for name, d in vals.items():
        for (f, sd), v in d.items():
            out.append({"fold": f, "seed": sd, "set": name, "predictor": "gru", "mpjpe_mm": curve(v)})
    return out, vals


def test_summary_is_paired_per_fold_and_seed():
    runs, vals = _runs()
    s = B.summarise(runs)["gru/ik"]
    ik, base = np.array(list(vals["ik"].values())), np.array(list(vals["noaug"].values()))
    assert s["mm_400"] == pytest.approx(ik.mean())
    assert s["vs_noaug_pct"] == pytest.approx(100 * (ik.mean() - base.mean()) / base.mean())
    rel = 100 * (ik - base) / base  # -10, -10, 0, -10
    assert s["vs_noaug_se_pct"] == pytest.approx(rel.std(ddof=1) / 2.0)
    assert s["vs_noaug_se_pct"] == pytest.approx(2.5)
    assert s["folds"] == ["bd", "tr"] and s["n"] == 4


def test_summary_lines(tmp_path):
    runs, _ = _runs()
    (tmp_path / "kick.json").write_text(json.dumps({"folds": ["bd", "tr"], "summary": B.summarise(runs)}))
    lines = dict(ln.split(": ") for ln in B.summary_lines(tmp_path))
    assert lines["kick_folds"] == "2"
    assert float(lines["kick_gru_ik_vs_noaug_se_pct"]) == pytest.approx(2.5)
    assert float(lines["kick_gru_ik_400ms_mm"]) == pytest.approx(97.5)
    assert "kick_gru_ik_vs_noise_pct" in lines and "kick_gru_noaug_vs_noaug_pct" not in lines
    assert B.main(["--summary", str(tmp_path / "none")]) == 1


def test_leakage_check_names_the_motion():
    from physaug.evaluate.prediction.data import LeakageError
    from physaug.io import load_motion

    m = load_motion(KICK)
    ok = m.replace(meta={"source_take": "HDM_bd_x"})
    B.check_no_leak([ok], "tr", {"HDM_bd_x": "bd", "HDM_tr_y": "tr"}, "here")
    bad = m.replace(meta={"source_take": "HDM_tr_y"}, actor="bd")
    with pytest.raises(LeakageError, match="HDM_tr_y"):
        B.check_no_leak([bad], "tr", {"HDM_bd_x": "bd", "HDM_tr_y": "tr"}, "here")


def test_tiny_run_end_to_end_and_resume(tmp_path, capsys):
    pytest.importorskip("mujoco")
    cut = tmp_path / "data" / "hdm05" / "cut"
    cut.mkdir(parents=True)
    for f in ("HDM_bd.asf", "HDM_tr.asf", "HDM_bd_kickLFront1Reps_002_120.amc", "HDM_tr_kickLFront1Reps_025_120.amc"):
        shutil.copy(ROOT / "data" / "sample" / "hdm05" / f, cut / f)
    args = ["--quick", "--data", str(tmp_path / "data"), "--out", str(tmp_path / "out"), "--cache",
            str(tmp_path / "cache"), "--folds", "tr", "--sets", "noaug,ik,ik_physical_offset_linear",
            "--predictors", "gcn", "--steps", "10", "--vae-per-fold", "0",
            "--mpc", "samples=8,horizon=4,retries=0,fallback=null"]
    assert B.main(args) == 0
    first = capsys.readouterr().out
    lines = dict(ln.split(": ") for ln in first.splitlines() if ln.startswith("kick_"))
    assert lines["kick_folds"] == "1"
    for name in ("noaug", "ik", "ik_physical_offset_linear"):
        assert np.isfinite(float(lines[f"kick_gcn_{name}_400ms_mm"]))
    d = json.loads((tmp_path / "out" / "kick.json").read_text())
    assert len(d["runs"]) == 3 and d["fold_info"]["tr"]["train_takes"] == ["HDM_bd_kickLFront1Reps_002_120"]
    assert d["fold_info"]["tr"]["motions"]["ik"] == 1
    assert (tmp_path / "out" / "kick.md").is_file() and (tmp_path / "out" / "kick.png").is_file()
    assert d["corrector"]["config"]["samples"] == 8 and d["corrector"]["config"]["fallback"] is None
    assert B.main(args) == 0  # resumed: every run is read back, none trained again
    again = capsys.readouterr().out
    assert " mm at 400 ms" in first and " mm at 400 ms" not in again
    assert [ln for ln in again.splitlines() if ln.startswith("kick_")] == \
        [ln for ln in first.splitlines() if ln.startswith("kick_")]


def test_estimate_lines_are_consistent():
    t = B.TrainSettings(steps=50, batch=4, gru_hidden=8, gcn_hidden=8, gcn_stages=1, mlp_blocks=1)
    lines = dict(ln.split(": ") for ln in B.estimate(t, ["gru", "gcn"], jobs=2, dim=6, seconds=0.05))
    for k in ("gru", "gcn"):
        rate = float(lines[f"steps_per_s_{k}"])
        assert float(lines[f"seconds_per_run_{k}"]) == pytest.approx(50 / rate, rel=0.01, abs=0.06)
    per_run = sum(float(lines[f"seconds_per_run_{k}"]) for k in ("gru", "gcn"))
    assert lines["kick_matrix_runs"] == "420"
    hours = float(lines["kick_matrix_training_hours_on_2_cores"])
    assert hours == pytest.approx(210 * per_run / 3600 / 2, rel=0.02, abs=0.01)


def test_mpc_overrides_are_checked():
    from physaug.errors import ValidationError

    assert B.parse_mpc("samples=8,fallback=null") == {"samples": 8, "fallback": None}
    assert B.parse_mpc("") == {}
    for bad in ("samples", "samples=eight", "no_such_knob=1"):
        with pytest.raises(ValidationError, match="--mpc"):
            B.parse_mpc(bad)
