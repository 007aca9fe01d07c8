"""``physaug convert IN OUT``: between AMC, BVH and npz in any direction."""
from __future__ import annotations

import argparse

NAME = "convert"
HELP = "convert a motion between ASF/AMC, BVH and npz (format from the suffixes)"
ORDER = 20


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("input", metavar="IN", help="input motion (.amc, .bvh, .npz)")
    p.add_argument("output", metavar="OUT", help="output motion (.amc writes a .asf beside it; .bvh; .npz)")
    p.add_argument("--skeleton", help="ASF file for AMC input (default: found beside the AMC)")
    p.add_argument("--fps", type=float, help="resample to this frame rate first")
    p.add_argument("--drop-first", action="store_true", help="drop the first frame (e.g. the cgspeed T-pose)")
    p.add_argument("--bvh-scale", default="auto", help="metres per BVH unit for BVH input, or 'auto'")


def run(args: argparse.Namespace) -> int:
    from physaug.io import load_motion, save_motion
    from physaug.kinematics import resample

    scale = args.bvh_scale if args.bvh_scale == "auto" else float(args.bvh_scale)
    m = load_motion(args.input, skeleton=args.skeleton, bvh_scale=scale)
    if args.drop_first and m.n_frames > 1:
        m = m.slice(1)
    if args.fps:
        m = resample(m, args.fps)
    written = save_motion(m, args.output)
    for w in written:
        print(f"wrote {w}")
    return 0
