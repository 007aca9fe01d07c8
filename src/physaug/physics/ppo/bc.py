"""Behaviour cloning from the sampling corrector (measured as a PPO warm start: docs/ppo.md).

The sampling corrector (:class:`physaug.physics.correct.mpc.MPCTracker`) tracks a motion
with no training. Its executed servo goals are re-expressed in the imitation
environment's action convention (:func:`physaug.physics.env.pd_targets`, plus the
environment's feed-forward term when it has one):

    a_t = log( q^(t+1)^-1 * exp(ctrl_t - ff_env(t+1)) )    per ball joint,

so that the environment, started from the corrector's start state and given ``a_t``,
drives its servos to exactly the corrector's goals (tested: it reproduces the
corrector's trajectory). The pairs (observation of the corrector's state, ``a_t``)
train the policy mean by least squares (:func:`clone`), and the policy's observation
normaliser is fitted on them. ``benchmarks/ppo_bc.py`` measures the result; training
(:func:`physaug.physics.ppo.train.train`) has no cloning option, since the cloned policies
tracked worse than the zero action.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from physaug import rotations as R
from physaug.errors import ValidationError
from physaug.humanoid.mjcf import NU


@dataclass
class Demonstrations:
    """Expert pairs from the sampling corrector."""

    obs: np.ndarray  #: [N, 237] environment observations of the corrector's states
    act: np.ndarray  #: [N, 45] the corrector's servo goals in the environment's action convention
    reward: np.ndarray  #: [N] the paper's per-step reward of the transitions
    motions: int  #: motions tracked (``relabel``: visited states planned from)
    successes: int  #: of which tracked to the end without failing (``relabel``: planned ``steps`` without failing)
    seconds: float  #: wall time of the collection
    #: per motion: the reward summed over its kept transitions / (frames - 1), the policy's tracking
    #: metric (steps after a failure count 0)
    motion_rewards: np.ndarray

    def summary(self) -> dict:
        return {"pairs": int(len(self.act)), "motions": self.motions, "successes": self.successes,
                "mean_reward": float(self.reward.mean()) if len(self.reward) else float("nan"),
                "seconds": round(self.seconds, 2)}


def expert_actions(ref_qpos: np.ndarray, ctrl: np.ndarray, ff: np.ndarray | None = None) -> np.ndarray:
    """``[T-1, 45]`` environment actions that reproduce servo goals ``ctrl [T-1, 45]``.

    ``ref_qpos [T, 67]``: the reference (transition ``t`` aims at frame ``t + 1``);
    ``ff [T, 45]``: the environment's feed-forward offsets per frame (None: the
    environment has none)."""
    ctrl = np.asarray(ctrl, dtype=float)
    n = ctrl.shape[0]
    if ref_qpos.shape[0] < n + 1:
        raise ValidationError(f"expert_actions: {n} controls need {n + 1} reference frames, got {ref_qpos.shape[0]}")
    goal = ctrl - (0.0 if ff is None else np.asarray(ff, dtype=float)[1:n + 1])
    rq = ref_qpos[1:n + 1, 7:].reshape(n, 15, 4)
    q = R.from_rotvec(goal.reshape(n, 15, 3))
    return R.to_rotvec(R.mul(R.conj(rq), q)).reshape(n, NU)


def mpc_config_for(env_cfg: dict, **overrides):
    """The sampling corrector's config on the environment's physics (control and simulation rates,
    feed-forward on or off and its clip, the start state exactly the reference's, as an episode starts; the
    servos as the environment has them: its ``kv_cap``, none by default; its servo goals held over each control
    step or ramped, as its ``ctrl_ramp``; its ``ff_support``).

    The feed-forward follows the environment's: a servo goal is a rotation vector, and
    ``log(q^ exp(a))`` cannot express a goal beyond pi that a feed-forward term added outside it can."""
    from physaug.physics.correct.mpc import MPCConfig

    kw = {"control_hz": float(env_cfg["control_hz"]), "sim_hz": float(env_cfg["sim_hz"]),
          "feedforward": bool(env_cfg.get("feedforward", False)), "ff_clip": float(env_cfg.get("ff_clip", 0.5)),
          "reference_feet": env_cfg.get("reference_feet", "source"),
          "start_on_floor": False, "stop_on_failure": True, "kv_cap": float(env_cfg.get("kv_cap", 0.0)),
          "ctrl_ramp": bool(env_cfg.get("ctrl_ramp", False)), "ff_support": env_cfg.get("ff_support", "off")}
    kw.update(overrides)
    if tuple(env_cfg.get("obs_future", ())) or not env_cfg.get("obs_phase", True) or env_cfg.get("obs_error", False):
        raise ValidationError("behaviour cloning: the demonstrations are built with the default observation (the "
                              "next frame and the phase); use obs_future = [], obs_phase = true and obs_error = false")
    if kw["ff_support"] != env_cfg.get("ff_support", "off"):
        raise ValidationError(f"mpc_config_for: ff_support {kw['ff_support']!r} differs from the environment's "
                              f"{env_cfg.get('ff_support', 'off')!r}: the feed-forward follows the environment's")
    if bool(kw["ctrl_ramp"]) != bool(env_cfg.get("ctrl_ramp", False)):
        raise ValidationError(f"mpc_config_for: ctrl_ramp {kw['ctrl_ramp']!r} differs from the environment's "
                              f"{bool(env_cfg.get('ctrl_ramp', False))!r}: its actions could not retrace the "
                              "corrector's servo goals")
    return MPCConfig.from_dict(kw)


def _kept(tr) -> int:
    """Transitions of a corrector run that count: all of them, or those before the failed frame's."""
    return len(tr.qpos) - 1 if tr.failed_frame is None else max(0, tr.failed_frame - 1)


def _env_feedforward(tracker, humanoid, ref, env_cfg: dict):
    """``[T, 45]`` the environment's feed-forward offsets for ``ref`` (None without one). Not the tracker's
    own: with mpc_overrides of ff_lead or ff_lead_scale the two differ, and the actions must reproduce the
    goals in the environment."""
    from physaug.physics.correct.mpc import capped_damping, feedforward_targets

    if not env_cfg.get("feedforward"):
        return None
    kd = capped_damping(tracker.m, humanoid.kd, float(env_cfg.get("kv_cap", 0.0)))  # the environment's servos
    return feedforward_targets(tracker.m, ref, humanoid.kp, kd, float(env_cfg.get("ff_clip", 0.5)),
                               contact=ref.meta.get("contact"), support=env_cfg.get("ff_support", "off"))


def _pairs(tr, ref, n: int, ff, t: int = 0):
    """(observations, actions, rewards) of the first ``n`` transitions of corrector run ``tr``, which started at
    frame ``t`` of ``ref`` (``ff``: the environment's feed-forward for the whole of ``ref``, or None)."""
    from physaug.physics.env import observation

    T = ref.n_frames
    a = expert_actions(ref.qpos[t:], tr.ctrl[:n], None if ff is None else ff[t:])
    f = t + np.arange(n)
    nxt = np.minimum(f + 1, T - 1)
    return observation(tr.qpos[:n], tr.qvel[:n], ref.qpos[nxt], ref.qvel[nxt], f / (T - 1)), a, tr.reward[1:n + 1]


def _demos(obs, act, rew, motions: int, successes: int, t0: float, per: np.ndarray, empty: str) -> Demonstrations:
    """The collected per-run ``(obs, act, rew)`` lists stacked into Demonstrations (``empty``: the error when
    no run gave a pair; ``t0``: the collection's start, ``time.perf_counter``)."""
    if not act:
        raise ValidationError(empty)
    return Demonstrations(np.concatenate(obs).astype(np.float32), np.concatenate(act).astype(np.float32),
                          np.concatenate(rew), motions, successes, time.perf_counter() - t0, per)


def collect(humanoid, refs: Sequence, env_cfg: dict, *, mpc_overrides: dict | None = None, seed: int = 0,
            progress: bool = False) -> Demonstrations:
    """Track each reference with the sampling corrector on ``humanoid`` and the environment's physics
    (``env_cfg``, :meth:`TrainConfig.env_dict`); keep every executed transition up to a failure."""
    from tqdm import tqdm

    from physaug.physics.correct.mpc import MPCTracker

    if env_cfg.get("residual_force"):
        raise ValidationError("behaviour cloning: the sampling corrector applies no residual root force; "
                              "use residual_force = false")
    cfg = mpc_config_for(env_cfg, **(mpc_overrides or {}))
    t0 = time.perf_counter()
    obs, act, rew, per = [], [], [], []
    succ = 0
    tracker = MPCTracker(humanoid, cfg)
    try:
        for k, ref in enumerate(tqdm(refs, desc="bc: sampling corrector", unit="motion", disable=not progress)):
            tr = tracker.track(ref, seed=seed * 100_003 + k)
            succ += int(tr.success)
            n = _kept(tr)
            per.append(float(np.sum(tr.reward[1:n + 1])) / max(ref.n_frames - 1, 1))
            if n < 1:
                continue
            o, a, r = _pairs(tr, ref, n, _env_feedforward(tracker, humanoid, ref, env_cfg))
            obs.append(o)
            act.append(a)
            rew.append(r)
    finally:
        tracker.close()
    return _demos(obs, act, rew, len(refs), succ, t0, np.asarray(per),
                  "behaviour cloning: the sampling corrector produced no transitions")


def clone(ac, demos: Demonstrations, *, epochs: int = 50, lr: float = 1e-3, batch: int = 256, seed: int = 0) -> dict:
    """Fit ``ac``'s observation normaliser on the demonstrations and its mean action to theirs (MSE).

    Returns ``{"loss_first", "loss_last", "epochs"}`` (mean squared error per component, rad^2)."""
    import torch

    if len(demos.act) < 2:
        raise ValidationError("behaviour cloning: fewer than 2 demonstration pairs")
    if not (np.all(np.isfinite(demos.obs)) and np.all(np.isfinite(demos.act))):
        raise ValidationError("behaviour cloning: non-finite demonstrations")
    ac.norm.update(demos.obs.astype(np.float64))
    x = ac.norm(torch.as_tensor(demos.obs)).detach()
    y = torch.as_tensor(demos.act)
    gen = torch.Generator().manual_seed(int(seed))
    opt = torch.optim.Adam(ac.mu.parameters(), lr=lr)
    N = len(y)
    losses = []
    for _ in range(int(epochs)):
        perm = torch.randperm(N, generator=gen)
        tot = 0.0
        for s in range(0, N, batch):
            i = perm[s:s + batch]
            loss = torch.mean((ac.mu(x[i]) - y[i]) ** 2)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            tot += float(loss.detach()) * len(i)
        losses.append(tot / N)
    return {"loss_first": losses[0], "loss_last": losses[-1], "epochs": int(epochs)}


# -- DAgger: the corrector labels the states the policy itself visits -------------------------------------
def start_at(ref, t: int, qpos: np.ndarray, qvel: np.ndarray):
    """``ref`` from frame ``t`` on, with its first state replaced by ``(qpos, qvel)`` (so that the sampling
    corrector, which starts from a reference's first state, plans from a visited state). Per-frame
    arrays in ``ref.meta`` (e.g. ``contact``) are cut the same way."""
    import dataclasses

    T = ref.n_frames
    if not 0 <= t < T - 1:
        raise ValidationError(f"start_at: frame {t} is not before the last of {T} frames")
    q = ref.qpos[t:].copy()
    v = ref.qvel[t:].copy()
    q[0], v[0] = qpos, qvel
    meta = {k: (np.asarray(x)[t:] if isinstance(x, np.ndarray) and x.shape[:1] == (T,) else x)
            for k, x in dict(ref.meta or {}).items()}
    return dataclasses.replace(ref, qpos=q, qvel=v, com=ref.com[t:], xpos=ref.xpos[t:], xquat=ref.xquat[t:],
                               meta=meta)


def relabel(humanoid, refs: Sequence, visits: Sequence[tuple], env_cfg: dict, *, steps: int = 3,
            mpc_overrides: dict | None = None, seed: int = 0, progress: bool = False) -> Demonstrations:
    """Expert pairs at visited states: for each ``(i, t, qpos, qvel)`` (reference ``refs[i]``, frame ``t``),
    the sampling corrector plans from that state for ``steps`` control steps (no retries); each step it
    took is a pair (the environment's observation of its state, its servo goal as the environment's
    action), up to a failure. ``motions`` of the result counts the visits, ``successes`` those planned for all
    ``steps`` without a failure."""
    from tqdm import tqdm

    from physaug.physics.correct.mpc import MPCTracker

    cfg = mpc_config_for(env_cfg, **{"retries": 0, "fallback": None, **(mpc_overrides or {})})
    t0 = time.perf_counter()
    obs, act, rew = [], [], []
    ffs: dict[int, np.ndarray | None] = {}
    done = 0  # visits planned for all their steps without a failure
    tracker = MPCTracker(humanoid, cfg)
    try:
        for k, (i, t, qpos, qvel) in enumerate(tqdm(visits, desc="dagger: relabel", unit="state",
                                                     disable=not progress)):
            ref = refs[i]
            if i not in ffs:
                ffs[i] = _env_feedforward(tracker, humanoid, ref, env_cfg)
            tr = tracker.track(start_at(ref, int(t), qpos, qvel), seed=seed * 100_003 + k, max_steps=steps)
            done += tr.failed_frame is None
            n = _kept(tr)
            if n < 1:
                continue
            o, a, r = _pairs(tr, ref, n, ffs[i], int(t))
            obs.append(o)
            act.append(a)
            rew.append(r)
    finally:
        tracker.close()
    return _demos(obs, act, rew, len(visits), done, t0, np.zeros(0),
                  "DAgger: the sampling corrector produced no transitions from the visited states")


def merge(a: Demonstrations, b: Demonstrations) -> Demonstrations:
    """The pairs of both (the per-motion figures are ``a``'s)."""
    return Demonstrations(np.concatenate([a.obs, b.obs]), np.concatenate([a.act, b.act]),
                          np.concatenate([a.reward, b.reward]), a.motions, a.successes, a.seconds + b.seconds,
                          a.motion_rewards)


def visited_states(results, every: int = 3) -> list[tuple]:
    """``(i, t, qpos, qvel)`` every ``every`` frames of each policy run (``physaug.physics.ppo.correct.track``
    results, in reference order), up to the frame before its fall."""
    out = []
    for i, r in enumerate(results):
        end = (r.fell_at if r.fell_at is not None else r.qpos.shape[0] - 1)
        for t in range(0, max(0, end), max(1, int(every))):
            out.append((i, t, r.qpos[t].copy(), r.qvel[t].copy()))
    return out


def dagger(make_ac, humanoid, refs: Sequence, env_cfg: dict, *, demos: Demonstrations, rounds: int = 4,
           every: int = 3, steps: int = 3, epochs: int = 20, mpc_overrides: dict | None = None, seed: int = 0,
           eval_refs: Sequence | None = None, progress: bool = False, report=None):
    """DAgger (Ross et al. 2011) with the sampling corrector as the expert.

    Round 0 fits a fresh policy (``make_ac()``) to ``demos`` (the corrector's own trajectories,
    :func:`collect`). Each round then runs the latest policy on ``refs`` from frame 0, has the corrector
    label every ``every``-th state it visited before falling (:func:`relabel`, ``steps`` control steps
    from each), adds those pairs and fits a fresh policy to all of them. ``eval_refs``: tracked after
    each fit; ``report(row)`` gets one dict per fit. Returns ``(best policy, all pairs, rows)``, the best
    by the held-out mean reward (by the training refs' when there are none)."""
    from physaug.physics.ppo.correct import track

    rows = []
    best, best_score = None, -np.inf
    data = demos
    ac = None
    for rnd in range(int(rounds) + 1):
        if rnd > 0:
            vis = visited_states(tr, every)  # the latest policy's runs on the training refs
            new = relabel(humanoid, refs, vis, env_cfg, steps=steps, mpc_overrides=mpc_overrides,
                          seed=seed + rnd, progress=progress)
            data = merge(data, new)
        ac = make_ac()
        fit = clone(ac, data, epochs=epochs, seed=seed + rnd)
        row = {"round": rnd, "pairs": int(len(data.act)), "train_mse": fit["loss_last"],
               "seconds": round(data.seconds, 1)}
        tr = track(ac, humanoid, refs, env_cfg)
        row["train_mean_reward"] = float(np.mean([r.mean_reward for r in tr]))
        row["train_fall_frame"] = float(np.mean([r.fell_at if r.fell_at is not None else r.qpos.shape[0] for r in tr]))
        score = row["train_mean_reward"]
        if eval_refs:
            ev = track(ac, humanoid, eval_refs, env_cfg)
            row["heldout_mean_reward"] = float(np.mean([r.mean_reward for r in ev]))
            row["heldout_fall_frames"] = [r.fell_at for r in ev]
            score = row["heldout_mean_reward"]
        if score > best_score:
            best, best_score = ac, score
        rows.append(row)
        if report is not None:
            report(row)
    return best, data, rows
