"""A batched imitation environment whose motions change every episode, for PPO.

:class:`StreamEnv` is :class:`physaug.physics.env._Core` (the same step, reward,
observation and termination code as :class:`~physaug.physics.env.BatchedImitationEnv`,
bit for bit) with one *slot* per environment: each environment holds its own
reference, swapped at reset without rebuilding the MuJoCo model
(:meth:`StreamEnv.load`). The observation keeps its fixed size (237) whatever the
clip length; the phase is ``frame / (T - 1)`` of the clip in the slot.

Root assist (off by default; :mod:`physaug.physics.assist`): ``residual`` picks MotionAug's PD-residual root wrench
(``"pd"``, ``"pd_scaled"``, ``"pd_refine"``) or a learned one (``"learned"``: 6 more action components, ``residual_scale``
N or Nm each), applied through ``qfrc_applied`` in ``mujoco.rollout`` (control spec ``CTRL | QFRC_APPLIED``), held over
the control step's substeps. It makes motions less physical; ``last_assist`` and each step's ``info`` give its size and
the correction's rows record it.
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass, fields
from typing import Sequence

import numpy as np

from physaug.errors import ValidationError
from physaug.humanoid.mapping import ReferenceTrajectory
from physaug.humanoid.mjcf import BODY_NAMES, NU, HumanoidModel
from physaug.physics.actuation import PPO_ACTUATION, ActuationConfig, split_actuation
from physaug.physics.assist import check_mode, map_residual_force
from physaug.physics.env import OBS_DIM, _Core
from physaug.physics.sim import RESIDUAL_DIM, OffsetSimulator, ResidualSimulator  # noqa: F401 (importable here)

_HEAD = BODY_NAMES.index("head")
_FF_CACHE: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


@dataclass(frozen=True)
class EnvSettings:
    """A policy's environment, saved with it (:meth:`to_dict`) and read back strictly (:meth:`from_dict`)."""

    actuation: ActuationConfig = PPO_ACTUATION  #: rates, feed-forward, servo damping cap, goal ramp, reference kind
    fall_tol: float = 0.5  #: m, head-height deviation from the reference that ends an episode
    drift_tol: float = 0.5  #: m, horizontal root deviation that ends an episode
    #: the root assist: "none", "learned", "pd", "pd_scaled" or "pd_refine" (physaug.physics.assist)
    residual: str = "none"
    residual_scale: float = 100.0  #: N (and Nm) per unit of the learned assist's 6 action components
    reward_joints: str = "sum"  #: the reward's joint reading, "sum" or "mean" (physaug.physics.rewards)
    residual_coef_max: float = 1.0  #: "pd_scaled": the bound of the coefficient coef_max * (1 + tanh(a)) / 2
    #: the assist's reward term's weight beside the imitation reward (None: 0.1 in the PD modes, else 0)
    residual_reward_weight: float | None = None
    assist_scale: float = 1.0  #: the assist's wrench times this (training: the schedule's value when saved)

    @property
    def residual_force(self) -> bool:
        """Whether the environment has a root assist mode (``residual != "none"``)."""
        return self.residual != "none"

    @property
    def assisted(self) -> bool:
        """Whether a root assist acts on the humanoid: a mode, at a scale above 0 (at 0 the physics is that of
        ``"none"``)."""
        return self.residual != "none" and self.assist_scale > 0

    def validate(self, where: str = "EnvSettings") -> None:
        from physaug.physics.rewards import JOINT_READINGS

        if not isinstance(self.actuation, ActuationConfig):
            raise ValidationError(f"{where}: actuation must be an ActuationConfig, got {self.actuation!r}")
        self.actuation.validate(where)
        check_mode(self.residual, where)
        if not (np.isfinite(self.residual_coef_max) and self.residual_coef_max > 0):
            raise ValidationError(f"{where}: residual_coef_max must be > 0, got {self.residual_coef_max!r}")
        w = self.residual_reward_weight
        if w is not None and not (0.0 <= w < 1.0):
            raise ValidationError(f"{where}: residual_reward_weight must be in [0, 1), got {w!r}")
        if not (np.isfinite(self.assist_scale) and self.assist_scale >= 0):
            raise ValidationError(f"{where}: assist_scale must be a finite number >= 0, got {self.assist_scale!r}")
        if self.reward_joints not in JOINT_READINGS:
            raise ValidationError(f"{where}: reward_joints must be one of {JOINT_READINGS}, got {self.reward_joints!r}")

    def to_dict(self) -> dict:
        return {"actuation": self.actuation.to_dict(), **{f.name: getattr(self, f.name) for f in fields(self)
                                                          if f.name != "actuation"}}

    @classmethod
    def from_dict(cls, d: dict, where: str = "policy environment") -> "EnvSettings":
        """The settings ``d`` records: :meth:`to_dict`'s form, or the flat form of older policy files (the
        actuation's fields beside the others, missing ones at :data:`PPO_ACTUATION`'s values; a ``residual_force``
        switch as its ``residual`` mode); unknown keys and values of the wrong type are refused."""
        from physaug.fields import check_field_types
        from physaug.physics.knobs import REMOVED_TRAIN, drop_removed

        if not isinstance(d, dict):
            raise ValidationError(f"{where}: expected a table of settings, got {type(d).__name__}")
        d = map_residual_force(drop_removed(d, REMOVED_TRAIN, where), where)
        act, rest = split_actuation(d, PPO_ACTUATION, where)
        names = {f.name for f in fields(cls)} - {"actuation"}
        bad = sorted(set(rest) - names)
        if bad:
            raise ValidationError(f"{where}: unknown settings {bad} (known: {sorted(names)} and the actuation's)")
        check_field_types(cls, rest, where)
        out = cls(actuation=act, **rest)
        out.validate(where)
        return out



class StreamEnv(_Core):
    """``n`` humanoids, each imitating the reference in its own slot.

    Args:
        model: the humanoid.
        first: a reference to fill every slot with at the start.
        n: number of environments.
        settings: the environment (:class:`EnvSettings`: the actuation, the termination thresholds, the root
            assist, the reward's joint reading), as a policy file records it.
        nthread: physics threads (``mujoco.rollout``).
        random_start: start episodes at a random frame (reference state initialisation).

    The actuation (:class:`physaug.physics.actuation.ActuationConfig`): ``control_hz`` / ``sim_hz`` substeps;
    with ``feedforward`` the reference's inverse-dynamics servo-goal offset is added to every PD target (the
    policy's action is then a correction on top of it), its root residual put on the stance feet as
    ``ff_support`` says (references with contact labels); ``kv_cap`` caps the servos' kv; with ``ctrl_ramp`` each
    servo goal moves linearly over the control step from the previous step's goal.
    """

    def __init__(self, model: HumanoidModel, first: ReferenceTrajectory, n: int, *,
                 settings: "EnvSettings | None" = None, nthread: int = 2, backend: str = "auto",
                 random_start: bool = True):
        settings = EnvSettings() if settings is None else settings
        settings.validate("StreamEnv")
        self.settings = settings
        act = self.actuation = settings.actuation
        super().__init__(model, [first], n, control_hz=act.control_hz, sim_hz=act.sim_hz, nthread=nthread,
                         backend=backend, random_start=random_start, fall_tol=settings.fall_tol,
                         drift_tol=settings.drift_tol, reward_joints=settings.reward_joints,
                         residual=settings.residual, residual_scale=settings.residual_scale,
                         residual_coef_max=settings.residual_coef_max,
                         residual_reward_weight=settings.residual_reward_weight, assist_scale=settings.assist_scale)
        self.residual_force = settings.residual_force
        self.feedforward = bool(act.feedforward)
        if self.feedforward and not self.residual_force:  # a ResidualSimulator adds the offsets too
            self.sim.close()
            self.sim = OffsetSimulator(model, n, nthread=nthread, backend=backend, timestep=1.0 / act.sim_hz)
        self.kd = np.array(model.kd, dtype=float)  #: the servos' kv in this environment's model (capped)
        act.cap_damping(self.sim.mjmodel, self.kd)
        self.sim.ctrl_ramp = bool(act.ctrl_ramp)  # the servo goals ramp over each control step (set_state: hold)
        L = first.n_frames
        self.ref_qpos = np.repeat(self.ref_qpos[:1], n, axis=0)
        self.ref_qvel = np.repeat(self.ref_qvel[:1], n, axis=0)
        self.ref_com = np.repeat(self.ref_com[:1], n, axis=0)
        self.ref_head = np.repeat(self.ref_head[:1], n, axis=0)
        self.ref_ff = np.zeros(self.ref_qpos.shape[:2] + (NU,))
        self.lengths = np.full(n, L)
        self.clip = np.arange(n)  # slot i reads reference row i
        self.slot_id = np.full(n, -1, dtype=np.int64)  # which motion (caller's id) each slot holds

    @property
    def obs_dim(self) -> int:
        return OBS_DIM

    def _grow(self, L: int) -> None:
        cur = self.ref_qpos.shape[1]
        if L <= cur:
            return

        def pad(a):
            extra = np.repeat(a[:, -1:], L - cur, axis=1)
            return np.concatenate([a, extra], axis=1)

        self.ref_qpos, self.ref_qvel, self.ref_ff = pad(self.ref_qpos), pad(self.ref_qvel), pad(self.ref_ff)
        self.ref_com, self.ref_head = pad(self.ref_com), pad(self.ref_head)

    def load(self, idx: Sequence[int], refs: Sequence[ReferenceTrajectory], ids: Sequence[int] | None = None) -> None:
        """Put reference ``refs[k]`` into slot ``idx[k]`` (the episode there must be reset afterwards)."""
        idx = np.asarray(idx, dtype=int)
        if len(idx) != len(refs):
            raise ValidationError(f"StreamEnv.load: {len(idx)} slots for {len(refs)} references")
        for r in refs:
            if abs(r.fps - self.control_hz) > 1e-6:
                raise ValidationError(f"StreamEnv: reference {r.source or r.label!r} is at {r.fps} fps, "
                                      f"expected {self.control_hz}")
            if r.n_frames < 2:
                raise ValidationError(f"StreamEnv: reference {r.source or r.label!r} has < 2 frames")
        if len(refs):
            self._grow(max(r.n_frames for r in refs))
        for k, (i, r) in enumerate(zip(idx, refs)):
            T = r.n_frames
            self.ref_qpos[i, :T], self.ref_qpos[i, T:] = r.qpos, r.qpos[-1]
            self.ref_qvel[i, :T], self.ref_qvel[i, T:] = r.qvel, r.qvel[-1]
            self.ref_com[i, :T], self.ref_com[i, T:] = r.com, r.com[-1]
            head = r.xpos[:, _HEAD]
            self.ref_head[i, :T], self.ref_head[i, T:] = head, head[-1]
            if self.feedforward:
                ff = self._ff(r)
                self.ref_ff[i, :T], self.ref_ff[i, T:] = ff, ff[-1]
            self.lengths[i] = T
            self.slot_id[i] = -1 if ids is None else int(ids[k])

    def _ff(self, r: ReferenceTrajectory) -> np.ndarray:
        key = (id(self.model), self.actuation, self.sim.dt)
        per = _FF_CACHE.setdefault(r, {})  # a pooled motion is loaded many times: compute once
        if key not in per:
            per[key] = self.actuation.feedforward_offsets(self.sim.mjmodel, r, self.model.kp, self.kd, "StreamEnv")
        return per[key]

    def reset_idx(self, idx: np.ndarray, start: np.ndarray | None = None) -> None:
        """Start episodes in slots ``idx`` from the reference state at ``start`` (default: random or 0)."""
        idx = np.asarray(idx, dtype=int)
        k = len(idx)
        if k == 0:
            return
        if start is None:
            if self.random_start:
                start = self.rng.integers(0, self.lengths[idx] - 1)
            else:
                start = np.zeros(k, dtype=int)
        start = np.asarray(start, dtype=int)
        self.frame[idx], self.steps[idx] = start, 0
        self.sim.set_state(self.ref_qpos[idx, start], self.ref_qvel[idx, start], idx)

    def step(self, action: np.ndarray):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (self.n, self.act_dim):
            raise ValidationError(f"StreamEnv: action shape {action.shape}, expected {(self.n, self.act_dim)}")
        if self.feedforward:
            nxt = np.minimum(self.frame + 1, self.lengths - 1)
            self.sim.ctrl_offset[:] = self.ref_ff[np.arange(self.n), nxt]
        return super().step(action)

    def close(self) -> None:
        self.sim.close()
