"""Physics correction with a trained PPO policy: the humanoid tracks each motion, the simulated
motion is the corrected one.

:func:`track` runs a policy (deterministic: the Gaussian's mean) on a batch of
references from their first frame to their end, all in one :class:`StreamEnv`.
:func:`correct_with_policy` does that for Motions and maps the simulated humanoid back
onto each motion's own skeleton.

Per clip: ``mean_reward`` (the paper's per-step reward, summed over the clip and divided
by its ``T - 1`` steps, so steps after a fall count 0; in the environment's ``reward_joints``
reading, and ``readings`` holds it in each), ``success`` (no fall or drift
before the end *and* ``mean_reward >= threshold``, 0.7 as MotionAug keeps), ``fell_at``
(control step of the fall, or None), ``mpjpe_mm`` (mean over simulated frames and the 16
humanoid bodies of the distance to the reference's body positions, mm, no alignment).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from physaug.errors import FormatError, ValidationError
from physaug.physics.assist import assist_stats
from physaug.physics.ppo.stream import EnvSettings
from physaug.physics.tracking import FailureCriteria, TrackResult

FORMAT = "physaug-ppo-1"


@dataclass
class PolicyBundle:
    """A trained policy and what it was trained on."""

    ac: Any  #: :class:`~physaug.physics.ppo.policy.ActorCritic`
    env: EnvSettings  #: the environment it was trained in (actuation, thresholds, root assist, reward reading)
    humanoid: dict  #: build_humanoid arguments (height, mass, skeleton)
    meta: dict = field(default_factory=dict)
    path: str | None = None

    def build_humanoid(self):
        from physaug.humanoid import build_humanoid

        h = self.humanoid  # the default de Leva body at the given height and mass (the paper's single agent)
        return build_humanoid(None, height=h.get("height", 1.70), mass=h.get("mass", 70.0))


def save_policy(path, ac, env: EnvSettings, humanoid: dict, meta: dict | None = None) -> Path:
    import torch

    from physaug.io.atomic import atomic_write

    obj = {"format": FORMAT, "ac_config": ac.config(), "state_dict": ac.state_dict(), "env": env.to_dict(),
           "humanoid": dict(humanoid), "meta": dict(meta or {})}
    return atomic_write(path, lambda p: torch.save(obj, p))


def load_policy(path) -> PolicyBundle:
    """A policy saved by :func:`save_policy`, a training checkpoint (``ckpt.pt``) or the name of a shipped policy
    (``hdm05_kick``; :func:`physaug.resources.find_policy`). Its environment settings are read strictly
    (:meth:`EnvSettings.from_dict`; the flat form of older files maps onto the actuation)."""
    import torch

    from physaug.physics.ppo.policy import ActorCritic
    from physaug.resources import find_policy

    p = find_policy(path)
    if not p.exists():
        raise FormatError(str(p), "no such policy file")
    try:
        obj = torch.load(p, map_location="cpu", weights_only=False)
    except Exception as e:
        raise FormatError(str(p), f"not a torch file: {e}") from e
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        raise FormatError(str(p), f"not a physaug PPO policy (format {FORMAT!r} expected)")
    try:
        env = EnvSettings.from_dict(obj.get("env"), "policy environment")
    except ValidationError as e:
        raise FormatError(str(p), str(e)) from None
    c = obj["ac_config"]
    ac = ActorCritic(c["obs_dim"], c["act_dim"], c["hidden"], obs_clip=c.get("obs_clip", 5.0))
    ac.load_state_dict(obj["state_dict"])
    ac.eval()
    return PolicyBundle(ac=ac, env=env, humanoid=obj["humanoid"], meta=obj.get("meta", {}), path=str(p))


@dataclass
class PolicyTrack:
    """One reference tracked by the policy (arrays at the control rate)."""

    qpos: np.ndarray  #: [T', 67] simulated states, frame 0 = the reference's first state (T' = T, or fewer after a fall)
    qvel: np.ndarray  #: [T', 51]
    rewards: np.ndarray  #: [T' - 1]
    mean_reward: float
    success: bool
    fell_at: int | None
    mpjpe_mm: float
    terms: dict  #: mean pose / vel / com factors
    #: mean per-step reward in each joint reading (physaug.physics.rewards: "sum", "mean"), from the same run;
    #: ``mean_reward`` is the one of the environment's ``reward_joints``
    readings: dict = field(default_factory=dict)
    #: [T' - 1, 2] the root assist of each step: |F| / (m g) and |tau| / (m g h) (physaug.physics.assist; zeros
    #: without one)
    assist: np.ndarray | None = None
    #: [(T' - 1) nsub + 1, 67] the states after every physics step (frame 0 first), and their rate: the written
    #: motion is sampled from them (``physaug.physics.tracking.states_at``), not from the control-rate states
    qpos_sim: np.ndarray | None = None
    sim_hz: float = float("nan")

    def row(self) -> dict:
        return {"mean_reward": round(self.mean_reward, 6), "success": bool(self.success), "fell_at": self.fell_at,
                "mpjpe_mm": round(self.mpjpe_mm, 4), "frames": int(self.qpos.shape[0]),
                **{k: round(v, 6) for k, v in self.terms.items()},
                **{f"mean_reward_{k}": round(v, 6) for k, v in self.readings.items()},
                **assist_stats(self.assist)}


def track(ac, humanoid, refs: Sequence, settings: EnvSettings, *, nthread: int = 2, threshold: float = 0.7,
          deterministic: bool = True, seed: int = 0) -> list[PolicyTrack]:
    """Run ``ac`` on every reference from frame 0 to its last frame (one batch) in the environment ``settings``
    describe."""
    import torch

    from physaug.physics.ppo.stream import StreamEnv
    from physaug.physics.rewards import HUMANOID_JOINTS, JOINT_READINGS, reward_from_errors

    refs = list(refs)
    if not refs:
        return []
    n = len(refs)
    env = StreamEnv(humanoid, refs[0], n, settings=settings, nthread=nthread, random_start=False)
    if ac.obs_dim != env.obs_dim:
        raise ValidationError(f"policy observes {ac.obs_dim} numbers, the environment gives {env.obs_dim}")
    if ac.act_dim != env.act_dim:
        raise ValidationError(f"policy has {ac.act_dim} actions, the environment {env.act_dim} "
                              f"(residual={env.residual!r})")
    gen = torch.Generator().manual_seed(seed)
    try:
        env.load(np.arange(n), refs)
        env.reset_idx(np.arange(n), np.zeros(n, dtype=int))
        lengths = env.lengths.copy()
        Tm = int(lengths.max())
        qpos = np.zeros((n, Tm, env.sim.nq))
        qpos[:, 0] = env.sim.qpos
        qvel = np.zeros((n, Tm, env.sim.nv))
        qvel[:, 0] = env.sim.qvel
        rew = np.zeros((n, Tm - 1))
        assist = np.zeros((n, Tm - 1, 2))
        nsub = int(env.nsub)
        fine = np.zeros((n, (Tm - 1) * nsub + 1, env.sim.nq))
        fine[:, 0] = env.sim.qpos
        tsum = {"pose": np.zeros(n), "vel": np.zeros(n), "com": np.zeros(n)}
        rsum = {j: np.zeros(n) for j in JOINT_READINGS}  # the same steps' reward in each joint reading
        alive = np.ones(n, dtype=bool)
        fell = np.full(n, -1)
        err_sum = np.zeros(n)
        err_cnt = np.zeros(n)
        for t in range(Tm - 1):
            o = env.obs()
            # one row at a time: a batched float32 matmul may round a row differently with other rows
            # beside it (measured, ~1e-9), so a clip's correction does not depend on its batch
            a = np.concatenate([ac.act(o[i:i + 1], deterministic=deterministic, generator=gen)[0] for i in range(n)])
            a = np.clip(a, -np.pi, np.pi)
            r, term, trunc, info = env.step(a)
            live = alive & (t < lengths - 1)
            rew[live, t] = r[live]
            assist[live, t] = env.last_assist[live]
            for k in tsum:
                tsum[k][live] += info[k][live]
            for j in rsum:
                rj = reward_from_errors(info["pose_err"], info["vel_err"], info["com_err"], HUMANOID_JOINTS,
                                        joints=j)
                rsum[j][live] += np.where(np.isfinite(env.sim.qpos).all(-1), rj, 0.0)[live]
            qpos[live, t + 1] = env.sim.qpos[live]
            qvel[live, t + 1] = env.sim.qvel[live]
            fine[live, t * nsub + 1:(t + 1) * nsub + 1] = env.sim.substep_qpos()[live]
            xpos, _ = humanoid.fk_mat(env.sim.qpos)
            ar = np.arange(n)
            refx, _ = humanoid.fk_mat(env.ref_qpos[ar, env.frame])
            e = np.linalg.norm(xpos - refx, axis=-1).mean(-1)
            err_sum[live] += e[live]
            err_cnt[live] += 1
            newly = live & term
            fell[newly] = t + 1
            alive &= ~term
            done_rows = np.flatnonzero(term | trunc)
            if len(done_rows):  # keep finished rows inert: restart them at frame 0 (their results are frozen)
                env.reset_idx(done_rows, np.zeros(len(done_rows), dtype=int))
        out = []
        for i in range(n):
            T = int(lengths[i])
            steps = T - 1
            m = float(rew[i, :steps].sum() / steps)
            nfr = T if fell[i] < 0 else int(fell[i]) + 1
            out.append(PolicyTrack(qpos=qpos[i, :nfr].copy(), qvel=qvel[i, :nfr].copy(), rewards=rew[i, :nfr - 1].copy(), mean_reward=m,
                                   success=bool(fell[i] < 0 and m >= threshold),
                                   fell_at=None if fell[i] < 0 else int(fell[i]),
                                   mpjpe_mm=float(1e3 * err_sum[i] / max(err_cnt[i], 1)),
                                   terms={k: float(v[i] / steps) for k, v in tsum.items()},
                                   readings={j: float(v[i] / steps) for j, v in rsum.items()},
                                   assist=assist[i, :nfr - 1].copy(),
                                   qpos_sim=fine[i, :(nfr - 1) * nsub + 1].copy(),
                                   sim_hz=float(settings.actuation.sim_hz)))
        return out
    finally:
        env.close()


@dataclass
class PolicyCorrection:
    """A motion corrected by a policy: the simulated motion on the source skeleton, and its scores."""

    motion: Any  #: physaug Motion on the input motion's skeleton at its frame rate, each frame a simulated state
    track: PolicyTrack
    reference: Any  #: the ReferenceTrajectory the humanoid tracked
    meta: dict

    @property
    def success(self) -> bool:
        return self.track.success

    def row(self) -> dict:
        return {**self.track.row(), **self.meta}


def correct_with_policy(policy, motions, *, humanoid=None, nthread: int = 2, threshold: float = 0.7,
                        seed: int = 0) -> list[PolicyCorrection]:
    """Correct ``motions`` (a Motion or a list) with a trained policy (a :class:`PolicyBundle` or a path).

    Each motion is retargeted to the policy's humanoid at its control rate, tracked from its
    first frame (deterministic actions, all motions in one batch) and mapped back onto its own
    skeleton at its own frame rate, each frame the physics state at its time (``states_at``). ``meta``
    records the method, the checkpoint, ``residual_force``, the assist mode (``residual``) and its
    ``assist_scale`` (the one the policy file records: the schedule's last).
    """
    from physaug.humanoid.mapping import Retargeter
    from physaug.kinematics.fk import resample
    from physaug.physics.tracking import states_at

    if not isinstance(policy, PolicyBundle):
        policy = load_policy(policy)
    single = not isinstance(motions, (list, tuple))
    motions = [motions] if single else list(motions)
    hum = humanoid if humanoid is not None else policy.build_humanoid()
    act = policy.env.actuation
    fps = float(act.control_hz)
    rts, refs = [], []
    for m in motions:
        rt = Retargeter(hum, m.skeleton)
        rts.append(rt)
        ctrl = resample(m, fps) if abs(m.fps - fps) > 1e-9 else m  # the frames the policy tracks
        refs.append(rt.to_reference(ctrl, feet=act.reference_feet))
    results = track(policy.ac, hum, refs, policy.env, nthread=nthread, threshold=threshold, seed=seed)
    out = []
    for m, rt, ref, tr in zip(motions, rts, refs, results):
        q = states_at(tr.qpos_sim, tr.sim_hz, m.fps)[:m.n_frames]
        mo = rt.to_motion(q, m.fps, offset=ref.offset, label=m.label, source=m.source, like=m.slice(0, len(q)))
        meta = {"method": "ppo", "policy": policy.path, "residual_force": bool(policy.env.assisted),
                "residual": policy.env.residual, "assist_scale": float(policy.env.assist_scale),
                "feedforward": bool(act.feedforward), "control_hz": fps, "sim_hz": float(act.sim_hz),
                "threshold": threshold}
        out.append(PolicyCorrection(motion=mo, track=tr, reference=ref, meta=meta))
    return out[0] if single else out


class PPOTracker:
    """A trained policy as a :class:`physaug.physics.tracking.Tracker` (``track(ref, seed=0, progress=None) ->
    TrackResult``, ``close()``), the sampling corrector's interface, so that the correction runner uses either: the
    same output files, manifest row and metrics (reward, body error, fall and success by the same
    :class:`~physaug.physics.tracking.FailureCriteria`). ``info`` adds the policy's own scores (mean per-step
    reward over the clip, success at ``threshold``), ``residual_force`` and the assist mode; the result's ``assist``
    holds its size per step, at the assist scale the policy file records (the training schedule's last).

    Args:
        policy: a :class:`PolicyBundle` or a path to one.
        humanoid: the humanoid (default: the one the policy was trained on).
        criteria: what counts as a failed frame (default: :class:`FailureCriteria`'s defaults, the sampling
            corrector's).
    """

    def __init__(self, policy, humanoid=None, *, criteria: FailureCriteria | None = None, nthread: int = 2,
                 threshold: float = 0.7):
        self.policy = policy if isinstance(policy, PolicyBundle) else load_policy(policy)
        self.humanoid = humanoid if humanoid is not None else self.policy.build_humanoid()
        self.criteria = criteria or FailureCriteria()
        self.nthread, self.threshold = int(nthread), float(threshold)

    def track(self, ref, seed: int = 0, progress=None, checkpoint=None) -> TrackResult:
        import time

        t0 = time.perf_counter()
        tr = track(self.policy.ac, self.humanoid, [ref], self.policy.env, nthread=self.nthread,
                   threshold=self.threshold, seed=seed)[0]
        if progress is not None:
            progress(len(tr.qpos) - 1)
        rew, err, fall_mask = self.criteria.evaluate(self.humanoid, tr.qpos, tr.qvel, ref)
        failed, kind = self.criteria.first_failure(err, fall_mask)
        if failed is None and len(tr.qpos) < ref.n_frames:  # the policy's environment ended the episode first (its
            failed, kind = len(tr.qpos) - 1, "episode_end"  # fall_tol / drift_tol): the clip is not tracked to its end
        env = self.policy.env
        return TrackResult(qpos=tr.qpos, qvel=tr.qvel, reward=rew, body_error=err, fell=bool(fall_mask.any()),
                           failed_frame=failed, success=failed is None and len(tr.qpos) == ref.n_frames,
                           physics_steps=int((len(tr.qpos) - 1) * env.actuation.nsub), wall_s=time.perf_counter() - t0,
                           info={"frames": ref.n_frames, "simulated_frames": len(tr.qpos), "method": "ppo",
                                 "failure": kind, "policy": self.policy.path, "ppo_mean_reward": tr.mean_reward,
                                 "ppo_success": tr.success, "ppo_fell_at": tr.fell_at,
                                 "residual_force": bool(env.assisted), "residual": env.residual,
                                 "assist_scale": float(env.assist_scale),
                                 "feedforward": bool(env.actuation.feedforward)},
                           assist=tr.assist, qpos_sim=tr.qpos_sim, sim_hz=tr.sim_hz)

    def close(self) -> None:
        pass
