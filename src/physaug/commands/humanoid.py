"""``physaug humanoid --out model.xml [--skeleton FILE]``: write the MuJoCo humanoid."""
from __future__ import annotations

import argparse

NAME = "humanoid"
HELP = "write the MuJoCo humanoid (MJCF) built from a skeleton or the de Leva default body"
ORDER = 40


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, metavar="FILE", help="MJCF file to write (.xml)")
    p.add_argument("--skeleton", metavar="FILE",
                   help="ASF, BVH or motion file whose skeleton gives the proportions (default: de Leva body)")
    p.add_argument("--height", type=float, default=1.70, help="standing height in m")
    p.add_argument("--actor-size", action="store_true", help="keep the skeleton's own size (ignore --height)")
    p.add_argument("--mass", type=float, default=70.0, help="body mass in kg")
    p.add_argument("--sim-hz", type=float, default=240.0, help="physics rate written into <option timestep>")


def _load_skeleton(path: str):
    from pathlib import Path

    from physaug.io import load_asf, load_motion

    if Path(path).suffix.lower() == ".asf":
        return load_asf(path)
    return load_motion(path).skeleton


def run(args: argparse.Namespace) -> int:
    import json

    from physaug.humanoid import build_humanoid

    sk = _load_skeleton(args.skeleton) if args.skeleton else None
    h = build_humanoid(sk, height=None if args.actor_size else args.height, mass=args.mass,
                       timestep=1.0 / args.sim_hz)
    h.save(args.out)
    m = h.compile()
    print(json.dumps({"out": args.out, "source": h.source, "convention": h.convention, "nq": m.nq, "nv": m.nv,
                      "nu": m.nu, "bodies": m.nbody - 1, "mass_kg": round(float(m.body_mass.sum()), 4),
                      "height_m": round(h.height, 4), "scale": round(h.scale, 5), "timestep": m.opt.timestep}))
    return 0
