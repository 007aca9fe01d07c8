"""``physaug info FILE...``: what a motion file holds."""
from __future__ import annotations

import argparse

NAME = "info"
HELP = "print skeleton, joints, frames, fps, duration and class of motion files"
ORDER = 10


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("files", nargs="+", metavar="FILE", help="motion files (.amc, .bvh, .npz; C3D markers too)")
    p.add_argument("--skeleton", help="ASF file for AMC input (default: found beside the AMC)")
    p.add_argument("--joints", action="store_true", help="list every joint with its parent, offset and dofs")
    p.add_argument("--json", action="store_true", help="print one JSON object per file")


def describe(path: str, skeleton: str | None = None) -> dict:
    from pathlib import Path

    import numpy as np

    if Path(path).suffix.lower() == ".c3d":
        from physaug.io.c3d import load_c3d

        mk = load_c3d(path)
        return {"file": path, "format": "c3d", "markers": len(mk.labels), "frames": int(mk.points.shape[0]),
                "fps": mk.rate, "duration_s": round((mk.points.shape[0] - 1) / mk.rate, 4), "units": mk.units}
    from physaug.io import load_motion
    from physaug.kinematics import floor_height

    m = load_motion(path, skeleton=skeleton)
    sk = m.skeleton
    pos = m.positions()
    return {
        "file": path, "format": m.meta.get("format"), "skeleton": sk.name, "joints": sk.n_joints,
        "dofs": 6 + sum(len(o) for o in sk.rot_orders[1:]), "frames": m.n_frames, "fps": m.fps,
        "duration_s": round(m.duration, 4), "class": m.label, "actor": m.actor,
        "height_m": round(sk.rest_height(), 4),
        "floor_m": round(floor_height(pos), 4),
        "root_travel_m": round(float(np.linalg.norm(m.root_pos[-1, [0, 2]] - m.root_pos[0, [0, 2]])), 4),
        "skeleton_file": sk.meta.get("source"),
        "_sk": sk,
    }


def run(args: argparse.Namespace) -> int:
    import json
    import logging

    from physaug.errors import PhysaugError

    log = logging.getLogger("physaug.info")
    bad = 0
    for f in args.files:
        try:
            d = describe(f, args.skeleton)
        except PhysaugError as e:
            log.error("%s", e)
            bad += 1
            continue
        sk = d.pop("_sk", None)
        if args.json:
            print(json.dumps(d))
            continue
        print(f"{f}")
        for k, v in d.items():
            if k != "file" and v is not None:
                print(f"  {k:14s} {v}")
        if args.joints and sk is not None:
            print(f"  {'joint':18s} {'parent':14s} {'dofs':5s} offset (m)")
            for j, n in enumerate(sk.joint_names):
                par = sk.joint_names[sk.parents[j]] if sk.parents[j] >= 0 else "-"
                o = sk.offsets[j]
                print(f"  {n:18s} {par:14s} {sk.rot_orders[j] or '-':5s} {o[0]:+.4f} {o[1]:+.4f} {o[2]:+.4f}")
    return 1 if bad else 0
