"""Correct motion files by physics: one clip -> one corrected file + curves + a manifest row.

:func:`correct_motion` is the pure part (Motion in, :class:`Correction` out).
:func:`correct_files` runs a batch: clips are computed in worker processes
(local, ``concurrent.futures``) or Ray tasks (``ray_address``), and the *driver*
writes every output atomically and appends its manifest row, so a cluster needs
no shared file system, a rerun skips the clips the manifest lists whose files
exist, and a killed run never leaves a partial file. A file that cannot be read
or mapped, or that no body can follow (:func:`physaug.io.batch.input_fault`), gets a
``status: "rejected"`` row saying why, and the batch carries on. Names, manifest
keys, the folder lock and the exit codes are those of :mod:`physaug.io.batch`.

Seeds: clip ``f`` is corrected with ``seed_for(seed, stem)`` (crc32 of the stem
mixed with the run seed), so its result does not depend on the order, the
worker count or the backend (local or Ray): bit for bit.
"""
from __future__ import annotations

import dataclasses
import functools
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from physaug.errors import PhysaugError, ValidationError
from physaug.io.batch import seed_for  # noqa: F401 - the clip seed, part of this module's interface

log = logging.getLogger("physaug.correct")

METHODS = ("mpc", "ppo")  #: the trackers: the sampling MPC and a trained policy (physaug.physics.tracking.Tracker)


@dataclass
class Correction:
    """One corrected clip."""

    motion: Any  #: corrected Motion on the source skeleton (3-dof where the source joint had fewer)
    reference: Any  #: the ReferenceTrajectory tracked
    track: Any  #: physaug.physics.tracking.TrackResult
    mpjpe: np.ndarray  #: [T] m, root-aligned mean per-body position error (control rate)
    before: dict  #: plausibility of the input at its frame rate, on its own floor (the judge's figures)
    after: dict  #: plausibility of the corrected motion at the same rate, on its own floor
    floor: float  #: the input's own floor (source units, physaug Y): ``before`` is scored on it
    row: dict = field(default_factory=dict)
    floor_sim: float = float("nan")  #: the simulated floor in source units, at the skeleton's lowest joint
    #: the simulated humanoid at the written frames, for rendering (``physaug render-sim``): ``qpos [F, 67]``
    #: (MuJoCo frame), ``fps``, ``model_xml``, ``offset [3]`` and ``scale`` (the retarget's: source root =
    #: ``M^T (pelvis - offset) / scale``), ``source``; None where the frames are not simulated states
    sim: dict | None = None


def load_input(path: str | Path, *, skeleton: str | Path | None = None, drop_first: bool | None = None):
    """Read a motion file; ``drop_first`` (default: for BVH files from cgspeed) drops frame 1 (T-pose)."""
    from physaug.io import load_motion

    p = Path(path)
    m = load_motion(p, skeleton=skeleton)
    if drop_first is None:
        drop_first = p.suffix.lower() == ".bvh" and _is_tpose(m)
    if drop_first and m.n_frames > 2:
        m = m.replace(root_pos=m.root_pos[1:], rotations=m.rotations[1:])
    return m


def _is_tpose(m) -> bool:
    """First frame is (nearly) the rest pose while the second is not (the cgspeed BVH T-pose)."""
    from physaug import rotations as R

    if m.n_frames < 3:
        return False
    a0 = R.angle_between(m.rotations[0, 1:], np.broadcast_to(R.identity(), m.rotations[0, 1:].shape))
    a1 = R.angle_between(m.rotations[1, 1:], np.broadcast_to(R.identity(), m.rotations[1, 1:].shape))
    return float(np.max(a0)) < 1e-3 and float(np.max(a1)) > 1e-2


def full_dof_skeleton(skeleton, joints: Sequence[int]):
    """The skeleton with three rotational dofs (``zyx``, limits dropped) on ``joints`` that have fewer, so that
    AMC files keep the humanoid's ball-joint rotations exactly (as the IK augmenter does)."""
    orders = list(skeleton.rot_orders)
    limits = list(skeleton.limits) if skeleton.limits is not None else [None] * skeleton.n_joints
    changed = []
    for j in joints:
        if j and len(orders[j]) < 3:
            orders[j] = "zyx"
            limits[j] = None
            changed.append(skeleton.joint_names[j])
    if not changed:
        return skeleton
    meta = dict(skeleton.meta)
    meta["physics_full_dofs"] = changed
    return skeleton.replace(rot_orders=tuple(orders), limits=tuple(limits), meta=meta)


def _input_floor(value) -> float | None:
    """``value`` as a finite height in metres (None stays None), or one ValidationError."""
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if not np.isfinite(v):
        raise ValidationError(f"correct: the input floor (--input-floor) must be a finite height in metres, "
                              f"got {value!r}")
    return v


def correct_motion(motion, *, config=None, seed: int = 0, method: str = "mpc", progress: Callable | None = None,
                   humanoid=None, policy=None, input_floor: float | None = None, checkpoint=None) -> Correction:
    """Correct one Motion by physics (see docs/correct.md): track it (:func:`track_motion`), map the simulated
    humanoid back onto its skeleton (:func:`map_back`) and score both (``physaug.evaluate.correction``).

    ``input_floor``: the height (m, physaug Y) of the floor the input was captured on, where it is known (0 for
    HDM05 and CMU: their lab floor is the capture volume's y = 0, checked against the C3D markers). With it the row
    also scores both motions against the floor each stands on: ``before_real_floor`` (the input against that
    floor) and ``after_real_floor`` (the corrected motion against the simulated plane, ``floor_plane_m``), so a
    skeleton joint below either counts as penetration. ``before`` / ``after`` stay on the estimated floors.
    ``checkpoint``: a :class:`physaug.physics.tracking.Checkpoint` the tracker saves its state to inside the
    clip and resumes from (the sampling corrector; a policy's one rollout ignores it)."""
    from physaug.evaluate.correction import score_correction

    _check_method(method)
    input_floor = _input_floor(input_floor)
    t = track_motion(motion, config=config, seed=seed, method=method, progress=progress, humanoid=humanoid,
                     policy=policy, checkpoint=checkpoint)
    back = map_back(motion, t)
    xpos, _ = t.humanoid.fk_mat(t.track.qpos)
    contact = t.reference.meta.get("contact") if hasattr(t.reference.meta, "get") else None
    contact = None if contact is None else np.asarray(contact, dtype=float)
    scores = score_correction(motion, back.motion, xpos=xpos, ref_xpos=t.reference.xpos, contact=contact,
                              contact_fps=t.reference.fps, input_floor=input_floor,
                              floor_plane=None if input_floor is None else back.floor_plane)
    row = _row(t, back, scores, method, seed)
    out = back.motion
    row.update({"output_fps": float(out.fps), "output_frames": int(out.n_frames),
                "output_simulated": bool(back.simulated)})
    if t.bundle is not None:
        tr = t.track
        row.update({"policy": t.bundle.path, "ppo_mean_reward": float(tr.info["ppo_mean_reward"]),
                    "ppo_success": bool(tr.info["ppo_success"]), "feedforward": bool(tr.info["feedforward"])})
    sim = None
    if back.simulated:
        sim = {"qpos": back.qpos, "fps": float(out.fps), "model_xml": t.humanoid.xml,
               "offset": np.asarray(t.reference.offset, dtype=float), "scale": float(t.retargeter.scale),
               "source": Path(str(motion.source or "")).name}  # the name only: the file stays the same wherever it runs
    return Correction(motion=out, reference=t.reference, track=t.track, mpjpe=scores.mpjpe, before=scores.before,
                      after=scores.after, floor=scores.floor, row=row, floor_sim=back.floor_sim, sim=sim)


def _check_method(method: str) -> None:
    if method not in METHODS:
        raise ValidationError(f"correct: unknown method {method!r} (available: {', '.join(METHODS)})")


@dataclass(frozen=True)
class Tracked:
    """One motion tracked by a corrector (:func:`track_motion`)."""

    track: Any  #: :class:`physaug.physics.tracking.TrackResult`
    reference: Any  #: the ReferenceTrajectory tracked
    source_ctrl: Any  #: the input Motion at the control rate (the frames tracked)
    retargeter: Any  #: the Retargeter between the input's skeleton and the humanoid
    humanoid: Any  #: the HumanoidModel simulated
    config: Any  #: the MPCConfig in effect (with a policy: its actuation)
    bundle: Any = None  #: the PolicyBundle (method "ppo"), else None


def track_motion(motion, *, config=None, seed: int = 0, method: str = "mpc", progress: Callable | None = None,
                 humanoid=None, policy=None, checkpoint=None) -> Tracked:
    """Retarget ``motion`` to the humanoid at the control rate and track it with ``method``'s tracker: the sampling
    corrector (:func:`physaug.physics.mpc.make_tracker`, its fallback attempt included) or a trained policy
    (:class:`physaug.physics.ppo.correct.PPOTracker`, on the policy's own humanoid and actuation)."""
    from physaug.humanoid import Retargeter, build_humanoid
    from physaug.kinematics.fk import resample
    from physaug.physics.mpc import MPCConfig, make_tracker

    _check_method(method)
    cfg = config or MPCConfig()
    bundle = None
    if method == "ppo":  # a trained policy (physaug train-policy): its own humanoid and rates
        from physaug.physics.ppo.correct import load_policy

        if policy is None:
            raise ValidationError("correct --method ppo needs --policy CKPT")
        bundle = policy if not isinstance(policy, (str, os.PathLike)) else load_policy(policy)
        cfg = dataclasses.replace(cfg, actuation=bundle.env.actuation)  # the rates and references it was trained on
        hum = humanoid or bundle.build_humanoid()
    else:
        hum = humanoid or build_humanoid(motion.skeleton)
    rt = Retargeter(hum, motion.skeleton)
    src_ctrl = resample(motion, cfg.actuation.control_hz)  # the frames the humanoid tracks
    ref = rt.to_reference(src_ctrl, feet=cfg.actuation.reference_feet)
    if ref.n_frames < 3:
        raise ValidationError(f"correct: {motion.source or 'motion'} is too short ({ref.n_frames} frames at "
                              f"{cfg.actuation.control_hz:g} Hz)")
    cfg.validate()  # the fallback knobs are read before a tracker would validate them
    if bundle is not None:
        from physaug.physics.ppo.correct import PPOTracker

        tracker = PPOTracker(bundle, hum, criteria=cfg.criteria(), nthread=cfg.nthread)
    else:
        tracker = make_tracker(hum, cfg)
    try:
        tr = tracker.track(ref, seed=seed, progress=progress, checkpoint=checkpoint)
    finally:
        tracker.close()
    return Tracked(track=tr, reference=ref, source_ctrl=src_ctrl, retargeter=rt, humanoid=hum, config=cfg,
                   bundle=bundle)


@dataclass(frozen=True)
class MappedBack:
    """A tracked motion on the input's skeleton (:func:`map_back`), at the input's frame rate."""

    motion: Any  #: the corrected Motion (3-dof where the source joint had fewer)
    skeleton: Any  #: its skeleton
    floor_sim: float  #: the simulated floor in source units, at the skeleton's lowest joint
    floor_plane: float  #: the simulated plane z = 0 in source units
    toe_frames: int  #: (frame, toe) pairs whose toe was bent up onto the floor
    #: [F, 67] the humanoid's state at each frame of ``motion`` (MuJoCo frame)
    qpos: Any = None
    #: True: every frame is a simulated physics state (the tracker recorded its physics steps); False: the frames
    #: between control samples are interpolated (a tracker that records only its control steps)
    simulated: bool = True


def map_back(motion, t: Tracked, method: str | None = None) -> MappedBack:
    """The simulated humanoid of ``t`` on ``motion``'s skeleton at ``motion``'s frame rate: each frame the physics
    state at its time (:func:`physaug.physics.tracking.states_at`); joints the humanoid lacks (clavicles, second
    spine bone, toes, fingers) keep the source's motion; with ``toe_floor`` the toes are bent up where their tips
    would pass the simulated floor. A tracker without physics-step states is mapped at its control rate and
    resampled to the source's (``simulated`` False)."""
    from physaug.humanoid.mapping import floor_toes
    from physaug.kinematics.fk import resample
    from physaug.physics.tracking import states_at
    from physaug.types import Motion

    rt, ref, tr = t.retargeter, t.reference, t.track
    method = method or ("ppo" if t.bundle is not None else "mpc")
    simulated = getattr(tr, "qpos_sim", None) is not None
    if simulated:
        q = states_at(tr.qpos_sim, tr.sim_hz, motion.fps)
        q = q[:min(len(q), motion.n_frames)]
        fps, like = motion.fps, motion.slice(0, len(q))
    else:
        q, fps, like = tr.qpos, ref.fps, t.source_ctrl
    back = rt.to_motion(q, fps, offset=ref.offset, label=motion.label, source=motion.source, like=like)
    sk3 = full_dof_skeleton(motion.skeleton, sorted(rt.primary))
    meta = dict(back.meta)
    meta.update({"corrected_by": f"physaug correct --method {method}", "success": bool(tr.success)})
    out = Motion(sk3, back.fps, back.root_pos, back.rotations, label=motion.label, source=motion.source, meta=meta)
    if not simulated and abs(out.fps - motion.fps) > 1e-9:
        out = resample(out, motion.fps)
    floor_sim = simulated_floor(rt, ref)
    toe_frames = 0
    if t.config.toe_floor:  # the humanoid has no toes: bend the source's toes up where their tips would pass the floor
        out, toe_frames = floor_toes(out, floor_sim)
    return MappedBack(motion=out, skeleton=sk3, floor_sim=floor_sim, floor_plane=simulated_plane(rt, ref),
                      toe_frames=int(toe_frames), qpos=q if simulated else None, simulated=simulated)


def _row(t: Tracked, back: MappedBack, scores, method: str, seed: int) -> dict:
    """The manifest row of a correction (before the output's frame rate and the policy's fields)."""
    from physaug.physics.rewards import humanoid_reward

    tr, ref, hum = t.track, t.reference, t.humanoid
    succ = np.asarray(tr.body_error)
    # the same frames' reward with DeepMimic's normalised joint weights (physaug.physics.rewards, "mean"), the
    # reading MotionAug's 0.7 threshold is on
    nf = len(tr.qpos)
    xpos, xmat = hum.fk_mat(tr.qpos)
    rew_m, _ = humanoid_reward(tr.qpos, tr.qvel, hum.com(tr.qpos, xpos, xmat), ref.qpos[:nf], ref.qvel[:nf],
                               ref.com[:nf], joints="mean")
    s = scores.row()
    return {
        "method": method, "success": bool(tr.success), "fell": bool(tr.fell), "failed_frame": tr.failed_frame,
        "failure": tr.info.get("failure"), "retries": int(tr.info.get("retries", 0)),
        "retry_log": list(tr.info.get("retry_log", [])),  # per retry: failed frame, why, frame replanned from
        "fallback": tr.info.get("fallback"),  # the second attempt of a clip that failed (None: not needed)
        "frames": int(ref.n_frames), "simulated_frames": int(nf), "fps": float(ref.fps),
        "duration_s": (ref.n_frames - 1) / ref.fps,
        "reward_mean": float(np.mean(tr.reward[1:])) if len(tr.reward) > 1 else float(tr.reward[0]),
        "reward_mean_mean_reading": float(np.mean(rew_m[1:])) if nf > 1 else float(rew_m[0]),
        "body_error_mean_m": float(succ.mean()), "body_error_max_m": float(succ.max()),
        "mpjpe_m": s.pop("mpjpe_m"), "wall_s": float(tr.wall_s), "physics_steps": int(tr.physics_steps),
        "realtime_factor": ((nf - 1) / ref.fps) / max(tr.wall_s, 1e-9), "seed": int(seed),
        "mujoco_warnings": int(tr.info.get("mujoco_warnings", 0)),
        "residual_forces": bool(tr.info.get("residual_force", False)), **tr.assist_row(),
        "floor_m": s.pop("floor_m"),
        "floor_sim_m": back.floor_sim, "before": s.pop("before"), "after": s.pop("after"),
        "full_dof_joints": list(back.skeleton.meta.get("physics_full_dofs", [])),
        "toe_floor_frames": back.toe_frames,  # (frame, toe) pairs whose toe was bent up onto the floor
        **s,  # the scores on the real floors, where the capture floor is known
    }


def simulated_plane(rt, ref) -> float:
    """The MuJoCo floor plane (z = 0) in the source's coordinates (m, physaug Y): the back map puts the root at
    ``M^T (pelvis - offset) / scale``, so z = 0 is the source height ``-offset_z / scale``."""
    return float(-ref.offset[2] / rt.scale)


def simulated_floor(rt, ref) -> float:
    """The MuJoCo floor plane (z = 0) in the source's coordinates, at the level of the skeleton's lowest joint.

    The back map puts the root at ``M^T (pelvis - offset) / scale``, so z = 0 is the source height
    ``-offset_z / scale``; the skeleton's lowest joint (toe tip) sits above the sole of the
    humanoid's foot box, so the floor a kinematic metric should use is raised by that height,
    measured on the rest pose standing on z = 0 (flat feet: the same rule as ``estimate_floor``,
    which puts the lowest joint of the input on its floor)."""
    from physaug.conventions import UP_AXIS

    rest = rt.model.rest_qpos()[None]
    m = rt.to_motion(rest, ref.fps, offset=np.zeros(3))
    lowest = float(m.positions()[0, :, UP_AXIS].min())
    return simulated_plane(rt, ref) + lowest


# ---------------------------------------------------------------------------
# batch
# ---------------------------------------------------------------------------
def _rejected(path: str, why: str, error: str | None = None) -> dict:
    return {"status": "rejected", "path": path, "why": why, "error": error or why}


def _compute(task: dict, frames=None) -> dict:
    """Worker: correct one file; returns arrays + row (the driver writes). Never raises for bad input.

    ``task["checkpoint"]``: the clip's checkpoint file (None: none) and ``task["checkpoint_every"]`` its interval
    (s); ``frames``: a tqdm bar the clip's control steps are counted on (in-process runs)."""
    from physaug.io.batch import InputLimits, input_fault
    from physaug.physics.mpc import MPCConfig
    from physaug.physics.tracking import Checkpoint

    path = task["path"]
    t0 = time.perf_counter()
    try:
        cfg = MPCConfig.from_dict(task["config"])
        m = load_input(path, skeleton=task.get("skeleton"), drop_first=task.get("drop_first"))
        fault = input_fault(m, InputLimits(**task["limits"]))
        if fault is not None:
            return _rejected(path, fault)
        ckpt = task.get("checkpoint")
        ckpt = None if ckpt is None else Checkpoint(ckpt, task.get("checkpoint_every", 60.0))
        progress = None
        if frames is not None:
            frames.reset(total=max(1, int(round((m.n_frames - 1) / m.fps * cfg.actuation.control_hz))))
            frames.set_description(Path(path).name)
            progress = frames.update
        c = correct_motion(m, config=cfg, seed=task["seed"], method=task["method"], policy=task.get("policy"),
                           input_floor=task.get("input_floor"), checkpoint=ckpt, progress=progress)
    except (PhysaugError, ValueError, OSError) as e:
        msg = f"{type(e).__name__}: {e}"
        return _rejected(path, "non-finite input" if "non-finite" in str(e) else f"unreadable input: {e}", msg)
    except MemoryError:
        return _rejected(path, "unreadable input: its header asks for more memory than there is",
                         f"MemoryError: {path}: its header asks for more memory than there is")
    mo = c.motion
    return {"status": "ok", "path": path, "row": c.row, "wall_total_s": time.perf_counter() - t0,
            "motion": {"skeleton": mo.skeleton, "fps": mo.fps, "root_pos": mo.root_pos, "rotations": mo.rotations,
                       "label": mo.label, "source": mo.source, "meta": dict(mo.meta)},
            "curves": {"reward": c.track.reward, "body_error": c.track.body_error, "mpjpe": c.mpjpe,
                       "qpos": c.track.qpos, "ref_qpos": c.reference.qpos},
            "sim": c.sim}


def _compute_ray(task: dict) -> dict:  # pragma: no cover - wrapped by ray.remote
    return _compute(task)


def _policy_residual(policy) -> bool:
    if policy is None:
        raise ValidationError("correct --method ppo needs --policy CKPT")
    from physaug.physics.ppo.correct import load_policy

    return bool(load_policy(policy).env.assisted)


def _checkpoint_path(out: Path, item) -> Path:
    """The checkpoint file of one clip: under ``out/.partial/``, named by the clip's manifest key (content and
    options), so a changed input or setting never resumes another's state."""
    return out / ".partial" / f"{item.key}.npz"


def output_name(path: str | Path, fmt: str) -> str:
    """The output name of one input alone (its stem and the format's suffix); a batch names its outputs by
    :func:`physaug.io.batch.output_names`."""
    p = Path(path)
    suffix = p.suffix.lower() if fmt == "same" else "." + fmt
    return f"{p.stem}{suffix}"


def why_failed(row: dict) -> str:
    """The reason a corrected clip is not a success, for its manifest row (``fall``, ``drift``, ...)."""
    return str(row.get("failure") or ("fall" if row.get("fell") else "not a success"))


def _write(out: Path, item, res: dict, batch, *, drop_failed: bool = False) -> dict:
    """Write a computed clip (its curves, then its motion: atomically) and append its row. A clip that is not a
    success is written under :func:`physaug.io.batch.failed_name` (``drop_failed``: not written)."""
    from physaug.io import save_motion
    from physaug.io.atomic import atomic_write
    from physaug.io.batch import failed_name
    from physaug.types import Motion

    mo = Motion(**res["motion"])
    ok = bool(res["row"].get("success"))
    name = item.name if ok else None if drop_failed else failed_name(item.name)
    curves = out / "curves" / Path(item.name).with_suffix(".npz")

    def w(p):
        with open(p, "wb") as f:
            np.savez(f, **res["curves"])

    atomic_write(curves, w)
    sim = None
    if name is not None and res.get("sim") is not None:  # the simulated humanoid beside the clip (render-sim)
        sim = out / "sim" / Path(name).with_suffix(".npz")

        def ws(p):
            with open(p, "wb") as f:
                np.savez(f, **{k: np.asarray(v) for k, v in res["sim"].items()})

        atomic_write(sim, ws)
    if name is not None:
        save_motion(mo, out / name)  # atomic per file (the ASF first, then the AMC)
    row = {"output": name, "status": "ok", "curves": curves.relative_to(out).as_posix(),
           "sim": None if sim is None else sim.relative_to(out).as_posix(), **res["row"]}
    if not ok:
        row["why"] = why_failed(res["row"])
    return batch.record(item, row)


#: the settings that decide a corrected clip: a folder's clips are only resumed with the same ones (the thread and
#: worker counts, the file list and the cluster address do not change a clip)
_RESUME_KEYS = ("method", "config", "seed", "format", "skeleton", "drop_first", "policy", "input_floor")
#: MPCConfig knobs added after run.json was first written, with the value a run made before them had in effect; a
#: knob missing from an older run.json takes it (any other missing knob counts as a difference): a folder made
#: before ``ff_support`` existed resumes under the default, one made before the goals ramped does not
_LEGACY_KNOBS = {"ctrl_ramp": False, "ff_support": "off"}


def _check_resume_settings(out: Path, info: dict) -> None:
    """Refuse to add clips to ``out`` when its ``run.json`` records other settings than ``info``'s: its clips would
    mix two configs, and run.json would describe only the later one."""
    import json

    path = out / "run.json"
    try:
        old = json.loads(path.read_text())["config"]
    except (OSError, ValueError, KeyError, TypeError):
        return  # no readable record of the earlier run (a folder made by hand): nothing to compare
    new = json.loads(json.dumps({k: info.get(k) for k in _RESUME_KEYS}, default=str))
    diff = []
    for k in _RESUME_KEYS:
        a, b = old.get(k), new.get(k)
        if k == "config" and isinstance(a, dict) and isinstance(b, dict):
            a = {**{n: v for n, v in _LEGACY_KNOBS.items() if n in b}, **a}
            diff += [f"{n}: {a.get(n, '(unset)')!r} -> {b.get(n, '(unset)')!r}" for n in sorted(set(a) | set(b))
                     if n != "nthread" and a.get(n, "(unset)") != b.get(n, "(unset)")]
        elif a != b:
            diff.append(f"{k}: {a!r} -> {b!r}")
    if diff:
        raise ValidationError(f"correct: {out} holds clips corrected with other settings ({'; '.join(diff)}); "
                              "rerun with the settings in its run.json to resume it, or write to a new --out")


def _items(files: Sequence[str | Path], fmt: str, options: dict, skeleton) -> list:
    """One :class:`physaug.io.batch.Item` per distinct input file (a file given twice, however spelled, once)."""
    from physaug.io.batch import Item, content_key, input_files, output_names

    names = output_names(files, "same" if fmt == "same" else "." + fmt)
    items, seen = [], set()
    for f in files:
        opts = {**options, "seed": seed_for(options["seed"], Path(f).stem)}
        key = content_key(input_files(f, skeleton), opts)
        if key not in seen:
            seen.add(key)
            items.append(Item(name=names[str(f)], key=key, source=str(f)))
    return items


def correct_files(files: Sequence[str | Path], out: str | Path, *, config=None, seed: int = 0, method: str = "mpc",
                  fmt: str = "same", workers: int = 1, ray_address: str | None = None, skeleton=None,
                  drop_first: bool | None = None, progress: bool = True, report: bool = True, policy=None,
                  input_floor: float | None = None, limits=None, drop_failed: bool = False,
                  wait: bool = False, checkpoint_every: float = 60.0) -> dict:
    """Correct ``files`` into ``out`` (resumable, one writer at a time). Returns counts, the rows of this run and
    the :class:`physaug.io.batch.Tally` of all the files (``tally.exit_code()``). ``input_floor``: see
    :func:`correct_motion` (the same for every file); ``limits``: an :class:`physaug.io.batch.InputLimits`
    (inputs beyond them are rejected before simulation); ``drop_failed``: write no file for a clip that is not a
    success (else it is written as ``NAME.failed.EXT``); ``wait``: wait for another run writing to ``out``;
    ``checkpoint_every``: seconds between the checkpoints a clip's tracker saves under ``out/.partial/`` (None:
    none), so a killed run resumes a long clip where it was; a clip's checkpoints go once its row is written."""
    from tqdm import tqdm

    from physaug.io.batch import BatchError, InputLimits, file_digest, open_batch, os_error_line, run_tasks
    from physaug.io.manifest import write_run_info
    from physaug.physics.mpc import MPCConfig
    from physaug.physics.tracking import Checkpoint

    cfg = config or MPCConfig()
    cfg.validate()
    if method == "ppo" and isinstance(policy, (str, os.PathLike)):  # a shipped policy's name: its file
        from physaug.resources import find_policy

        policy = find_policy(policy)
    limits = (limits or InputLimits()).validate()
    input_floor = _input_floor(input_floor)
    if workers < 1:
        raise ValidationError(f"correct: --workers must be >= 1, got {workers}")
    if checkpoint_every is not None and not (np.isfinite(checkpoint_every) and checkpoint_every >= 0):
        raise ValidationError(f"correct: --checkpoint-every must be a number of seconds >= 0, got {checkpoint_every}")
    out = Path(out)
    if workers > 1 and ray_address is None:
        cfg = dataclasses.replace(cfg, nthread=max(1, cfg.nthread // workers))
    info = {"command": "correct", "method": method, "config": cfg.to_dict(), "seed": seed,
            "files": [str(f) for f in files], "format": fmt, "workers": workers,
            "ray_address": ray_address, "skeleton": str(skeleton) if skeleton else None,
            "drop_first": drop_first, "policy": str(policy) if policy else None,
            "residual_forces": _policy_residual(policy) if method == "ppo" else False,
            "input_floor": None if input_floor is None else float(input_floor), "limits": limits.to_dict()}
    options = {"method": method, "config": {k: v for k, v in cfg.to_dict().items() if k != "nthread"},
               "seed": seed, "format": fmt, "drop_first": drop_first, "input_floor": info["input_floor"],
               "policy": file_digest(policy) if isinstance(policy, (str, os.PathLike)) else None}
    with open_batch(out, wait=wait) as batch:
        if batch.manifest.rows:
            _check_resume_settings(out, info)
        write_run_info(out, info)
        items = _items(files, fmt, options, skeleton)
        tasks, skipped = [], 0
        for it in items:
            row = batch.done(it)
            if row is not None and not (row.get("status") == "rejected" and row.get("limits") not in
                                        (None, limits.to_dict())):
                skipped += 1
                continue
            tasks.append({"item": it, "path": it.source, "config": cfg.to_dict(),
                          "seed": seed_for(seed, Path(it.source).stem), "method": method,
                          "policy": str(policy) if policy else None, "skeleton": str(skeleton) if skeleton else None,
                          "drop_first": drop_first, "input_floor": info["input_floor"], "limits": limits.to_dict(),
                          "checkpoint": None if checkpoint_every is None else str(_checkpoint_path(out, it)),
                          "checkpoint_every": checkpoint_every})
        done_rows, rejected = [], 0
        bar = tqdm(total=len(tasks), desc="correct", unit="clip", disable=not progress)

        def handle(task, res):
            nonlocal rejected
            it = task["item"]
            try:
                if res["status"] != "ok":
                    log.error("%s: rejected: %s", task["path"], res["error"])
                    batch.record(it, {"output": None, "status": "rejected", "why": res["why"], "error": res["error"],
                                      "limits": task["limits"]})
                    rejected += 1
                else:
                    done_rows.append(_write(out, it, res, batch, drop_failed=drop_failed))
                if task["checkpoint"] is not None:
                    Checkpoint(task["checkpoint"]).clear()
            except OSError as e:
                raise BatchError(os_error_line(e)) from None
            bar.update(1)

        t0 = time.perf_counter()
        frames, compute = None, _compute
        if workers == 1 and ray_address is None and progress:  # in-process: the clip's steps on a second bar
            frames = tqdm(total=1, desc="frames", unit="step", position=1, leave=False)
            compute = functools.partial(_compute, frames=frames)
        try:
            run_tasks(tasks, _compute_ray if ray_address is not None else compute, handle, workers=workers,
                      ray_address=ray_address, ray_cpus=max(1, cfg.nthread))
        finally:
            if frames is not None:
                frames.close()
        bar.close()
        wall = time.perf_counter() - t0
        if report:
            from physaug.correction.report import write_report

            write_report(out)
        tally = batch.tally(items, skipped)
    return {"written": len(done_rows), "skipped": skipped, "rejected": rejected, "rows": done_rows, "wall_s": wall,
            "failed": sum(not r.get("success") for r in done_rows), "tally": tally}
