"""How far MuJoCo's soft contact lets a loaded foot creep under a horizontal force inside its friction cone.

A box with the humanoid's foot-box size (the left foot of the default 1.70 m body), the humanoid's physics
options (timestep, integrator, solver iterations) and its floor friction rests on the floor carrying ``--mass``
kg. After 1 s of settling, a constant horizontal force of ``f`` x (mu m g) pushes it for ``--seconds`` s, for each
f in ``--fractions`` (inside the cone: f < 1), with and without MuJoCo's no-slip pass. Prints per case

  creep_mm_per_s_f<f>[_noslip<n>]   mean horizontal speed over the push (mm/s)
  creep_mm_per_frame_f<f>[...]      the same per 30 Hz control frame (mm), the unit of the skating figures

A rigid Coulomb contact would not move at all below f = 1. The corrected motions' stance feet slide 9-15 mm per
control frame (docs/correct.md), so creep of this size cannot be what makes them skate.
Usage: python benchmarks/contact_creep.py [--mass 60] [--fractions 0.3 0.6 0.9] [--seconds 1]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))


def creep(hm, mass: float, frac: float, seconds: float, noslip: int) -> float:
    """Mean horizontal speed (m/s) of the loaded foot box under ``frac`` x its friction limit."""
    import mujoco

    m_h = hm.compile()
    floor = mujoco.mj_name2id(m_h, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    mu = float(m_h.geom_friction[floor, 0])
    _, half, _ = hm.foot_boxes["l_foot"]
    hx, hy, hz = (float(v) for v in sorted(np.abs(half), reverse=True))  # long axis along x, thinnest up
    opt = m_h.opt
    xml = f"""<mujoco>
  <option timestep="{opt.timestep:.10g}" integrator="implicitfast" iterations="{opt.iterations}"
          ls_iterations="{opt.ls_iterations}" noslip_iterations="{noslip}"/>
  <worldbody>
    <geom type="plane" size="5 5 0.1" contype="1" conaffinity="2" friction="{mu:g} 0.005 0.0001"/>
    <body pos="0 0 {hz + 0.002:.6g}"><freejoint/>
      <geom type="box" size="{hx:.6g} {hy:.6g} {hz:.6g}" mass="{mass:g}" contype="2" conaffinity="1" condim="3"
            friction="{mu:g} 0.005 0.0001"/>
    </body>
  </worldbody>
</mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    n_settle = int(round(1.0 / m.opt.timestep))
    for _ in range(n_settle):
        mujoco.mj_step(m, d)
    x0 = d.qpos[:2].copy()
    d.xfrc_applied[1, 0] = frac * mu * mass * 9.81
    n = int(round(seconds / m.opt.timestep))
    for _ in range(n):
        mujoco.mj_step(m, d)
    return float(np.linalg.norm(d.qpos[:2] - x0) / (n * m.opt.timestep))


def main(argv=None) -> int:
    from physaug.humanoid import build_humanoid

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mass", type=float, default=60.0, help="kg the foot carries (default 60)")
    ap.add_argument("--fractions", type=float, nargs="+", default=[0.3, 0.6, 0.9], help="force / friction limit")
    ap.add_argument("--seconds", type=float, default=1.0, help="push duration (s)")
    ap.add_argument("--noslip", type=int, default=5, help="no-slip iterations of the second run of each case")
    args = ap.parse_args(argv)
    if args.mass <= 0 or args.seconds <= 0 or any(not 0 < f < 1 for f in args.fractions):
        ap.error("--mass and --seconds must be > 0, every --fractions value in (0, 1)")
    hm = build_humanoid()
    print(f"timestep_s: {hm.timestep:.6g}")
    for f in args.fractions:
        for ns in (0, args.noslip):
            v = creep(hm, args.mass, f, args.seconds, ns)
            tag = f"f{f:g}" + (f"_noslip{ns}" if ns else "")
            print(f"creep_mm_per_s_{tag}: {1000 * v:.3f}")
            print(f"creep_mm_per_frame_{tag}: {1000 * v / 30.0:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
