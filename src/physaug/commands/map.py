"""``physaug map FILE [--map M.toml]``: which of a rig's joints each humanoid keypoint is, to check before a run."""
from __future__ import annotations

import argparse

NAME = "map"
HELP = "print how a motion's skeleton maps onto the humanoid (keypoint -> source joint, stand-ins)"
ORDER = 12


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("files", nargs="+", metavar="FILE", help="motion files (.amc, .bvh, .npz)")
    p.add_argument("--map", metavar="M.toml", help="a joint map ([joints] keypoint = \"joint\") over the automatic one")
    p.add_argument("--skeleton", help="ASF file for AMC input (default: found beside the AMC)")
    p.add_argument("--json", action="store_true", help="print one JSON object per file")


def run(args: argparse.Namespace) -> int:
    import json
    import logging

    from physaug.errors import PhysaugError
    from physaug.humanoid.mapping import describe_mapping
    from physaug.io import load_motion

    log = logging.getLogger("physaug.map")
    bad = 0
    for f in args.files:
        try:
            m = load_motion(f, skeleton=args.skeleton, joint_map=args.map)
            d = describe_mapping(m.skeleton)
        except PhysaugError as e:
            log.error("%s: %s", f, e)
            bad += 1
            continue
        sk = m.skeleton
        d.update({"file": f, "bvh_unit_m": sk.meta.get("bvh_scale"), "bvh_up": sk.meta.get("bvh_up")})
        if args.json:
            print(json.dumps(d))
            continue
        print(f"{f}: skeleton {d['skeleton']!r}, {sk.n_joints} joints, mapped by {d['method']}"
              + (f" (joint map {d['joint_map_file']})" if d["joint_map_file"] else ""))
        if d["bvh_unit_m"]:
            print(f"  file unit {d['bvh_unit_m']:g} m, {str(d['bvh_up']).upper()} up")
        if d["canonical_rest"]:
            print("  its zero pose is no standing figure: measured in a canonical standing rest")
        print(f"  {'keypoint':11s} {'humanoid body':20s} {'source joint':28s} how")
        for r in d["rows"]:
            print(f"  {r['keypoint']:11s} {r['body']:20s} {r['joint']:28s} {r['how']}")
        for k, why in d["stand_ins"].items():
            print(f"  stand-in {k}: {why}")
    return 1 if bad else 0
