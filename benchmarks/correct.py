"""Benchmark of the physics corrector (sampling MPC): success, MPJPE, reward, realtime factor, plausibility.

Sets (full): all HDM05 kickLFront1Reps takes, 10 CMU walks, the CMU cartwheels 49_06 and 49_07 (cgspeed
BVH, T-pose frame dropped), 10 IK-augmented kicks (:func:`heldout_ik_kicks`: configs/ik/hdm05_kickLFront1Reps.toml,
seed 0, two from each of actor tr's five kickLFront1Reps takes, the actor the PPO kick policy holds out; the same
set benchmarks/ppo.py compares on). --quick: 3 kicks, 2 walks, 3 IK kicks (one from each of tr's first three
takes), the first 4 s of each clip.

Prints ``name: value`` lines per set: success_rate, mpjpe_cm (root-aligned, on successes; ``nan`` when none),
body_err_cm (world frame, all clips), reward_mean (and reward_mean_mean_reading: the same frames with DeepMimic's
normalised joint weights, physaug.physics.rewards "mean", the reading MotionAug's 0.7 is on), realtime_factor (seconds of motion per wall second, this
process: mujoco.rollout on 2 threads; with --batch: the whole set through correct_files with 2 worker processes,
as `physaug correct` runs), physics_steps_per_motion_s (MuJoCo steps per simulated second of motion, retries
and fallback attempts included: the part of the speed that does not depend on the machine's load),
physics_steps_per_s and physics_steps_per_s_clip_range (the physics steps per wall second the machine ran them at,
over the set and the lowest and highest clip; realtime_factor is about physics_steps_per_s / physics_steps_per_motion_s),
fallback_clips (clips that failed and were corrected once more with MPCConfig.fallback).

Motion quality, with the reference judge's definitions (``../shared/tools/judge.py``: the written motion in the
world frame at the source's frame rate, each motion on its own floor, no alignment): g_mpjpe_cm (global MPJPE of
the output against its input, every clip with an output; _successes: on successes), skate_mm_in / _out (foot
skating, mm/frame), skate_ratio_in / _out, jerk_ratio (the output's jerk over the input's, mean over clips),
penetration_mm and floating_mm in / out, on successful clips (all if none) for the last three. Lower is better for
every one. With ../shared/tools/judge.py present, ``judge_*`` lines repeat them from the judge itself, reading both
motions written to files in their source's format (AMC with its ASF, or BVH) with its own readers.
skate_contact_mm (in -> out, reduction): skating on the reference's contact labels instead of a height test
(plausibility.contact_skating: the foot joints' horizontal displacement per frame while the reference has that
foot in contact), so that input and output are scored on the same frames and joints.
penetration_real_mm / floating_real_mm (in -> out, reduction): each motion against the floor it stands on: the
input against its capture floor (``--input-floor``, default 0: the lab floor of HDM05 and CMU, which every set here
comes from; tests/test_c3d_alignment.py checks it against the C3D markers), the output against the simulated plane
itself (runner.simulated_plane), so a skeleton joint below either floor counts as penetration.

--against JSON corrects every clip a second time with another set of overrides, back to back with the first
(alternating which goes first), and prints per set ``against_success_rate``, ``against_mpjpe_cm``,
``against_physics_steps_per_motion_s``, ``against_realtime_factor`` and ``speedup_vs_against`` (the
against-config's wall seconds over the config's): a paired speed comparison, since this host's step rate drifts
up to 2x within minutes and two runs one after another do not compare.
"""
from __future__ import annotations

import argparse
import glob
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
from physaug.io.datasets import shared_data_dir  # noqa: E402

DATA = shared_data_dir()  # $PHYSAUG_SHARED, else ../shared/data beside the repository
WALKS = ["07_01", "07_02", "07_03", "07_06", "07_07", "08_01", "08_02", "08_03", "02_01", "06_01"]


def _clip(m, seconds):
    if seconds is None:
        return m
    n = min(m.n_frames, int(round(seconds * m.fps)) + 1)
    return m.replace(root_pos=m.root_pos[:n], rotations=m.rotations[:n])


def sets(quick: bool, seconds):
    from physaug.correction.runner import load_input

    kicks = sorted(glob.glob(str(DATA / "hdm05/cut/kickLFront1Reps/*.amc")))
    walks = [DATA / f"cmu/amc/{w}.amc" for w in WALKS]
    carts = [DATA / "cmu/bvh_cgspeed/49_06.bvh", DATA / "cmu/bvh_cgspeed/49_07.bvh"]
    if quick:
        kicks, walks, carts = kicks[::10][:3], walks[:2], []
    out = {"kicks": [load_input(f) for f in kicks], "walks": [load_input(f) for f in walks],
           "cartwheels": [load_input(f, drop_first=True) for f in carts]}
    out["ik_kicks"] = heldout_ik_kicks(quick)
    return {k: [_clip(m, seconds) for m in v] for k, v in out.items() if v}


def heldout_ik_kicks(quick: bool = False) -> list:
    """IK kicks (configs/ik/hdm05_kickLFront1Reps.toml, seed 0) of HDM05 actor tr, the held-out actor: two from each
    of its five kickLFront1Reps takes (``quick``: one from each of the first three), named ``ik_<take>_<index>``."""
    from physaug.augment.ik import augment, load_spec
    from physaug.correction.runner import load_input

    spec = load_spec(ROOT / "configs/ik/hdm05_kickLFront1Reps.toml")
    takes = sorted(glob.glob(str(DATA / "hdm05/cut/kickLFront1Reps/HDM_tr_*.amc")))
    out = []
    for f in takes[:3] if quick else takes:
        for r in augment(load_input(f), spec, n=1 if quick else 2, seed=0):
            out.append(r.motion.replace(source=f"ik_{Path(f).stem}_{r.index}"))
    return out


def _corrected_s(r):
    """Seconds of motion a row counts as corrected: the whole clip on success, else what was simulated."""
    return r["duration_s"] if r["success"] else (r["simulated_frames"] - 1) / r["fps"]


def _steps_per_motion_s(rows):
    """MuJoCo steps per simulated second of motion over ``rows``, retries included."""
    sim_s = sum((r["simulated_frames"] - 1) / r["fps"] for r in rows)
    return sum(r["physics_steps"] for r in rows) / max(sim_s, 1e-9)


def _overrides(ap, text, flag):
    """A JSON dict of MPCConfig overrides from the command line, or one clear argparse error."""
    import json

    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        ap.error(f"{flag}: not JSON ({e}): {text!r}")
    if not isinstance(d, dict):
        ap.error(f"{flag}: expected a JSON object of MPCConfig knobs, got {text!r}")
    return d


def _batch(name, motions, cfg, seed=0, input_floor=None):
    """The set through ``correct_files`` (2 workers, run seed ``seed``): its manifest rows and the wall seconds."""
    import tempfile

    from physaug.io import save_motion
    from physaug.io.manifest import read_manifest
    from physaug.correction import correct_files

    with tempfile.TemporaryDirectory() as tmp:
        files = []
        for i, m in enumerate(motions):
            files.append(Path(tmp) / "in" / f"{name}{i:02d}.npz")
            save_motion(m.replace(meta={}), files[-1])
        t0 = time.perf_counter()
        correct_files(files, Path(tmp) / "out", config=cfg, seed=seed, workers=2, progress=False, report=False,
                      input_floor=input_floor)
        wall = time.perf_counter() - t0
        rows = [r for r in read_manifest(Path(tmp) / "out" / "manifest.jsonl") if r.get("status") == "ok"]
    for r in rows:
        print(f"  {name} {Path(str(r['source'])).name}: success={r['success']} "
              f"mpjpe_cm={100 * r['mpjpe_m']:.1f} reward={r['reward_mean']:.3f}", flush=True)
    return rows, wall


def _judge_module():
    """``../shared/tools/judge.py`` (the reference judge, its own readers) as a module, or None without it."""
    import importlib.util

    from physaug.io.datasets import shared_data_dir

    path = shared_data_dir().parent / "tools" / "judge.py"
    if not path.exists():
        return None
    spec = importlib.util.spec_from_file_location("judge", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _judged(judge, m_in, m_out) -> dict:
    """The judge's figures of one clip: both motions written in their source's format (AMC with its ASF, or BVH)
    and read back by the judge's own readers; global MPJPE, skate, skate ratio, jerk, penetration, floating."""
    import tempfile

    from physaug.io import save_motion

    asf = (m_in.skeleton.meta or {}).get("format") == "asf"
    ext = ".amc" if asf else ".bvh"
    with tempfile.TemporaryDirectory() as tmp:
        loaded = []
        for tag, m in (("in", m_in), ("out", m_out)):
            f = Path(tmp) / f"{tag}{ext}"
            save_motion(m.replace(meta={}), f)
            loaded.append(judge.load(str(f), str(f.with_suffix(".asf")) if asf else None))
    e, _ = judge.errors(*loaded)
    a, b = (judge.metrics(x) for x in loaded)
    return {"g_mpjpe_cm": float(e.mean() * 100), "skate_mm_in": a["skate_mm"], "skate_mm_out": b["skate_mm"],
            "skate_ratio_in": a["skate_ratio"], "skate_ratio_out": b["skate_ratio"],
            "jerk_ratio": b["jerk"] / max(a["jerk"], 1e-9), "penetration_mm_out": b["penetrate_mm"],
            "floating_mm_in": a["float_mm"], "floating_mm_out": b["float_mm"]}


def _fallback_note(r: dict) -> str:
    """`` fallback=...``: what the fallback attempt of a clip that failed did (empty when none was made)."""
    fb = r.get("fallback")
    if not fb:
        return ""
    other = fb["other_failed_frame"]
    return (f" fallback={'kept' if fb['used'] else 'not kept'} (other attempt: failed frame {other}, "
            f"{fb['other_retries']} retries, {fb['other_physics_steps']} steps)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="small sets, 4-s clips (< 5 min)")
    ap.add_argument("--seconds", type=float, help="cut clips to this length (default: full; --quick: 4)")
    ap.add_argument("--seed", type=int, default=0, help="planner seed offset (clip i gets seed*1000 + i; with --batch the run seed of correct_files, which mixes it with the file name; default 0)")
    ap.add_argument("--samples", type=int)
    ap.add_argument("--horizon", type=int)
    ap.add_argument("--save", help="folder to save corrected IK kicks (npz) for pictures")
    ap.add_argument("--sets", help="comma-separated subset of kicks,walks,cartwheels,ik_kicks")
    ap.add_argument("--config", help="JSON dict of MPCConfig overrides, e.g. '{\"samples\": 16}'")
    ap.add_argument("--against", help="JSON dict of MPCConfig overrides to compare with, clip by clip, back to back")
    ap.add_argument("--input-floor", type=float, default=0.0,
                    help="capture floor height of the inputs (m; default 0, the lab floor of HDM05 and CMU)")
    ap.add_argument("--batch", action="store_true",
                    help="correct each set as `physaug correct` does: correct_files with 2 worker processes of one "
                         "rollout thread each; realtime_factor = seconds of motion / wall seconds of the whole set")
    args = ap.parse_args(argv)
    from physaug.errors import ValidationError
    from physaug.correction import MPCConfig, correct_motion

    if args.against and args.batch:
        ap.error("--against compares clip by clip in this process; it does not go with --batch")
    kw = {k: v for k, v in {"samples": args.samples, "horizon": args.horizon}.items() if v is not None}
    kw_b = dict(kw)
    if args.config:
        kw.update(_overrides(ap, args.config, "--config"))
    try:
        cfg = MPCConfig.from_dict(kw)
        cfg.validate()
        cfg_b = None
        if args.against:
            cfg_b = MPCConfig.from_dict({**kw_b, **_overrides(ap, args.against, "--against")})
            cfg_b.validate()
    except (ValidationError, TypeError) as e:
        ap.error(str(e))
    seconds = args.seconds if args.seconds is not None else (4.0 if args.quick else None)
    t_all = time.perf_counter()
    print(f"loadavg_start: {os.getloadavg()[0]:.2f}")
    print(f"config: samples={cfg.samples} horizon={cfg.horizon} replan_every={cfg.replan_every} "
          f"knots={cfg.knots} nthread={cfg.nthread}")
    print(f"config_overrides: {kw}")
    want = set(args.sets.split(",")) if args.sets else None
    judge = _judge_module()
    for name, motions in sets(args.quick, seconds).items():
        if want is not None and name not in want:
            continue
        rows, mp = [], []
        dur = wall = 0.0
        if args.batch:
            rows, wall = _batch(name, motions, cfg, args.seed, args.input_floor)
            motions = []
        for r in rows:
            dur += _corrected_s(r)
            if r["success"]:
                mp.append(r["mpjpe_m"])
        rows_b, judged = [], []
        for i, m in enumerate(motions):
            if cfg_b is not None and i % 2:  # the against-config first on odd clips: no order bias
                rows_b.append(correct_motion(m, config=cfg_b, seed=args.seed * 1000 + i).row)
            c = correct_motion(m, config=cfg, seed=args.seed * 1000 + i, input_floor=args.input_floor)
            if cfg_b is not None and not i % 2:
                rows_b.append(correct_motion(m, config=cfg_b, seed=args.seed * 1000 + i).row)
            r = c.row
            rows.append(r)
            if judge is not None:
                judged.append(_judged(judge, m, c.motion))
            dur += _corrected_s(r)
            wall += r["wall_s"]
            if r["success"]:
                mp.append(r["mpjpe_m"])
            if args.save and name == "ik_kicks":
                from physaug.io import save_motion

                Path(args.save).mkdir(parents=True, exist_ok=True)
                save_motion(c.motion.replace(meta={}), Path(args.save) / f"ik{i}_corrected.npz")
                save_motion(m, Path(args.save) / f"ik{i}_input.npz")
            print(f"  {name}[{i}] {m.source and Path(str(m.source)).name}: success={r['success']} "
                  f"failed_s={None if r['failed_frame'] is None else round(r['failed_frame'] / r['fps'], 2)} "
                  f"({r.get('failure')}) "
                  f"err_cm={100 * r['body_error_mean_m']:.1f} mpjpe_cm={100 * r['mpjpe_m']:.1f} "
                  f"reward={r['reward_mean']:.3f} rtf={r['realtime_factor']:.2f} retries={r.get('retries', 0)} "
                  f"{[(e['failed'], e['why']) for e in r.get('retry_log', [])] or ''}"
                  + _fallback_note(r), flush=True)
        succ = np.mean([r["success"] for r in rows])
        print(f"{name}_fallback_clips: {sum(1 for r in rows if r.get('fallback'))}")

        ok = [r for r in rows if r["success"]]
        prow = ok or rows  # plausibility of the corrected motions: on successes (failures fall over)

        def avg(key, side):
            return float(np.mean([r[side][key] for r in prow]))

        print(f"{name}_plausibility_on: {'successes' if ok else 'all (no success)'}")

        print(f"{name}_clips: {len(rows)}")
        print(f"{name}_success_rate: {succ:.3f}")
        print(f"{name}_clips_retried: {sum(1 for r in rows if r.get('retries', 0))}")
        print(f"{name}_mpjpe_cm: {100 * np.mean(mp):.2f}" if mp else f"{name}_mpjpe_cm: nan")
        print(f"{name}_body_err_cm: {100 * np.mean([r['body_error_mean_m'] for r in rows]):.2f}")
        print(f"{name}_reward_mean: {np.mean([r['reward_mean'] for r in rows]):.3f}")
        if all("reward_mean_mean_reading" in r for r in rows):  # rows of older runs lack it
            print(f"{name}_reward_mean_mean_reading: {np.mean([r['reward_mean_mean_reading'] for r in rows]):.3f}")
        print(f"{name}_realtime_factor: {dur / max(wall, 1e-9):.3f}")
        # the machine-independent part of the speed: physics steps per second of motion simulated
        print(f"{name}_physics_steps_per_motion_s: {_steps_per_motion_s(rows):.0f}")
        # ... and the machine's part: the physics steps per wall second it ran at over the set, and clip by clip
        # (their spread is the host's drift: the same clip's steps are the same on every host)
        rate = [r["physics_steps"] / r["wall_s"] for r in rows if r.get("wall_s")]
        print(f"{name}_physics_steps_per_s: {sum(r['physics_steps'] for r in rows) / max(wall, 1e-9):.0f}")
        if rate:
            print(f"{name}_physics_steps_per_s_clip_range: {min(rate):.0f}-{max(rate):.0f}")
        # the judge's figures (world frame, source rate, each motion on its own floor): from the rows, whose before /
        # after are physaug's plausibility with the judge's definitions, over every clip with an output ...
        g = [r["g_mpjpe_m"] for r in rows if "g_mpjpe_m" in r]
        if g:
            print(f"{name}_g_mpjpe_cm: {100 * np.mean(g):.2f}")
            print(f"{name}_g_mpjpe_cm_successes: {100 * np.mean([r['g_mpjpe_m'] for r in ok]):.2f}" if ok
                  else f"{name}_g_mpjpe_cm_successes: nan")
            print(f"{name}_skate_ratio_in: {np.mean([r['before']['skate_ratio'] for r in rows]):.3f}")
            print(f"{name}_skate_ratio_out: {np.mean([r['after']['skate_ratio'] for r in rows]):.3f}")
            print(f"{name}_jerk_ratio: {np.mean([r['jerk_ratio'] for r in rows]):.2f}")
        # ... and the judge itself on the written files (../shared/tools/judge.py, its own readers), clip by clip
        for key in (judged[0] if judged else {}):
            print(f"{name}_judge_{key}: {np.mean([d[key] for d in judged]):.3f}")
        real = ("before_real_floor", "after_real_floor")  # --input-floor: each motion on the floor it stands on
        for key, lab, sides in (("skate_mm_per_frame", "skate_mm", ("before", "after")),
                                ("skate_contact_mm_per_frame", "skate_contact_mm", ("before", "after")),
                                ("penetration_mm", "penetration_mm", ("before", "after")),
                                ("floating_mm", "floating_mm", ("before", "after")),
                                ("penetration_mm", "penetration_real_mm", real),
                                ("floating_mm", "floating_real_mm", real)):
            if not all(s in r and key in r[s] for r in prow for s in sides):
                continue  # skating on contacts needs the reference's contact labels (reference_feet "contact")
            b, a = avg(key, sides[0]), avg(key, sides[1])
            red = 100.0 * (b - a) / b if b > 0.1 else float("nan")  # nan: the input has (almost) none
            print(f"{name}_{lab}_in: {b:.2f}")
            print(f"{name}_{lab}_out: {a:.2f}")
            print(f"{name}_{lab}_reduction_pct: {red:.1f}")
        if rows_b:
            mp_b = [r["mpjpe_m"] for r in rows_b if r["success"]]
            dur_b = sum(_corrected_s(r) for r in rows_b)
            wall_b = sum(r["wall_s"] for r in rows_b)
            print(f"{name}_against_success_rate: {np.mean([r['success'] for r in rows_b]):.3f}")
            print(f"{name}_against_clips_retried: {sum(1 for r in rows_b if r.get('retries', 0))}")
            print(f"{name}_against_mpjpe_cm: {100 * np.mean(mp_b):.2f}" if mp_b else f"{name}_against_mpjpe_cm: nan")
            print(f"{name}_against_physics_steps_per_motion_s: {_steps_per_motion_s(rows_b):.0f}")
            print(f"{name}_against_realtime_factor: {dur_b / max(wall_b, 1e-9):.3f}")
            print(f"{name}_speedup_vs_against: {wall_b / max(wall, 1e-9):.3f}")
        print(f"{name}_loadavg: {os.getloadavg()[0]:.2f}", flush=True)
    print(f"wall_s: {time.perf_counter() - t_all:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
