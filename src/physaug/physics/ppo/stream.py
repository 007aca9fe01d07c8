"""A batched imitation environment whose motions change every episode, for PPO.

:class:`StreamEnv` is :class:`physaug.physics.env._Core` (the same step, reward,
observation and termination code as :class:`~physaug.physics.env.BatchedImitationEnv`,
bit for bit) with one *slot* per environment: each environment holds its own
reference, swapped at reset without rebuilding the MuJoCo model
(:meth:`StreamEnv.load`). The observation keeps its fixed size (237) whatever the
clip length; the phase is ``frame / (T - 1)`` of the clip in the slot.

Residual root force (MotionAug's option, off by default): with
``residual_force=True`` the action has 6 more components, a force (N) and torque
(Nm) on the free root joint, ``scale * a``, applied through ``qfrc_applied`` in
``mujoco.rollout`` (control spec ``CTRL | QFRC_APPLIED``). It makes motions less
physical; the correction's metadata records it.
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
from physaug.physics.env import OBS_DIM, _Core
from physaug.physics.sim import Simulator

_HEAD = BODY_NAMES.index("head")
_FF_CACHE: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()
RESIDUAL_DIM = 6


@dataclass(frozen=True)
class EnvSettings:
    """A policy's environment, saved with it (:meth:`to_dict`) and read back strictly (:meth:`from_dict`)."""

    actuation: ActuationConfig = PPO_ACTUATION  #: rates, feed-forward, servo damping cap, goal ramp, reference kind
    fall_tol: float = 0.5  #: m, head-height deviation from the reference that ends an episode
    drift_tol: float = 0.5  #: m, horizontal root deviation that ends an episode
    residual_force: bool = False  #: 6 more action components: a root force and torque (see the module doc)
    residual_scale: float = 100.0  #: N (and Nm) per unit of those components
    reward_joints: str = "sum"  #: the reward's joint reading, "sum" or "mean" (physaug.physics.rewards)

    def validate(self, where: str = "EnvSettings") -> None:
        from physaug.physics.rewards import JOINT_READINGS

        if not isinstance(self.actuation, ActuationConfig):
            raise ValidationError(f"{where}: actuation must be an ActuationConfig, got {self.actuation!r}")
        self.actuation.validate(where)
        if self.reward_joints not in JOINT_READINGS:
            raise ValidationError(f"{where}: reward_joints must be one of {JOINT_READINGS}, got {self.reward_joints!r}")

    def to_dict(self) -> dict:
        return {"actuation": self.actuation.to_dict(), **{f.name: getattr(self, f.name) for f in fields(self)
                                                          if f.name != "actuation"}}

    @classmethod
    def from_dict(cls, d: dict, where: str = "policy environment") -> "EnvSettings":
        """The settings ``d`` records: :meth:`to_dict`'s form, or the flat form of older policy files (the
        actuation's fields beside the others, missing ones at :data:`PPO_ACTUATION`'s values); unknown keys and
        values of the wrong type are refused."""
        from physaug.fields import check_field_types
        from physaug.physics.knobs import REMOVED_TRAIN, drop_removed

        if not isinstance(d, dict):
            raise ValidationError(f"{where}: expected a table of settings, got {type(d).__name__}")
        d = drop_removed(d, REMOVED_TRAIN, where)
        act, rest = split_actuation(d, PPO_ACTUATION, where)
        names = {f.name for f in fields(cls)} - {"actuation"}
        bad = sorted(set(rest) - names)
        if bad:
            raise ValidationError(f"{where}: unknown settings {bad} (known: {sorted(names)} and the actuation's)")
        check_field_types(cls, rest, where)
        out = cls(actuation=act, **rest)
        out.validate(where)
        return out



class OffsetSimulator(Simulator):
    """:class:`Simulator` that adds ``ctrl_offset [n, nu]`` (feed-forward servo-goal offsets) to every
    control it is given."""

    def __init__(self, model, n: int = 1, **kw):
        super().__init__(model, n, **kw)
        self.ctrl_offset = np.zeros((self.n, self.nu))

    def step(self, ctrl: np.ndarray, nsub: int) -> None:
        super().step(np.asarray(ctrl, dtype=np.float64) + self.ctrl_offset, nsub)


class ResidualSimulator(OffsetSimulator):
    """:class:`OffsetSimulator` that also applies generalised forces on the free root (``qfrc_applied[:6]``)."""

    def __init__(self, model, n: int = 1, **kw):
        super().__init__(model, n, **kw)
        import mujoco

        self.qfrc_root = np.zeros((self.n, RESIDUAL_DIM))
        self._cspec = int(mujoco.mjtState.mjSTATE_CTRL) | int(mujoco.mjtState.mjSTATE_QFRC_APPLIED)
        self._ctrl2 = np.zeros((self.n, 1, self.nu + self.nv))

    def step(self, ctrl: np.ndarray, nsub: int) -> None:
        m = self.mjmodel
        ctrl = np.asarray(ctrl, dtype=np.float64) + self.ctrl_offset
        sub = self.substep_controls(ctrl, nsub)  # [n, 1 or nsub, nu]
        if self.backend == "serial":
            def root_force(i, d):
                d.qfrc_applied[:] = 0.0
                d.qfrc_applied[:RESIDUAL_DIM] = self.qfrc_root[i]

            self._step_serial(sub, nsub, root_force)
            return
        if self._ctrl2.shape[1] != sub.shape[1]:
            self._ctrl2 = np.zeros((self.n, sub.shape[1], self.nu + self.nv))
        self._ctrl2[:, :, :self.nu] = sub
        self._ctrl2[:, :, self.nu:self.nu + RESIDUAL_DIM] = self.qfrc_root[:, None]
        if self._out is None or self._out.shape[1] != nsub:
            self._out = np.empty((self.n, nsub, self.nstate))
        self._pool.rollout([m] * self.n, self._datas, self.state, self._ctrl2, control_spec=self._cspec, nstep=nsub,
                           state=self._out)
        self.state[:] = self._out[:, -1]


class StreamEnv(_Core):
    """``n`` humanoids, each imitating the reference in its own slot.

    Args:
        model: the humanoid.
        first: a reference to fill every slot with at the start.
        n: number of environments.
        settings: the environment (:class:`EnvSettings`: the actuation, the termination thresholds, the residual
            force, the reward's joint reading), as a policy file records it.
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
                         drift_tol=settings.drift_tol, reward_joints=settings.reward_joints)
        self.residual_force = bool(settings.residual_force)
        self.residual_scale = float(settings.residual_scale)
        self.feedforward = bool(act.feedforward)
        if self.residual_force or self.feedforward:
            self.sim.close()
            cls = ResidualSimulator if self.residual_force else OffsetSimulator
            self.sim = cls(model, n, nthread=nthread, backend=backend, timestep=1.0 / act.sim_hz)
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
    def act_dim(self) -> int:
        return NU + (RESIDUAL_DIM if self.residual_force else 0)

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
        if self.residual_force:
            if not np.all(np.isfinite(action)):
                raise ValidationError("StreamEnv: non-finite action")
            self.sim.qfrc_root[:] = self.residual_scale * action[:, NU:]
            action = action[:, :NU]
        if self.feedforward:
            nxt = np.minimum(self.frame + 1, self.lengths - 1)
            self.sim.ctrl_offset[:] = self.ref_ff[np.arange(self.n), nxt]
        return super().step(action)

    def close(self) -> None:
        self.sim.close()
