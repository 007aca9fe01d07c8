"""physaug's plausibility figures against the independent reference judge (``../shared/tools/judge.py``: its own
ASF/AMC and BVH readers), on real clips as the judge reads the files themselves."""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from physaug.evaluate.plausibility import global_mpjpe, plausibility
from physaug.io import load_motion, save_motion

pytestmark = pytest.mark.shared


@pytest.fixture(scope="module")
def judge(shared_data):
    path = shared_data.parent / "tools" / "judge.py"
    if not path.exists():
        pytest.skip("no ../shared/tools/judge.py")
    spec = importlib.util.spec_from_file_location("judge", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _close(ours, theirs, rel=0.05, near_zero=0.2):
    return abs(ours - theirs) <= max(rel * abs(theirs), near_zero)


def _agree(p, j):
    assert _close(p["skate_mm_per_frame"], j["skate_mm"]), (p["skate_mm_per_frame"], j["skate_mm"])
    assert abs(p["skate_ratio"] - j["skate_ratio"]) <= max(0.05 * j["skate_ratio"], 0.02)
    assert _close(p["jerk"], j["jerk"], near_zero=1.0), (p["jerk"], j["jerk"])
    assert _close(p["penetration_mm"], j["penetrate_mm"]), (p["penetration_mm"], j["penetrate_mm"])
    assert _close(p["floating_mm"], j["float_mm"]), (p["floating_mm"], j["float_mm"])


@pytest.mark.parametrize("rel, asf", [("cmu/amc/07_01.amc", "cmu/asf/07-walk.asf"),
                                      ("hdm05/cut/kickLFront1Reps/HDM_tr_kickLFront1Reps_025_120.amc",
                                       "hdm05/asf/HDM_tr.asf")])
def test_plausibility_agrees_with_the_judge_on_real_clips(judge, shared_data, rel, asf):
    f = shared_data / rel
    if not f.exists():
        pytest.skip(f"no {rel}")
    _agree(plausibility(load_motion(f)), judge.metrics(judge.load(str(f), str(shared_data / asf))))


def test_plausibility_and_global_mpjpe_agree_with_the_judge_on_an_ik_kick(judge, tmp_path, hdm_kick):
    from pathlib import Path

    from physaug.augment.ik import augment, load_spec

    spec = load_spec(Path(__file__).resolve().parents[1] / "configs/ik/hdm05_kickLFront1Reps.toml")
    ik = augment(hdm_kick, spec, n=1, seed=0)[0].motion
    for m, name in ((ik, "ik"), (hdm_kick, "src")):
        save_motion(m, tmp_path / f"{name}.amc")
    a = judge.load(str(tmp_path / "src.amc"), str(tmp_path / "src.asf"))
    b = judge.load(str(tmp_path / "ik.amc"), str(tmp_path / "ik.asf"))
    _agree(plausibility(load_motion(tmp_path / "ik.amc")), judge.metrics(b))
    e, _ = judge.errors(a, b)
    ours = float(global_mpjpe(hdm_kick, ik).mean())
    assert e.mean() > 0.005  # the kick was moved: a figure that can be wrong
    assert ours == pytest.approx(float(e.mean()), rel=0.02)


def test_plausibility_agrees_with_the_judge_on_a_corrected_clip(judge, tmp_path, hdm_kick):
    """A physics-corrected motion stands lower on its feet than mocap (its ankles come within the 5-cm band): the
    figures still agree with the judge reading the written AMC."""
    from physaug.correction.runner import correct_motion
    from physaug.physics.mpc import MPCConfig

    c = correct_motion(hdm_kick.slice(0, 241), config=MPCConfig(samples=8, horizon=4, retries=0, fallback=None))
    save_motion(c.motion, tmp_path / "out.amc")
    _agree(plausibility(load_motion(tmp_path / "out.amc")),
           judge.metrics(judge.load(str(tmp_path / "out.amc"), str(tmp_path / "out.asf"))))
