"""How physical the contact reference's vertical motion is: the centre of mass's vertical acceleration.

For each set of benchmarks/correct.py (HDM05 kicks, CMU walks, IK kicks), the references the sampling corrector
tracks (30 Hz) are built three ways: ``source`` (the round-trip map, one global vertical placement: the mocap's own
vertical motion), ``contact_per_frame_lift`` (the contact reference as it was until 2026-12-17: the body lifted
frame by frame wherever a swing foot dipped below the floor; reproduced here by swapping
``mapping.swing_clearance`` for that rule) and ``contact`` (the current one: a smoothed clearance). Prints
``name: value`` lines over the interior frames (5 cut at each end) of every clip:

  <set>_<kind>_com_z_acc_p95     95th percentile of |d^2 z_CoM / dt^2| (m/s^2)
  <set>_<kind>_below_minus_g     fraction of frames accelerating down faster than a free fall
  <set>_<kind>_penetration_max_mm   the deepest foot-box corner below the floor (contact kinds)
Usage: python benchmarks/reference_vertical.py [--quick]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))


def _per_frame_lift(dz, low, fps):
    return dz + np.maximum(0.0, -low.min(axis=-1) - dz)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="the quick sets of benchmarks/correct.py")
    args = ap.parse_args(argv)
    import correct as B
    from physaug.humanoid import Retargeter, build_humanoid
    from physaug.humanoid import mapping as MP
    from physaug.kinematics.fk import resample

    sets = B.sets(args.quick, None)
    smooth = MP.swing_clearance
    for name in ("kicks", "walks", "ik_kicks"):
        for kind, feet, rule in (("source", "source", smooth), ("contact_per_frame_lift", "contact", _per_frame_lift),
                                 ("contact", "contact", smooth)):
            MP.swing_clearance = rule
            acc, pen = [], []
            try:
                for m in sets[name]:
                    hum = build_humanoid(m.skeleton)
                    ref = Retargeter(hum, m.skeleton).to_reference(resample(m, 30.0), feet=feet)
                    acc.append((np.diff(ref.com[:, 2], 2) * 30.0 ** 2)[5:-5])
                    pen.append(max(0.0, -float(hum.foot_corners(ref.qpos)[..., 2].min())))
            finally:
                MP.swing_clearance = smooth
            a = np.concatenate(acc)
            print(f"{name}_{kind}_com_z_acc_p95: {np.percentile(np.abs(a), 95):.2f}")
            print(f"{name}_{kind}_below_minus_g: {np.mean(a < -9.81):.3f}")
            if feet == "contact":
                print(f"{name}_{kind}_penetration_max_mm: {1000 * max(pen):.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
