"""How much the physics reference's stance feet move while its contact labels call them planted.

For the first ``--clips`` clips of benchmarks/correct.py's kicks, walks and IK kicks (at the 30 Hz control rate),
the humanoid reference the corrector tracks (``Retargeter.to_reference(feet="contact")``: stance feet flat on the
floor) and the round-trip one (``feet="source"``: the feet turn with the source's foot joints) are built, and over
the frame pairs in which the contact reference labels a foot in contact (weight >= 0.5 in both frames) it prints
``name: value`` per set:

  <set>_contact_pairs                  such (frame pair, foot) pairs
  <set>_ankle_speed_mps_mean / _p50    horizontal speed of the foot body's origin (the ankle), contact reference
  <set>_pivot_speed_mps_mean / _p50    horizontal speed of the slowest of the foot box's 8 corners (the pivot a
                                       rolling foot keeps still), contact reference
  <set>_pivot_speed_source_mps_mean    the same for the round-trip reference (the source's own foot rotation)
  <set>_stance_travel_cm_p50 / _p90    per stance phase (a run of labelled frames), how far the contact
                                       reference's ankle moves horizontally from its first frame to its last
  <set>_input_stance_height_cm_ankle / _toe / _toe_end   median height of the input's foot joints above its
                                       estimated floor (plausibility.estimate_floor) while labelled in contact

A flat foot whose ankle moves slides; a foot that rolls over its heel or toes keeps a pivot corner still.
Usage: python benchmarks/reference_slip.py [--clips 6]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clips", type=int, default=6, help="clips per set")
    args = ap.parse_args(argv)

    import correct as bench
    from physaug.humanoid import Retargeter, build_humanoid
    from physaug.humanoid.mjcf import BODY_NAMES
    from physaug.kinematics.fk import resample

    from physaug.conventions import UP_AXIS
    from physaug.evaluate.plausibility import estimate_floor, foot_joints

    feet = [BODY_NAMES.index("l_foot"), BODY_NAMES.index("r_foot")]
    sets = bench.sets(False, None)
    for name in ("kicks", "walks", "ik_kicks"):
        ankle, pivot, pivot_src, travel, heights = [], [], [], [], []
        for m in sets[name][:args.clips]:
            hum = build_humanoid(m.skeleton)
            rt = Retargeter(hum, m.skeleton)
            src = resample(m, 30.0)
            ref = rt.to_reference(src, feet="contact")
            w = np.asarray(ref.meta["contact"], dtype=float)
            both = (w[1:] >= 0.5) & (w[:-1] >= 0.5)  # [T-1, 2]
            a = np.linalg.norm(np.diff(ref.xpos[:, feet, :2], axis=0), axis=-1) * src.fps
            ankle.append(a[both])
            for k in range(2):
                idx = np.flatnonzero(w[:, k] >= 0.5)
                for run in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1) if len(idx) else []:
                    xy = ref.xpos[run, feet[k], :2]
                    travel.append(100.0 * np.linalg.norm(xy[-1] - xy[0]))
            y = src.positions()[:, foot_joints(m.skeleton), UP_AXIS] - estimate_floor(m)  # [T, 6]
            on = np.repeat(w >= 0.5, 3, axis=1)  # ankle, toe, toe tip of the left foot, then the right
            heights.append([100.0 * np.median(np.r_[y[on[:, i], i], y[on[:, i + 3], i + 3]]) for i in range(3)])
            for r, acc in ((ref, pivot), (rt.to_reference(src, feet="source"), pivot_src)):
                xpos, xmat = hum.fk_mat(r.qpos)
                c = hum.foot_corners(r.qpos, xpos, xmat).reshape(len(r.qpos), 2, 8, 3)
                v = np.linalg.norm(np.diff(c[..., :2], axis=0), axis=-1).min(axis=-1) * src.fps  # [T-1, 2]
                acc.append(v[both])
        ankle, pivot, pivot_src = (np.concatenate(x) for x in (ankle, pivot, pivot_src))
        print(f"{name}_contact_pairs: {len(ankle)}")
        print(f"{name}_ankle_speed_mps_mean: {ankle.mean():.3f}")
        print(f"{name}_ankle_speed_mps_p50: {np.median(ankle):.3f}")
        print(f"{name}_pivot_speed_mps_mean: {pivot.mean():.3f}")
        print(f"{name}_pivot_speed_mps_p50: {np.median(pivot):.3f}")
        print(f"{name}_pivot_speed_source_mps_mean: {pivot_src.mean():.3f}")
        print(f"{name}_stance_travel_cm_p50: {np.median(travel):.1f}")
        print(f"{name}_stance_travel_cm_p90: {np.percentile(travel, 90):.1f}")
        h = np.median(np.asarray(heights), axis=0)  # the median over clips
        for lab, v in zip(("ankle", "toe", "toe_end"), h):
            print(f"{name}_input_stance_height_cm_{lab}: {v:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
