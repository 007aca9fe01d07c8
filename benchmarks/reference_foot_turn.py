"""How fast the physics reference turns its feet, against the source's own foot rotation.

For the clips of benchmarks/correct.py's kicks, walks, IK kicks and cartwheels (at the 30 Hz control rate), the humanoid
reference the corrector tracks (``Retargeter.to_reference(feet="contact")``: feet built from the source's
ankle -> toe direction, flat in stance) and the round-trip one (``feet="source"``: the feet turn with the
source's foot joints) are built. Per frame pair and foot, the *turn* is the angle (deg) between the foot's world
orientations in the two frames. Prints ``name: value`` per set:

  <set>_pairs                        (frame pair, foot) pairs
  <set>_turn_deg_p99 / _max          the contact reference's turn per frame, 99th percentile and largest
  <set>_turn_source_deg_p99 / _max   the same for the round-trip reference
  <set>_excess_pairs                 pairs where the contact reference turns more than 30 deg further than the
                                     source does in the same pair (a foot flip that the source does not have)
  <set>_excess_deg_max               the largest such excess
  <set>_ankle_w2_mean / _source      mean squared angular velocity (rad^2/s^2) of the two ankle joints in the
                                     reference's qvel (what the reward's velocity term compares with)

Usage: python benchmarks/reference_foot_turn.py [--clips N] [--sets kicks walks ik_kicks cartwheels]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

EXCESS_DEG = 30.0


def foot_turns(xquat: np.ndarray, foot_ids) -> np.ndarray:
    """``[T-1, 2]`` angle (deg) between each foot's world orientation in consecutive frames."""
    from physaug import rotations as R

    q = xquat[:, foot_ids]
    return np.degrees(R.angle_between(q[1:], q[:-1]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clips", type=int, default=None, help="clips per set (default: all)")
    ap.add_argument("--sets", nargs="+", default=["kicks", "walks", "ik_kicks", "cartwheels"])
    args = ap.parse_args(argv)

    import correct as bench
    from physaug.humanoid import Retargeter, build_humanoid
    from physaug.humanoid.mapping import BODY_NAMES
    from physaug.humanoid.mjcf import JOINT_BODIES
    from physaug.kinematics.fk import resample
    from physaug.physics.rewards import split_state

    feet = [BODY_NAMES.index("l_foot"), BODY_NAMES.index("r_foot")]
    ankles = [1 + JOINT_BODIES.index(b) for b in ("l_foot", "r_foot")]  # split_state's rows: root, then joints
    all_sets = bench.sets(False, None)
    for name in args.sets:
        clips = all_sets[name][:args.clips]
        turn, turn_s, w2, w2_s = [], [], [], []
        for m in clips:
            hum = build_humanoid(m.skeleton)
            rt = Retargeter(hum, m.skeleton)
            mm = resample(m, 30.0)
            ref, src = rt.to_reference(mm, feet="contact"), rt.to_reference(mm, feet="source")
            turn.append(foot_turns(ref.xquat, feet))
            turn_s.append(foot_turns(src.xquat, feet))
            for r, acc in ((ref, w2), (src, w2_s)):
                w = split_state(r.qpos, r.qvel)[1][:, ankles]  # [T, 2, 3] the ankles' angular velocities
                acc.append(np.sum(w ** 2, axis=-1).T.ravel())
        t, ts = np.concatenate(turn), np.concatenate(turn_s)
        ex = t - ts
        print(f"{name}_clips: {len(clips)}")
        print(f"{name}_pairs: {t.size}")
        print(f"{name}_turn_deg_p99: {np.percentile(t, 99):.1f}")
        print(f"{name}_turn_deg_max: {t.max():.1f}")
        print(f"{name}_turn_source_deg_p99: {np.percentile(ts, 99):.1f}")
        print(f"{name}_turn_source_deg_max: {ts.max():.1f}")
        print(f"{name}_excess_pairs: {int(np.sum(ex > EXCESS_DEG))}")
        print(f"{name}_excess_deg_max: {ex.max():.1f}")
        print(f"{name}_ankle_w2_mean: {np.concatenate(w2).mean():.2f}")
        print(f"{name}_ankle_w2_mean_source: {np.concatenate(w2_s).mean():.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
