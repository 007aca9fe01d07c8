"""The physics corrector's tracking reference on its own: skating of the reference mapped back with no physics.

For CMU walks 07_01, 07_02, 07_03 (AMC with their ASF) and HDM05 kicks tr_025 and bd_001, the contact reference
(``Retargeter.to_reference(feet="contact")`` at the corrector's control rate) is mapped back onto the source
skeleton exactly as a corrected motion is (``physaug.correction.runner.map_back``: the states at the source's
frame times, the retarget's offset, the toes bent onto the simulated floor), as if a tracker had followed it
exactly. Both the input and that motion are written as AMC and scored by the reference judge
(``../shared/tools/judge.py``, its own readers; each motion on its own floor).

Prints ``name: value`` lines per clip: ``skate_in`` / ``skate_ref`` (mm/frame), ``skate_x`` (their ratio),
``ratio_in`` / ``ratio_ref`` (skating ratio), ``float_in`` / ``float_ref`` (mm); then ``mean_skate_x`` over the
walks and over the kicks. ``--detail`` adds, per foot point, input -> reference, each on the motion's own floor
(``physaug.evaluate.plausibility``, the judge's definitions): its skate, the share of frame pairs it spends inside
the 5-cm band (``band``) and inside it while the reference labels its foot swinging (``band_swing``), and its median
height above the floor in the reference's stance frames (``h_stance_mm``).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
from physaug.io.datasets import shared_data_dir  # noqa: E402

DATA = shared_data_dir()
CLIPS = {"walk_07_01": "cmu/amc/07_01.amc", "walk_07_02": "cmu/amc/07_02.amc", "walk_07_03": "cmu/amc/07_03.amc",
         "kick_tr_025": "hdm05/cut/kickLFront1Reps/HDM_tr_kickLFront1Reps_025_120.amc",
         "kick_bd_001": "hdm05/cut/kickLFront1Reps/HDM_bd_kickLFront1Reps_001_120.amc"}


def reference_back(motion, *, feet: str = "contact"):
    """``(mapped-back Motion, reference, retargeter)``: the reference of ``motion`` at the corrector's control
    rate, mapped back through the corrector's own back map as if the humanoid had followed it exactly."""
    from physaug.correction.runner import Tracked, map_back
    from physaug.humanoid import Retargeter, build_humanoid
    from physaug.kinematics.fk import resample
    from physaug.physics.mpc import MPCConfig

    cfg = MPCConfig()
    hum = build_humanoid(motion.skeleton)
    rt = Retargeter(hum, motion.skeleton)
    src = resample(motion, cfg.actuation.control_hz)
    ref = rt.to_reference(src, feet=feet)
    track = SimpleNamespace(qpos_sim=ref.qpos, sim_hz=ref.fps, success=True, qpos=ref.qpos)
    t = Tracked(track=track, reference=ref, source_ctrl=src, retargeter=rt, humanoid=hum, config=cfg)
    return map_back(motion, t).motion, ref, rt


def judged(judge, motions):
    """The judge's metrics and its loaded motion of each Motion, written as AMC (with ASF) and read back."""
    from physaug.io import save_motion

    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, m in enumerate(motions):
            f = Path(tmp) / f"m{k}.amc"
            save_motion(m.replace(meta={}), f)
            j = judge.load(str(f), str(f.with_suffix(".asf")))
            out.append((judge.metrics(j), j))
    return out


def detail(name, m_in, m_out, ref, fps_ctrl):
    """Per foot point: skate and in-band share, on each motion's own floor (physaug's judge-equal definitions)."""
    from physaug.conventions import UP_AXIS
    from physaug.evaluate.plausibility import estimate_floor, foot_points

    rows = {}
    w = np.asarray(ref.meta["contact"])  # [Tc, 2] at the control rate
    for tag, m in (("in", m_in), ("ref", m_out)):
        pts = foot_points(m.skeleton)
        P = m.positions()[:, pts]
        floor = estimate_floor(m)
        h = P[..., UP_AXIS] - floor
        near = (h[1:] < 0.05) & (h[:-1] < 0.05)
        dxy = np.linalg.norm(np.delete(P[1:] - P[:-1], UP_AXIS, axis=-1), axis=-1)
        tc = np.minimum(np.round(np.arange(len(P)) * fps_ctrl / m.fps).astype(int), len(w) - 1)
        for i, j in enumerate(pts):
            jn = m.skeleton.joint_names[j]
            side = 0 if jn.lower().startswith("l") else 1
            st = w[tc, side] > 0.5
            rows.setdefault(jn, {})[tag] = dict(
                skate=1000 * (dxy[:, i] * near[:, i]).sum() / max(near[:, i].sum(), 1),
                band=near[:, i].mean(), band_swing=(near[:, i] & ~st[1:]).mean(),
                h_stance=1000 * np.median(h[st, i]) if st.any() else float("nan"))
    for jn, d in rows.items():
        a, b = d["in"], d["ref"]
        print(f"  {name} {jn}: skate {a['skate']:.2f} -> {b['skate']:.2f}  band {a['band']:.2f} -> {b['band']:.2f}"
              f"  band_swing {a['band_swing']:.2f} -> {b['band_swing']:.2f}"
              f"  h_stance_mm {a['h_stance']:.1f} -> {b['h_stance']:.1f}")


def main(argv=None) -> int:
    import importlib.util

    from physaug.correction.runner import load_input

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--detail", action="store_true", help="per foot point figures")
    ap.add_argument("--clips", nargs="*", default=list(CLIPS), help=f"any of {', '.join(CLIPS)}")
    args = ap.parse_args(argv)
    path = DATA.parent / "tools" / "judge.py"
    spec = importlib.util.spec_from_file_location("judge", path)
    judge = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(judge)
    xs = {"walk": [], "kick": []}
    for name in args.clips:
        m = load_input(DATA / CLIPS[name])
        back, ref, rt = reference_back(m)
        (a, _), (b, _) = judged(judge, [m, back])
        x = b["skate_mm"] / max(a["skate_mm"], 1e-9)
        xs[name.split("_")[0]].append(x)
        print(f"{name}_skate_in: {a['skate_mm']:.2f}")
        print(f"{name}_skate_ref: {b['skate_mm']:.2f}")
        print(f"{name}_skate_x: {x:.2f}")
        print(f"{name}_ratio_in: {a['skate_ratio']:.3f}")
        print(f"{name}_ratio_ref: {b['skate_ratio']:.3f}")
        print(f"{name}_float_in: {a['float_mm']:.1f}")
        print(f"{name}_float_ref: {b['float_mm']:.1f}", flush=True)
        if args.detail:
            detail(name, m, back, ref, ref.fps)
    for k, v in xs.items():
        if v:
            print(f"mean_skate_x_{k}s: {np.mean(v):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
