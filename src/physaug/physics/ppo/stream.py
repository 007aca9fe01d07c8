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
from typing import Sequence

import numpy as np

from physaug.errors import ValidationError
from physaug.humanoid.mapping import ReferenceTrajectory
from physaug.humanoid.mjcf import BODY_NAMES, NU, HumanoidModel
from physaug.physics.env import OBS_DIM, _Core
from physaug.physics.sim import Simulator

_HEAD = BODY_NAMES.index("head")
_FF_CACHE: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()
RESIDUAL_DIM = 6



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
        control_hz, sim_hz: control and physics rates (``sim_hz / control_hz`` substeps).
        nthread: physics threads (``mujoco.rollout``).
        random_start: start episodes at a random frame (reference state initialisation).
        fall_tol, drift_tol: termination thresholds, as the imitation environment.
        residual_force: add 6 action components, a root force/torque (see module doc).
        residual_scale: N (and Nm) per unit of those components.
        feedforward: add the inverse-dynamics feed-forward servo-goal offset of the reference
            (:func:`physaug.physics.correct.mpc.feedforward_targets`: ``mj_inverse`` torques / kp
            plus the servo velocity lead, clamped to ``ff_clip`` rad) to every PD target; the
            policy's action is then a correction on top of it.
        kv_cap: cap each servo's kv at ``kv_cap x 2 I / dt``, as the sampling corrector does
            (:func:`physaug.physics.correct.mpc.cap_servo_damping`; 0, the default: the model's kv).
        ctrl_ramp: move each servo goal linearly over the control step from the previous step's goal, as the
            sampling corrector's ``MPCConfig.ctrl_ramp`` (its default); off (goals held) by default here.
        ff_support: with ``feedforward``, put the inverse dynamics' root residual (the floor's support) on the
            feet the reference has in contact, as the sampling corrector's ``MPCConfig.ff_support`` ("off", the
            default; "full"; "feasible"); needs references with contact labels (``feet="contact"``).
        reward_joints: the reward's joint reading, "sum" (the default) or "mean"
            (:mod:`physaug.physics.rewards`).
    """

    def __init__(self, model: HumanoidModel, first: ReferenceTrajectory, n: int, *, control_hz: float = 30.0,
                 sim_hz: float = 120.0, nthread: int = 2, backend: str = "auto", random_start: bool = True,
                 fall_tol: float = 0.5, drift_tol: float = 0.5, residual_force: bool = False,
                 residual_scale: float = 100.0, feedforward: bool = False, ff_clip: float = 0.5,
                 kv_cap: float = 0.0, ff_support: str = "off", ctrl_ramp: bool = False, reward_joints: str = "sum"):
        from physaug.physics.correct.mpc import FF_SUPPORT_MODES

        if ff_support not in FF_SUPPORT_MODES:
            raise ValidationError(f"StreamEnv: ff_support must be one of {FF_SUPPORT_MODES}, got {ff_support!r}")
        self.ff_support = ff_support
        if not (np.isfinite(kv_cap) and kv_cap >= 0):
            raise ValidationError(f"StreamEnv: kv_cap must be >= 0, got {kv_cap}")
        super().__init__(model, [first], n, control_hz=control_hz, sim_hz=sim_hz, nthread=nthread, backend=backend,
                         random_start=random_start, fall_tol=fall_tol, drift_tol=drift_tol,
                         reward_joints=reward_joints)
        self.residual_force = bool(residual_force)
        self.residual_scale = float(residual_scale)
        self.feedforward, self.ff_clip = bool(feedforward), float(ff_clip)
        if self.residual_force or self.feedforward:
            self.sim.close()
            cls = ResidualSimulator if self.residual_force else OffsetSimulator
            self.sim = cls(model, n, nthread=nthread, backend=backend, timestep=1.0 / sim_hz)
        from physaug.physics.correct.mpc import cap_servo_damping

        self.kv_cap = float(kv_cap)
        self.kd = np.array(model.kd, dtype=float)  #: the servos' kv in this environment's model (capped)
        cap_servo_damping(self.sim.mjmodel, self.kd, self.kv_cap)
        self.ctrl_ramp = bool(ctrl_ramp)
        self.sim.ctrl_ramp = self.ctrl_ramp  # the servo goals ramp over each control step (set_state: hold)
        L = first.n_frames
        self.ref_qpos = np.repeat(self.ref_qpos[:1], n, axis=0)
        self.ref_qvel = np.repeat(self.ref_qvel[:1], n, axis=0)
        self.ref_com = np.repeat(self.ref_com[:1], n, axis=0)
        self.ref_head = np.repeat(self.ref_head[:1], n, axis=0)
        self.ref_ff = np.zeros(self.ref_qpos.shape[:2] + (NU,))
        self.lengths = np.full(n, L)
        self.clip = np.arange(n)  # slot i reads reference row i
        self.slot_id = np.full(n, -1, dtype=np.int64)  # which motion (caller's id) each slot holds

    @classmethod
    def from_config(cls, model: HumanoidModel, first: ReferenceTrajectory, n: int, env_cfg: dict, **kw) -> "StreamEnv":
        """The environment a policy's settings describe (``TrainConfig.env_dict()``, a saved policy's ``env``; keys
        it lacks take their defaults); ``kw``: the rest (``nthread``, ``random_start``, ...)."""
        return cls(model, first, n, control_hz=env_cfg.get("control_hz", 30.0), sim_hz=env_cfg.get("sim_hz", 120.0),
                   fall_tol=env_cfg.get("fall_tol", 0.5), drift_tol=env_cfg.get("drift_tol", 0.5),
                   residual_force=env_cfg.get("residual_force", False),
                   residual_scale=env_cfg.get("residual_scale", 100.0), feedforward=env_cfg.get("feedforward", False),
                   ff_clip=env_cfg.get("ff_clip", 0.5), kv_cap=env_cfg.get("kv_cap", 0.0),
                   ff_support=env_cfg.get("ff_support", "off"), ctrl_ramp=bool(env_cfg.get("ctrl_ramp", False)),
                   reward_joints=env_cfg.get("reward_joints", "sum"), **kw)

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
        key = (id(self.model), self.ff_clip, self.sim.dt, self.kv_cap, self.ff_support)
        per = _FF_CACHE.setdefault(r, {})  # a pooled motion is loaded many times: compute once
        if key not in per:
            from physaug.physics.correct.mpc import feedforward_targets

            contact = None
            if self.ff_support != "off":
                contact = r.meta.get("contact") if hasattr(r.meta, "get") else None
                if contact is None:
                    raise ValidationError(f"StreamEnv: ff_support {self.ff_support!r} needs references with contact "
                                          "labels (reference_feet \"contact\")")
            per[key] = feedforward_targets(self.sim.mjmodel, r, self.model.kp, self.kd, self.ff_clip,
                                           contact=contact, support=self.ff_support)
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
