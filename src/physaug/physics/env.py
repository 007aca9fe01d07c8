"""The imitation environment (gymnasium API): the humanoid tracks a reference trajectory.

* Control at ``control_hz`` (30 Hz), physics at ``sim_hz`` (240 Hz): each
  control step holds the PD targets for ``sim_hz / control_hz`` physics steps.
* **Action** ``[45]``: one rotation vector per ball joint, the PD target
  *relative to the reference pose* of the next frame:
  ``target_j = q^_j(t+1) * exp(a_j)``; the servo goal is ``log(target_j)``. With a root assist
  (``residual``, :mod:`physaug.physics.assist`) 0, 1 or 6 more components follow; its wrench on the root is
  computed from the state at the step's start and held over the substeps, its size is in ``last_assist``
  (``[n, 2]``: ``|F| / (m g)``, ``|tau| / (m g h)``) and the step's ``info`` (``assist_force_bw``,
  ``assist_torque_bwh``), and ``set_assist_scale`` scales it.
* **Observation** ``[237]``: the humanoid's pose and velocity (116), the
  reference's at the next frame (116), the reference root's position and heading
  relative to the humanoid (4) and the phase in [0, 1] (1). Poses: root height,
  root orientation with the heading removed, the 15 joint quaternions; velocities:
  root linear velocity in the heading frame, root and joint angular velocities.
* **Reward**: :func:`physaug.physics.rewards.humanoid_reward` (paper eqs. 14-17)
  against the reference frame reached; ``info`` carries each term. ``reward_joints``
  picks how its pose and velocity errors run over the joints: ``"sum"`` (the
  default, as printed) or ``"mean"`` (DeepMimic's normalised joint weights).
* **Episodes** start from the reference state at a random frame (``random_start``),
  are *terminated* when the head height differs from the reference's by more than
  ``fall_tol`` (a fall) or the root strays more than ``drift_tol`` horizontally
  from it, and *truncated* at the end of the clip.

:class:`BatchedImitationEnv` runs ``num_envs`` of them in one
:class:`~physaug.physics.sim.Simulator` (``mujoco.rollout`` on ``nthread`` threads)
with all the per-step maths in batched numpy: a gymnasium ``VectorEnv`` with
same-step autoreset. :class:`ImitationEnv` is the single environment on the same
core, so both produce the same numbers for the same seed.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from physaug import rotations as R
from physaug.errors import ValidationError
from physaug.humanoid.mapping import ReferenceTrajectory
from physaug.humanoid.mjcf import BODY_NAMES, NQ, NU, NV, HumanoidModel
from physaug.physics.assist import EXTRA_DIMS, RootPD, check_mode, reward_weight, scaled_coefficient
from physaug.physics.rewards import humanoid_reward
from physaug.physics.sim import ResidualSimulator, Simulator

OBS_DIM = 2 * 116 + 4 + 1
_HEAD = BODY_NAMES.index("head")


def _yaw(q: np.ndarray) -> np.ndarray:
    """Heading (rad about +Z) of the body x axis (MuJoCo frame, the humanoid faces +X)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))


def _rotz(a: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v [..., 3]`` by angles ``a [...]`` about +Z."""
    c, s = np.cos(a), np.sin(a)
    out = np.empty(np.broadcast_shapes(np.shape(v), np.shape(a) + (3,)))
    out[..., 0] = c * v[..., 0] - s * v[..., 1]
    out[..., 1] = s * v[..., 0] + c * v[..., 1]
    out[..., 2] = v[..., 2]
    return out


def _zquat(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    z = np.zeros(a.shape + (4,))
    z[..., 0] = np.cos(a / 2)
    z[..., 3] = np.sin(a / 2)
    return z


def state_features(qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """``[..., 116]`` heading-invariant features of humanoid states ``qpos [..., 67]``, ``qvel [..., 51]``."""
    qpos = np.asarray(qpos)
    qvel = np.asarray(qvel)
    root_q = qpos[..., 3:7]
    yaw = _yaw(root_q)
    rq = R.mul(_zquat(-yaw), root_q)
    rq = np.where(rq[..., :1] < 0, -rq, rq)
    jq = qpos[..., 7:].reshape(qpos.shape[:-1] + (15, 4))
    jq = np.where(jq[..., :1] < 0, -jq, jq).reshape(qpos.shape[:-1] + (60,))
    lin = _rotz(-yaw, qvel[..., 0:3])
    return np.concatenate([qpos[..., 2:3], rq, jq, lin, qvel[..., 3:]], axis=-1)


def reference_features(qpos, ref_qpos, ref_qvel, yaw=None) -> np.ndarray:
    """``[..., 120]`` the reference's part of the observation: its state features (116), its root position
    relative to the humanoid's in the humanoid's heading frame (2), cos and sin of its heading offset (2).
    ``yaw``: the humanoid's heading, if already known."""
    if yaw is None:
        yaw = _yaw(qpos[..., 3:7])
    d = ref_qpos[..., 0:3] - qpos[..., 0:3]
    rel = _rotz(-yaw, d)[..., :2]
    dyaw = _yaw(ref_qpos[..., 3:7]) - yaw
    return np.concatenate([state_features(ref_qpos, ref_qvel), rel, np.cos(dyaw)[..., None],
                           np.sin(dyaw)[..., None]], axis=-1)


def observation(qpos, qvel, ref_qpos, ref_qvel, phase) -> np.ndarray:
    """``[..., 237]`` the environment's observation (see the module docstring)."""
    yaw = _yaw(qpos[..., 3:7])
    return np.concatenate([state_features(qpos, qvel), reference_features(qpos, ref_qpos, ref_qvel, yaw),
                           np.asarray(phase)[..., None]], axis=-1)


def pd_targets(ref_qpos: np.ndarray, action: np.ndarray) -> np.ndarray:
    """Servo goals ``[..., 45]`` (rotation vectors) from reference qpos ``[..., 67]`` and actions ``[..., 45]``."""
    lead = np.shape(action)[:-1]
    rq = ref_qpos[..., 7:].reshape(lead + (15, 4))
    a = np.asarray(action, dtype=float).reshape(lead + (15, 3))
    return R.to_rotvec(R.mul(rq, R.from_rotvec(a))).reshape(lead + (45,))


class _Core:
    """The batched episode logic shared by both environments."""

    def __init__(self, model: HumanoidModel, references: Sequence[ReferenceTrajectory], n: int, *,
                 control_hz: float = 30.0, sim_hz: float = 240.0, nthread: int = 1, backend: str = "auto",
                 random_start: bool = True, fall_tol: float = 0.5, drift_tol: float = 0.5,
                 max_episode_steps: int | None = None, reward_joints: str = "sum", residual: str = "none",
                 residual_scale: float = 100.0, residual_coef_max: float = 1.0,
                 residual_reward_weight: float | None = None, assist_scale: float = 1.0):
        from physaug.physics.rewards import check_joints

        self.reward_joints = check_joints(reward_joints)
        self.residual = check_mode(residual, "imitation env")
        self.residual_scale, self.residual_coef_max = float(residual_scale), float(residual_coef_max)
        self.residual_reward_weight = reward_weight(self.residual, residual_reward_weight)
        if isinstance(references, ReferenceTrajectory):
            references = [references]
        if not references:
            raise ValidationError("imitation env: no reference trajectories")
        nsub = sim_hz / control_hz
        if abs(nsub - round(nsub)) > 1e-6 or round(nsub) < 1:
            raise ValidationError(f"imitation env: sim_hz {sim_hz} must be a multiple of control_hz {control_hz}")
        for r in references:
            if abs(r.fps - control_hz) > 1e-6:
                raise ValidationError(f"imitation env: reference {r.source or r.label!r} is at {r.fps} fps; retarget it "
                                      f"with fps={control_hz} (Retargeter.to_reference(motion, fps=...))")
            if r.n_frames < 2:
                raise ValidationError(f"imitation env: reference {r.source or r.label!r} has < 2 frames")
        self.model = model
        self.nsub = int(round(nsub))
        self.control_hz = float(control_hz)
        sim_cls = Simulator if self.residual == "none" else ResidualSimulator
        self.sim = sim_cls(model, n, nthread=nthread, backend=backend, timestep=1.0 / sim_hz)
        self.n = n
        self.root_pd = RootPD.for_humanoid(model, gravity=float(abs(self.sim.mjmodel.opt.gravity[2])))
        self.last_assist = np.zeros((n, 2))  #: [n, 2] |F| / (m g) and |tau| / (m g h) of each env's last step
        self.assist_scale = 1.0
        self.set_assist_scale(assist_scale)
        Tmax = max(r.n_frames for r in references)
        C = len(references)
        self.lengths = np.array([r.n_frames for r in references])

        def pad(name, shape):
            a = np.zeros((C, Tmax) + shape)
            for c, r in enumerate(references):
                v = getattr(r, name)
                a[c, :len(v)] = v
                a[c, len(v):] = v[-1]
            return a

        self.ref_qpos = pad("qpos", (NQ,))
        self.ref_qvel = pad("qvel", (NV,))
        self.ref_com = pad("com", (3,))
        self.ref_head = pad("xpos", (16, 3))[:, :, _HEAD]
        self.random_start = random_start
        self.fall_tol, self.drift_tol = float(fall_tol), float(drift_tol)
        self.max_episode_steps = max_episode_steps
        self.clip = np.zeros(n, dtype=int)
        self.frame = np.zeros(n, dtype=int)
        self.steps = np.zeros(n, dtype=int)
        self.rng = np.random.default_rng()

    def seed(self, seed):
        self.rng = np.random.default_rng(seed)

    @property
    def act_dim(self) -> int:
        """The action's size: 45 joint components, then the assist's (:data:`physaug.physics.assist.EXTRA_DIMS`)."""
        return NU + EXTRA_DIMS[self.residual]

    def set_assist_scale(self, scale: float) -> None:
        """Multiply the root assist's wrench by ``scale`` (>= 0) from the next step on (0: the physics of no
        assist)."""
        s = float(scale)
        if not (np.isfinite(s) and s >= 0):
            raise ValidationError(f"imitation env: the assist scale must be a finite number >= 0, got {scale!r}")
        self.assist_scale = s

    def _assist(self, action: np.ndarray) -> np.ndarray:
        """``[n, 6]`` the root's generalised force for the step about to be taken (the state now, the reference at
        the current frame, the action's assist components)."""
        mode, c = self.residual, self.clip
        if mode == "learned":
            q = self.residual_scale * action[:, NU:]
        else:
            qpos, qvel = self.sim.qpos, self.sim.qvel
            F, tau = self.root_pd.wrench(qpos, qvel, self.ref_qpos[c, self.frame], self.ref_qvel[c, self.frame])
            q = self.root_pd.qfrc(qpos, F, tau)
            if mode == "pd_scaled":
                q = q * scaled_coefficient(action[:, NU], self.residual_coef_max)[:, None]
            elif mode == "pd_refine":
                q = q + self.residual_scale * action[:, NU:]
        return q if self.assist_scale == 1.0 else self.assist_scale * q

    def reset_idx(self, idx: np.ndarray) -> None:
        k = len(idx)
        if k == 0:
            return
        c = self.rng.integers(0, len(self.lengths), size=k)
        f = self.rng.integers(0, self.lengths[c] - 1) if self.random_start else np.zeros(k, dtype=int)
        self.clip[idx], self.frame[idx], self.steps[idx] = c, f, 0
        self.sim.set_state(self.ref_qpos[c, f], self.ref_qvel[c, f], idx)

    def obs(self) -> np.ndarray:
        c, f = self.clip, self.frame
        nxt = np.minimum(f + 1, self.lengths[c] - 1)
        phase = f / (self.lengths[c] - 1)
        return observation(self.sim.qpos, self.sim.qvel, self.ref_qpos[c, nxt], self.ref_qvel[c, nxt], phase)

    def step(self, action: np.ndarray):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (self.n, self.act_dim):
            raise ValidationError(f"imitation env: action shape {action.shape}, expected {(self.n, self.act_dim)}")
        if not np.all(np.isfinite(action)):
            raise ValidationError("imitation env: non-finite action")
        qfrc = None
        if self.residual != "none":
            qfrc = self._assist(action)
            self.sim.qfrc_root[:] = qfrc
            self.last_assist[:] = self.root_pd.sizes(qfrc)
            action = action[:, :NU]
        c = self.clip
        nxt = np.minimum(self.frame + 1, self.lengths[c] - 1)
        self.sim.step(pd_targets(self.ref_qpos[c, nxt], action), self.nsub)
        self.frame = nxt
        self.steps += 1
        qpos, qvel = self.sim.qpos, self.sim.qvel
        xpos, xmat = self.model.fk_mat(qpos)
        com = self.model.com(qpos, xpos, xmat)
        reward, terms = humanoid_reward(qpos, qvel, com, self.ref_qpos[c, nxt], self.ref_qvel[c, nxt],
                                        self.ref_com[c, nxt], joints=self.reward_joints)
        w = self.residual_reward_weight
        if w > 0:  # the assist's reward term beside the imitation reward, the weights summing to 1
            reward = (1.0 - w) * reward + w * self.root_pd.reward(qfrc if qfrc is not None else np.zeros((self.n, 6)))
        fell = np.abs(xpos[:, _HEAD, 2] - self.ref_head[c, nxt, 2]) > self.fall_tol
        drift = np.linalg.norm(qpos[:, :2] - self.ref_qpos[c, nxt, :2], axis=-1) > self.drift_tol
        bad = ~np.all(np.isfinite(qpos), axis=-1)
        terminated = fell | drift | bad
        truncated = (nxt >= self.lengths[c] - 1) & ~terminated
        if self.max_episode_steps is not None:
            truncated |= (self.steps >= self.max_episode_steps) & ~terminated
        reward = np.where(bad, 0.0, reward)
        info = {k: v for k, v in terms.items()}
        info.update(fell=fell, drifted=drift, frame=nxt.copy(), clip=c.copy(),
                    assist_force_bw=self.last_assist[:, 0].copy(), assist_torque_bwh=self.last_assist[:, 1].copy())
        return reward, terminated, truncated, info


def _spaces(act_dim: int = NU):
    import gymnasium as gym

    obs = gym.spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float64)
    act = gym.spaces.Box(-np.pi, np.pi, shape=(act_dim,), dtype=np.float64)
    return obs, act


try:  # gymnasium is a core dependency; without it the module still imports (the env classes then fail)
    import gymnasium as _gym
    from gymnasium.vector import AutoresetMode as _AutoresetMode
    from gymnasium.vector import VectorEnv as _VectorEnv

    _EnvBase = _gym.Env
except ImportError:  # pragma: no cover
    _gym, _VectorEnv, _AutoresetMode = None, object, None
    _EnvBase = object


class ImitationEnv(_EnvBase):
    """One humanoid imitating reference trajectories (gymnasium ``Env``).

    Args:
        model: the humanoid.
        references: one or more :class:`ReferenceTrajectory` at ``control_hz`` (each
            episode picks one at random).
        control_hz, sim_hz: control and physics rates.
        random_start: start at a random frame (else frame 0).
        fall_tol: m, head-height deviation from the reference that ends an episode.
        drift_tol: m, horizontal root deviation that ends an episode.
        max_episode_steps: optional cap on control steps.
        residual: the root assist, "none" (default), "learned", "pd", "pd_scaled" or "pd_refine"
            (:mod:`physaug.physics.assist`), with ``residual_scale`` (N or Nm per unit of a learned action),
            ``residual_coef_max`` ("pd_scaled"'s bound), ``residual_reward_weight`` (the reward term's weight;
            None: 0.1 in the PD modes, else 0) and ``assist_scale`` (the wrench's factor, 1).
        render_mode: ``"rgb_array"``: :meth:`render` returns the humanoid as MuJoCo draws it, ``[H, W, 3]``
            ``uint8`` (offscreen; :class:`physaug.humanoid.render.SimRenderer`), ``render_size = (W, H)``.

    Registered with gymnasium as ``physaug/Imitation-v0`` (:func:`make_imitation_env`)::

        env = gymnasium.make("physaug/Imitation-v0", motion="clip.amc", render_mode="rgb_array")
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, model: HumanoidModel, references, *, render_mode: str | None = None,
                 render_size: tuple[int, int] = (480, 360), **kw):
        kw.pop("nthread", None)
        if render_mode not in (None, "rgb_array"):
            raise ValidationError(f"imitation env: render_mode {render_mode!r} (supported: 'rgb_array')")
        self._core = _Core(model, references, 1, nthread=1, backend="serial", **kw)
        self.observation_space, self.action_space = _spaces(self._core.act_dim)
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, render_fps=int(round(self._core.control_hz)))
        self._render_size = (int(render_size[0]), int(render_size[1]))
        self._renderer = None

    def render(self):
        """The humanoid now, ``[H, W, 3]`` ``uint8`` (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            from physaug.humanoid.render import SimRenderer

            self._renderer = SimRenderer(self._core.model.xml, *self._render_size)
        return self._renderer.frame(self.qpos)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    @property
    def core(self) -> _Core:
        return self._core

    def reset(self, *, seed: int | None = None, options=None):
        if _gym is not None:
            super().reset(seed=seed)
        if seed is not None:
            self._core.seed(seed)
        self._core.reset_idx(np.array([0]))
        return self._core.obs()[0], {"frame": int(self._core.frame[0]), "clip": int(self._core.clip[0])}

    def step(self, action):
        r, term, trunc, info = self._core.step(np.asarray(action, dtype=np.float64)[None])
        obs = self._core.obs()[0]
        return obs, float(r[0]), bool(term[0]), bool(trunc[0]), {k: np.asarray(v)[0].item() for k, v in info.items()}

    @property
    def qpos(self) -> np.ndarray:
        return self._core.sim.qpos[0].copy()

    @property
    def qvel(self) -> np.ndarray:
        return self._core.sim.qvel[0].copy()


class BatchedImitationEnv(_VectorEnv):
    """``num_envs`` humanoids stepped at once (gymnasium ``VectorEnv``, same-step autoreset).

    Finished environments restart inside ``step``; their last observation is in
    ``info["final_obs"]`` (rows where ``info["_final_obs"]`` is true). Arguments as
    :class:`ImitationEnv`, plus ``nthread`` (physics threads) and ``backend``.
    """

    metadata = {"autoreset_mode": _AutoresetMode.SAME_STEP if _AutoresetMode is not None else "SameStep"}

    def __init__(self, model: HumanoidModel, references, num_envs: int, *, nthread: int = 2, **kw):
        self._core = _Core(model, references, int(num_envs), nthread=nthread, **kw)
        self.num_envs = int(num_envs)
        self.single_observation_space, self.single_action_space = _spaces(self._core.act_dim)
        import gymnasium as gym

        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)

    @property
    def core(self) -> _Core:
        return self._core

    def reset(self, *, seed: int | None = None, options=None):
        if seed is not None:
            self._core.seed(seed)
        self._core.reset_idx(np.arange(self.num_envs))
        return self._core.obs(), {"frame": self._core.frame.copy(), "clip": self._core.clip.copy()}

    def step(self, actions):
        r, term, trunc, info = self._core.step(actions)
        done = term | trunc
        if np.any(done):
            info["final_obs"] = self._core.obs()
            info["_final_obs"] = done
            self._core.reset_idx(np.flatnonzero(done))
        return self._core.obs(), r, term, trunc, info

    def close(self, **kw):
        self._core.sim.close()


ENV_ID = "physaug/Imitation-v0"  #: the gymnasium id (registered by ``import physaug``)


def make_imitation_env(motion, *, skeleton=None, render_mode: str | None = None, control_hz: float = 30.0,
                       feet: str = "contact", **kw) -> ImitationEnv:
    """The imitation env of one motion (a :class:`~physaug.types.Motion` or a file: ``.amc`` with its ASF,
    ``.bvh``, ``.npz``): a humanoid built for its skeleton tracks its reference at ``control_hz`` (``feet`` as
    :meth:`physaug.humanoid.mapping.Retargeter.to_reference`). ``kw``: those of :class:`ImitationEnv`.
    ``gymnasium.make(ENV_ID, motion=...)`` calls this."""
    from physaug.humanoid import Retargeter, build_humanoid
    from physaug.types import Motion

    if not isinstance(motion, Motion):
        from physaug.io import load_motion

        motion = load_motion(motion, skeleton=skeleton)
    hum = build_humanoid(motion.skeleton)
    ref = Retargeter(hum, motion.skeleton).to_reference(motion, fps=control_hz, feet=feet)
    return ImitationEnv(hum, ref, render_mode=render_mode, control_hz=control_hz, **kw)
