"""Diagnosis: what the stance foot and the servos do while the sampling corrector tracks a kick.

For the first ``--clips`` HDM05 kickLFront1Reps takes of benchmarks/correct.py (clip i: planner seed i, as
there), the corrector's first pass (no retries, no fallback; ``--config`` overrides) is replayed substep by
substep, and over the control frames where the reference stands on one foot (its contact labels) it prints
``name: value`` lines:

  single_stance_frames          such frames, all clips
  stance_foot_airborne_frac     fraction whose last substep has no floor contact on the stance foot box
  stance_foot_edge_frac         ... has 1-2 contacts (an edge or a corner; a flat box sole gives 4)
  stance_foot_tilt_deg_mean     mean angle between the stance foot's up axis and the vertical
  stance_ankle_speed_mps_mean   horizontal speed of the stance foot body's origin (the ankle) over the control
                                step, in the frames where the foot touches the floor at the frame's end: it
                                moves when the foot rolls about a contact, too
  stance_phases, stance_ankle_path_mm_per_phase_mean, stance_ankle_net_mm_per_phase_mean,
  stance_ankle_path_over_net    over each run of single-stance frames on one foot: the horizontal path of the
                                stance foot body's origin (the sum of its per-frame displacements, the frames
                                with the foot off the floor included) against its net displacement from the phase's
                                first frame to its last: a foot that rocks or shuffles to and fro has a path far
                                longer than its net displacement
  stance_foot_slip_mps_mean / _p90   horizontal speed of the foot box at its contact points (the slip), at the
                                frame's end, averaged over the contacts
  stance_foot_light_frac        of those frames, the fraction where the floor carries less than half the body's
                                weight on the stance foot (normal contact force at the frame's end)
  stance_foot_light_frac_reference   the same for the load the reference implies, ``m (g + a_z)`` from its centre
                                of mass's vertical acceleration (central differences at the control rate): what
                                a humanoid that followed it exactly would put on its stance foot
  stance_foot_load_std_over_weight   the standard deviation of the stance foot's normal force over the substeps of
                                each single-stance phase, over the body's weight (mean over phases): how much the
                                load bounces within a phase
  stance_foot_slip_mps_mean_light / _loaded   the mean slip in light and in loaded frames
  stance_foot_friction_use_mean  over the stance foot's contacts in those frames: tangential / (mu x normal) force
                                (tangential: |f1| + |f2| for MuJoCo's pyramidal cone, whose limit that is; the norm
                                for an elliptic cone)
  stance_foot_friction_at_limit_frac   the fraction of those contacts above 0.95 of their friction cone
  stance_ankle_beyond_support_frac   fraction of the single-stance substeps whose stance ankle torque (roll or
                                pitch) lies outside what the foot can hold against the floor with the body's whole
                                weight on it (``mpc.ankle_support_limits`` at 1): torque that tips the foot onto an edge
  stance_ankle_roll_nm_p90 / _pitch_nm_p90   90th percentile of the stance ankle's |roll| and |pitch| torque
  saturated_servo_frac_swing_leg   fraction of (substep, servo) pairs of the swing leg at their torque limit
  saturated_servo_frac_stance_leg  ... of the stance leg
  saturated_servo_frac_torso       ... of abdomen and chest
  chattering_servo_frac_swing_leg / _stance_leg / _torso   ... at a torque limit in this substep and at the other
                                limit in the previous one (the torque flips between its limits: the
                                discretisation artefact that ``kv_cap`` removes, docs/correct.md)
  reward_pose_mean / _vel_mean / _com_mean   the paper's three reward factors, mean over every simulated frame
  vel_err_feet_share            the two ankles' share of the velocity error (the sum over joints in r_v)
  first_pass_failures           clips whose first pass failed, and at which frame
Usage: python benchmarks/correct_stance.py [--clips 6] [--config '{"ff_clip": 1.0}']
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))


def _phases(stance_xy) -> list[tuple[float, float]]:
    """Per run of consecutive single-stance frames on one foot (``stance_xy``: (foot, frame, xy at the frame's
    start, xy at its end) per frame): the path (sum of the per-frame displacements) and the net displacement."""
    out, run = [], []
    for rec in stance_xy + [None]:
        if run and (rec is None or rec[0] != run[-1][0] or rec[1] != run[-1][1] + 1):
            out.append((sum(float(np.linalg.norm(b - a)) for _, _, a, b in run),
                        float(np.linalg.norm(run[-1][3] - run[0][2]))))
            run = []
        if rec is not None:
            run.append(rec)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clips", type=int, default=6)
    ap.add_argument("--config", default="{}", help="JSON dict of MPCConfig overrides")
    args = ap.parse_args(argv)
    import mujoco

    import correct as B
    from physaug.humanoid import Retargeter, build_humanoid
    from physaug.kinematics.fk import resample
    from physaug.humanoid.mjcf import JOINT_BODIES
    from physaug.physics.correct.mpc import MPCConfig, MPCTracker, ankle_support_limits
    from physaug.physics.rewards import humanoid_reward, split_state

    cfg = MPCConfig.from_dict({"retries": 0, "fallback": None, **json.loads(args.config)})
    print(f"config_overrides: {json.loads(args.config)}")
    kicks = B.sets(False, None)["kicks"][:args.clips]
    frames = air = edge = 0
    tilt = []
    speed, slip, load = [], [], []  # per single-stance frame with the stance foot in contact
    use = []  # per stance-foot contact in those frames: |tangential force| / (mu * normal force)
    sat = {"swing_leg": [], "stance_leg": [], "torso": []}
    chat = {g: [] for g in sat}
    terms = {"pose": [], "vel": [], "com": []}
    feet_share = []
    fails = []
    beyond, roll, pitch = [], [], []  # per single-stance substep: the stance ankle's torque against the support
    ref_light = []  # per single-stance frame: the reference's implied load below half the weight
    load_std = []  # per single-stance phase: std of the substeps' normal force on the stance foot / weight
    phases = []  # per single-stance phase: the stance ankle's horizontal path and its net displacement (m)
    for i, m in enumerate(kicks):
        hum = build_humanoid(m.skeleton)
        ref = Retargeter(hum, m.skeleton).to_reference(resample(m, cfg.control_hz), feet=cfg.reference_feet)
        tk = MPCTracker(hum, cfg)
        tr = tk.track(ref, seed=i)
        if tr.failed_frame is not None:
            fails.append((i, int(tr.failed_frame)))
        n = len(tr.qpos)
        _, tm = humanoid_reward(tr.qpos, tr.qvel, hum.com(tr.qpos), ref.qpos[:n], ref.qvel[:n], ref.com[:n])
        for k in terms:
            terms[k].append(tm[k])
        _, w = split_state(tr.qpos, tr.qvel)
        _, rw = split_state(ref.qpos[:n], ref.qvel[:n])
        ev = np.sum((w - rw) ** 2, axis=-1).sum(axis=0)  # [16]: root, then the 15 joints
        feet = [1 + JOINT_BODIES.index("l_foot"), 1 + JOINT_BODIES.index("r_foot")]
        feet_share.append((ev[feet].sum(), ev.sum()))
        mm, d = tk.m, mujoco.MjData(tk.m)
        weight = float(mm.body_subtreemass[0] * -mm.opt.gravity[2])
        e = mujoco.MjData(mm)  # scratch: quantities of the current state
        d.qpos[:], d.qvel[:] = tr.qpos[0], tr.qvel[0]
        act = [mujoco.mj_id2name(mm, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in range(mm.nu)]
        lim = mm.actuator_forcerange[:, 1]
        support = ankle_support_limits(mm, 1.0)
        ankle = {s: mujoco.mj_name2id(mm, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{s}_foot_x") for s in "lr"}
        geom = {s: mujoco.mj_name2id(mm, mujoco.mjtObj.mjOBJ_GEOM, f"{s}_foot") for s in "lr"}
        body = {s: mujoco.mj_name2id(mm, mujoco.mjtObj.mjOBJ_BODY, f"{s}_foot") for s in "lr"}
        contact = np.asarray(ref.meta["contact"], dtype=float)
        prev = np.zeros(mm.nu, dtype=bool), np.zeros(mm.nu)  # the previous substep: at a limit, force
        az = np.gradient(np.gradient(ref.com[:, 2], 1.0 / cfg.control_hz), 1.0 / cfg.control_hz)
        gz = float(np.linalg.norm(mm.opt.gravity))
        sub_load, last = [], None  # the current phase's substep loads; the previous single-stance frame
        stance_xy = []  # per single-stance frame: (stance foot, frame, foot body xy at its start, at its end)
        goals = tk.substep_goals(tr.ctrl)  # the servo goal of each substep, as the tracker simulated them
        for t in range(len(tr.ctrl)):
            c = contact[t + 1] > 0.5
            single = c[0] != c[1]
            st = "l" if c[0] else "r"
            sw = "r" if st == "l" else "l"
            groups = {"swing_leg": [j for j, n in enumerate(act) if n.startswith(sw + "_") and "arm" not in n
                                    and "hand" not in n],
                      "stance_leg": [j for j, n in enumerate(act) if n.startswith(st + "_") and "arm" not in n
                                     and "hand" not in n],
                      "torso": [j for j, n in enumerate(act) if n.startswith(("abdomen", "chest"))]}
            e.qpos[:], e.qvel[:] = d.qpos, d.qvel
            mujoco.mj_kinematics(mm, e)
            p0 = e.xpos[body[st]][:2].copy()
            if sub_load and not (single and last is not None and last == (st, t - 1)):
                load_std.append(np.std(sub_load) / weight)
                sub_load = []
            if single:
                ref_light.append((gz + az[t + 1]) / gz < 0.5)
                last = (st, t)
            for s in range(tk.nsub):
                d.ctrl[:] = goals[t, s]
                mujoco.mj_step(mm, d)
                if single:  # the normal force on the stance foot after this substep
                    e.qpos[:], e.qvel[:], e.ctrl[:], e.qacc_warmstart[:] = d.qpos, d.qvel, d.ctrl, d.qacc_warmstart
                    mujoco.mj_forward(mm, e)
                    f6, fz = np.zeros(6), 0.0
                    for k in range(e.ncon):
                        if geom[st] in (e.contact[k].geom1, e.contact[k].geom2):
                            mujoco.mj_contactForce(mm, e, k, f6)
                            fz += f6[0]
                    sub_load.append(fz)
                at = np.abs(d.actuator_force) >= lim * (1 - 1e-6)
                flip = at & prev[0] & (np.sign(d.actuator_force) == -np.sign(prev[1]))
                prev = at, d.actuator_force.copy()
                if single:
                    tau, sl = d.actuator_force[ankle[st]:ankle[st] + 2], support[f"{st}_foot"][:2]
                    beyond.append(bool(np.any((tau < sl[:, 0]) | (tau > sl[:, 1]))))
                    roll.append(abs(tau[0]))
                    pitch.append(abs(tau[1]))
                    for g, js in groups.items():
                        sat[g].append(at[js].mean())
                        chat[g].append(flip[js].mean())
            if single:
                frames += 1
                n = sum(1 for k in range(d.ncon) if geom[st] in (d.contact[k].geom1, d.contact[k].geom2))
                air += n == 0
                # ``e`` holds the state at the frame's end, its contacts, forces and velocities computed afresh by the
                # last substep's mj_forward (after mj_step MjData holds those of the step's start)
                stance_xy.append((st, t, p0, e.xpos[body[st]][:2].copy()))
                ks = [k for k in range(e.ncon) if geom[st] in (e.contact[k].geom1, e.contact[k].geom2)]
                if ks:  # the foot's speed over the control step, its slip at the contacts, the floor's normal force
                    f6, v6 = np.zeros(6), np.zeros(6)
                    fn = 0.0
                    # 6-D velocity at the body's centre of mass (xipos), world orientation
                    mujoco.mj_objectVelocity(mm, e, mujoco.mjtObj.mjOBJ_BODY, body[st], v6, 0)
                    vp = []
                    for k in ks:
                        mujoco.mj_contactForce(mm, e, k, f6)  # contact frame: normal, then the two tangents
                        fn += f6[0]
                        if f6[0] > 1e-9:  # a pyramidal cone's limit is |f1| + |f2| = mu fn, an elliptic one's the norm
                            ft = (abs(f6[1]) + abs(f6[2]) if mm.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
                                  else np.hypot(f6[1], f6[2]))
                            use.append(ft / (e.contact[k].friction[0] * f6[0]))
                        r = e.contact[k].pos - e.xipos[body[st]]
                        vp.append(np.linalg.norm((v6[3:] + np.cross(v6[:3], r))[:2]))
                    speed.append(np.linalg.norm(e.xpos[body[st]][:2] - p0) * cfg.control_hz)
                    slip.append(float(np.mean(vp)))
                    load.append(fn / weight)
                edge += 1 <= n <= 2
                up = d.xmat[body[st]].reshape(3, 3)[:, 2]
                tilt.append(np.degrees(np.arccos(np.clip(up[2], -1.0, 1.0))))
        if sub_load:
            load_std.append(np.std(sub_load) / weight)
        phases += _phases(stance_xy)
        tk.close()
    print(f"clips: {len(kicks)}")
    print(f"single_stance_frames: {frames}")
    print(f"stance_foot_airborne_frac: {air / max(frames, 1):.3f}")
    print(f"stance_foot_edge_frac: {edge / max(frames, 1):.3f}")
    print(f"stance_foot_tilt_deg_mean: {np.mean(tilt):.1f}")
    speed, slip, load = np.asarray(speed), np.asarray(slip), np.asarray(load)
    light = load < 0.5
    print(f"stance_ankle_speed_mps_mean: {speed.mean():.3f}")
    ph = np.asarray(phases)
    print(f"stance_phases: {len(ph)}")
    print(f"stance_ankle_path_mm_per_phase_mean: {1000 * ph[:, 0].mean():.1f}")
    print(f"stance_ankle_net_mm_per_phase_mean: {1000 * ph[:, 1].mean():.1f}")
    print(f"stance_ankle_path_over_net: {ph[:, 0].sum() / max(ph[:, 1].sum(), 1e-12):.2f}")
    print(f"stance_foot_slip_mps_mean: {slip.mean():.3f}")
    print(f"stance_foot_slip_mps_p90: {np.percentile(slip, 90):.3f}")
    print(f"stance_foot_light_frac: {light.mean():.3f}")
    print(f"stance_foot_light_frac_reference: {np.mean(ref_light):.3f}")
    print(f"stance_foot_load_std_over_weight: {np.mean(load_std):.3f}")
    use = np.asarray(use)
    print(f"stance_foot_friction_use_mean: {use.mean():.3f}")
    print(f"stance_foot_friction_at_limit_frac: {np.mean(use > 0.95):.3f}")
    for name, sel in (("light", light), ("loaded", ~light)):
        print(f"stance_foot_slip_mps_mean_{name}: {slip[sel].mean() if sel.any() else float('nan'):.3f}")
    print(f"stance_ankle_beyond_support_frac: {np.mean(beyond):.3f}")
    print(f"stance_ankle_roll_nm_p90: {np.percentile(roll, 90):.1f}")
    print(f"stance_ankle_pitch_nm_p90: {np.percentile(pitch, 90):.1f}")
    for g, v in sat.items():
        print(f"saturated_servo_frac_{g}: {np.mean(v):.3f}")
    for g, v in chat.items():
        print(f"chattering_servo_frac_{g}: {np.mean(v):.3f}")
    for k, v in terms.items():
        print(f"reward_{k}_mean: {np.concatenate(v).mean():.3f}")
    fs = np.asarray(feet_share)
    print(f"vel_err_feet_share: {fs[:, 0].sum() / fs[:, 1].sum():.3f}")
    print(f"first_pass_failures: {fails}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
