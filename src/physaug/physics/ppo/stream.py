"""A batched imitation environment whose motions change every episode, for PPO.

:class:`StreamEnv` is :class:`physaug.physics.env._Core` (the same step, reward,
observation and termination code as :class:`~physaug.physics.env.BatchedImitationEnv`,
bit for bit) with one *slot* per environment: each environment holds its own
reference, swapped at reset without rebuilding the MuJoCo model
(:meth:`StreamEnv.load`). The observation keeps its fixed size (237) whatever the
clip length; the phase is ``frame / (T - 1)`` of the clip in the slot. Optionally
(``obs_future``, ``obs_phase``) it also sees reference frames further ahead, 120
numbers each (:func:`lookahead_observation`), and not the phase. With ``obs_error``
each reference frame's state features are given as their difference from the
humanoid's own (the same information, a tracking error for the network to read).

Residual root force (MotionAug's option, off by default): with
``residual_force=True`` the action has 6 more components, a force (N) and torque
(Nm) on the free root joint, ``scale * a``, applied through ``qfrc_applied`` in
``mujoco.rollout`` (control spec ``CTRL | QFRC_APPLIED``). It makes motions less
physical; the correction's metadata records it.

Random pushes (a training-only option, off by default): with ``push_force > 0`` each
environment is pushed now and then, a horizontal force on the root (``qfrc_applied``,
the same path as the residual force), so that the policy meets states off its
references and learns to recover from them. Pushes are drawn from their own random
stream (:meth:`StreamEnv.seed`), so with them off every other draw is unchanged.
"""
from __future__ import annotations

import weakref
from typing import Iterable, Sequence

import numpy as np

from physaug.errors import ValidationError
from physaug.humanoid.mapping import ReferenceTrajectory
from physaug.humanoid.mjcf import BODY_NAMES, NU, HumanoidModel
from physaug.physics.env import OBS_DIM, _Core, _yaw, observation, reference_features
from physaug.physics.sim import Simulator

_HEAD = BODY_NAMES.index("head")
_FF_CACHE: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()
RESIDUAL_DIM = 6


#: numbers per extra reference frame in the observation: the frame's heading-invariant state features (116),
#: its root position relative to the humanoid in the heading frame (2), cos and sin of its heading offset (2)
FUTURE_DIM = 120
_SF = 116  #: state features of one humanoid or reference frame (physaug.physics.env.state_features)


def check_obs(future: Sequence[int], phase: bool) -> tuple[tuple[int, ...], bool]:
    """The observation options, checked: ``future`` distinct frame offsets > 1 (the next frame, offset 1, is
    always there), in increasing order."""
    whole = (int, np.integer)
    if isinstance(future, (str, bytes)) or not isinstance(future, Iterable) or not all(
            isinstance(k, whole) and not isinstance(k, bool) for k in future):
        raise ValidationError(f"StreamEnv: obs_future must be a list of whole frame offsets, got {future!r}")
    fut = tuple(int(k) for k in future)
    if any(k <= 1 for k in fut) or list(fut) != sorted(set(fut)):
        raise ValidationError(f"StreamEnv: obs_future must be increasing frame offsets > 1 (the next frame is "
                              f"always observed), got {list(fut)}")
    return fut, bool(phase)


def obs_dim(future: Sequence[int] = (), phase: bool = True) -> int:
    return OBS_DIM - (0 if phase else 1) + FUTURE_DIM * len(tuple(future))


def check_push(push_force, push_rate, push_s, where: str) -> None:
    """Refuse random-push settings that are not numbers >= 0, or a force with no rate; errors start with ``where``."""
    for name, v in (("push_force", push_force), ("push_rate", push_rate), ("push_s", push_s)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
            raise ValidationError(f"{where}: {name} must be a number >= 0, got {v!r}")
    if push_force > 0 and push_rate <= 0:
        raise ValidationError(f"{where}: push_force {push_force} N needs push_rate > 0 (pushes per second)")


def error_observation(obs: np.ndarray, n_future: int = 0, phase: bool = True) -> np.ndarray:
    """``obs`` (laid out as :func:`lookahead_observation`'s, ``n_future`` frames ahead, with or without the phase)
    with each reference frame's state features (116 numbers each: the next frame's, then those further ahead)
    replaced by their difference from the humanoid's own (the first 116)."""
    o = np.array(obs, dtype=np.float64, copy=True)
    want = obs_dim(range(2, 2 + n_future), phase)
    if o.shape[-1] != want:
        raise ValidationError(f"error_observation: {o.shape[-1]} numbers, expected {want} ({n_future} frames ahead, "
                              f"phase {phase})")
    own = o[..., :_SF].copy()
    head = OBS_DIM - (0 if phase else 1)
    starts = [_SF] + [head + FUTURE_DIM * k for k in range(n_future)]
    for s0 in starts:
        o[..., s0:s0 + _SF] -= own
    return o


def lookahead_observation(qpos, qvel, ref_qpos, ref_qvel, frame, length, *, future: Sequence[int] = (),
                          phase: bool = True) -> np.ndarray:
    """``[n, obs_dim(future, phase)]`` the observation of ``n`` humanoids (``qpos [n, 67]``, ``qvel [n, 51]``)
    at ``frame [n]`` of their references (``ref_qpos [n, T, 67]``, ``ref_qvel [n, T, 51]``, ``length [n]``
    frames each): :func:`physaug.physics.env.observation` of the next frame (without its last entry, the phase,
    if ``phase`` is False), then for each offset ``k`` in ``future`` the reference part of the same observation
    for frame ``frame + k`` (clamped at the clip's last frame; :func:`physaug.physics.env.reference_features`)."""
    frame, length = np.asarray(frame, dtype=int), np.asarray(length, dtype=int)
    rows = np.arange(len(frame))
    nxt = np.minimum(frame + 1, length - 1)
    base = observation(qpos, qvel, ref_qpos[rows, nxt], ref_qvel[rows, nxt], frame / (length - 1))
    parts = [base if phase else base[:, :-1]]
    yaw = _yaw(qpos[..., 3:7]) if future else None  # the humanoid's heading, once for every frame ahead
    for k in future:
        j = np.minimum(frame + k, length - 1)
        parts.append(reference_features(qpos, ref_qpos[rows, j], ref_qvel[rows, j], yaw))
    return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=-1)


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
        obs_future: reference frames further ahead in the observation, as offsets from the current frame (> 1;
            e.g. ``(3, 6, 10)``); none by default (the next frame only).
        obs_phase: keep the phase in the observation (the default).
        obs_error: give each observed reference frame's 116 state features minus the humanoid's own (the tracking
            error) instead of the features themselves: the same numbers, a linear map of them; off by default.
        reward_joints: the reward's joint reading, "sum" (the default) or "mean"
            (:mod:`physaug.physics.rewards`).
        push_force, push_rate, push_s: random pushes, for training only (0 N, the default: none). At each control
            step an environment not already being pushed starts a push with probability ``push_rate /
            control_hz``: a horizontal force on the root, direction uniform, magnitude uniform in
            ``[0, push_force]`` N, held for ``round(push_s * control_hz)`` control steps (at least one). A reset
            ends a push. Not part of a policy's environment settings: corrections never push.
    """

    def __init__(self, model: HumanoidModel, first: ReferenceTrajectory, n: int, *, control_hz: float = 30.0,
                 sim_hz: float = 120.0, nthread: int = 2, backend: str = "auto", random_start: bool = True,
                 fall_tol: float = 0.5, drift_tol: float = 0.5, residual_force: bool = False,
                 residual_scale: float = 100.0, feedforward: bool = False, ff_clip: float = 0.5,
                 kv_cap: float = 0.0, ff_support: str = "off", ctrl_ramp: bool = False,
                 obs_future: Sequence[int] = (), obs_phase: bool = True, reward_joints: str = "sum",
                 push_force: float = 0.0, push_rate: float = 0.0, push_s: float = 0.1, obs_error: bool = False):
        from physaug.physics.correct.mpc import FF_SUPPORT_MODES

        check_push(push_force, push_rate, push_s, "StreamEnv")
        self.push_force, self.push_rate = float(push_force), float(push_rate)
        self.push_steps = max(1, int(round(float(push_s) * control_hz)))

        self.obs_future, self.obs_phase = check_obs(obs_future, obs_phase)
        if not isinstance(obs_error, (bool, np.bool_)):
            raise ValidationError(f"StreamEnv: obs_error must be true or false, got {obs_error!r}")
        self.obs_error = bool(obs_error)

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
        if self.residual_force or self.feedforward or self.pushes:
            self.sim.close()
            cls = ResidualSimulator if (self.residual_force or self.pushes) else OffsetSimulator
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
        self.push_left = np.zeros(n, dtype=int)  # control steps left of each environment's push
        self.push_vec = np.zeros((n, 2))  # its horizontal force, N
        self.pushes_started = 0
        self.push_rng = np.random.default_rng()

    @property
    def pushes(self) -> bool:
        return self.push_force > 0

    def seed(self, seed) -> None:
        super().seed(seed)
        self.push_rng = np.random.default_rng([int(seed), 0x9051])  # its own stream: pushes off leave the rest as is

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
                   obs_future=tuple(env_cfg.get("obs_future", ())), obs_phase=bool(env_cfg.get("obs_phase", True)),
                   reward_joints=env_cfg.get("reward_joints", "sum"), obs_error=bool(env_cfg.get("obs_error", False)),
                   **kw)

    @property
    def act_dim(self) -> int:
        return NU + (RESIDUAL_DIM if self.residual_force else 0)

    @property
    def obs_dim(self) -> int:
        return obs_dim(self.obs_future, self.obs_phase)

    def obs(self) -> np.ndarray:
        if not self.obs_future and self.obs_phase:
            o = super().obs()  # the imitation environment's own, bit for bit
        else:
            o = lookahead_observation(self.sim.qpos, self.sim.qvel, self.ref_qpos, self.ref_qvel, self.frame,
                                      self.lengths, future=self.obs_future, phase=self.obs_phase)
        if self.obs_error:
            o = error_observation(o, len(self.obs_future), self.obs_phase)
        return o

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
        self.push_left[idx] = 0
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
        elif self.pushes:
            self.sim.qfrc_root[:] = 0.0
        if self.pushes:
            self._push()
        if self.feedforward:
            nxt = np.minimum(self.frame + 1, self.lengths - 1)
            self.sim.ctrl_offset[:] = self.ref_ff[np.arange(self.n), nxt]
        return super().step(action)

    def _push(self) -> None:
        """Start new pushes and add the running ones to the root's applied force."""
        free = self.push_left == 0
        u = self.push_rng.random((self.n, 3))  # drawn for every environment each step: the stream's use is fixed
        new = free & (u[:, 0] < self.push_rate / self.control_hz)
        if np.any(new):
            ang = 2 * np.pi * u[new, 1]
            mag = self.push_force * u[new, 2]
            self.push_vec[new] = mag[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
            self.push_left[new] = self.push_steps
            self.pushes_started += int(new.sum())
        on = self.push_left > 0
        self.sim.qfrc_root[on, :2] += self.push_vec[on]
        self.push_left[on] -= 1

    def close(self) -> None:
        self.sim.close()
