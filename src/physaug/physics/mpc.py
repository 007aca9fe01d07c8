"""Sampling-based tracking MPC: predictive sampling over PD-target offsets on a receding horizon.

The humanoid's 45 position servos are driven, at every control step ``t`` (30 Hz),
towards ``log(q^_j(t+1) exp(a_j)) + f_j(t+1)``: the reference pose of the next
frame (exactly the imitation environment's action convention,
:func:`physaug.physics.env.pd_targets`), an offset ``a`` that the planner
chooses, and an optional feed-forward term ``f`` from inverse dynamics of the
reference (``mj_inverse``: the joint torques the reference needs, divided by the
servo gain, plus the servo's velocity lead ``kv/kp * omega^``); the rates, the feed-forward, the servo
damping cap and the goal ramp are the config's :class:`~physaug.physics.actuation.ActuationConfig`.

Planner (predictive sampling, Howell et al. 2022, as in MuJoCo MPC): the plan is
the offset sequence ``U [H, 45]`` over ``H`` control steps, parameterised by a
few knots (linear interpolation). Each replanning draws ``K - 1`` perturbed
plans around the nominal (the previous plan shifted by the steps executed),
keeps the nominal itself as sample 0, rolls all ``K`` out from the current
physics state with one ``mujoco.rollout`` call (``nthread`` threads, no Python
inside the physics loop), scores them with the paper's reward plus balance
terms, and executes the first ``replan_every`` control steps of the best one.
With ``prune_steps`` the samples are cut in half (``prune_keep``) at the listed horizon steps by their cost so
far (successive halving, on by default; with ``fallback``, :func:`make_tracker` corrects a clip that still
fails once more unpruned).
The executed states are read from a rollout (no second simulation of the executed plan), so the
result is a function of the start state, the reference, the config and the seed
only: bit for bit reproducible.

No residual (non-physical) root forces are applied: the humanoid is moved by its
joint servos and ground contact alone.
"""
from __future__ import annotations

import copy
import dataclasses
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from physaug import rotations as R
from physaug.errors import ValidationError
from physaug.humanoid.mapping import ReferenceTrajectory
from physaug.humanoid.mjcf import JOINT_BODIES, NQ, NU, NV, HumanoidModel
from physaug.physics.actuation import CORRECTOR_ACTUATION, ActuationConfig, split_actuation
from physaug.physics.rewards import humanoid_reward
from physaug.physics.sim import RolloutPoolOwner
from physaug.physics.tracking import Checkpoint, FailureCriteria, FallbackTracker, TrackResult

_GROUP = {"abdomen": "torso", "chest": "torso", "head": "head", "upper_arm": "arm", "forearm": "arm",
          "hand": "hand", "thigh": "leg", "shin": "leg", "foot": "foot"}


def _group(body: str) -> str:
    return _GROUP[body.split("_", 1)[1] if body[:2] in ("l_", "r_") else body]


PRUNE_AUTO = (0.3, 0.6)  #: fractions of the horizon pruned at by ``prune_steps="auto"``


@dataclass(frozen=True)
class MPCConfig:
    """Knobs of the tracking MPC. As a dict (:meth:`to_dict`, :meth:`from_dict`: run records, ``--set``) the
    actuation's fields sit beside the planner's, flat."""

    #: rates, feed-forward, servo damping cap, goal ramp, reference kind (:class:`ActuationConfig`)
    actuation: ActuationConfig = CORRECTOR_ACTUATION
    samples: int = 32  #: K rollouts per replanning (sample 0 is the nominal plan)
    horizon: int = 10  #: H control steps
    knots: int = 4  #: spline knots over the horizon (linear interpolation)
    replan_every: int = 1  #: control steps executed from each plan (2: twice as fast, MPJPE +1-2 cm)
    #: rad, noise on the knots (times the group scale): the best of 32 samples carries about half of it into the
    #: executed motion
    sigma: float = 0.06
    sigma_scale: dict = field(default_factory=lambda: {"torso": 1.0, "leg": 1.0, "foot": 1.0, "arm": 0.3,
                                                       "head": 0.2, "hand": 0.1})
    nominal_decay: float = 0.9  #: the shifted plan is scaled by this (offsets relax to the reference)
    root_feedback: float = 0.5  #: swing hips: thighs keep (this fraction of) the reference world orientation
    nthread: int = 2
    # cost weights (per control step; the reward enters as -reward)
    w_reward: float = 1.0
    w_body: float = 30.0  #: mean squared body-position error (m^2), world frame
    w_local: float = 300.0  #: mean squared root-relative body-position error (m^2): the squared MPJPE
    w_up: float = 20.0  #: 1 - cos(pelvis up vs reference up)
    w_height: float = 10.0  #: pelvis height error^2 (m^2)
    w_com: float = 50.0  #: horizontal CoM error^2 (m^2)
    w_ctrl: float = 0.01  #: mean squared offset (rad^2)
    w_terminal: float = 2.0  #: extra weight on the last step of the horizon
    #: successive halving over the horizon: before each of these control steps h (1 .. horizon-1) the surviving
    #: samples are ranked by the cost of their first h steps (as if the horizon ended there: its last step carries
    #: the terminal weight) and only the best ``prune_keep`` of them (the nominal plan always among them) are
    #: simulated further; () rolls every sample over the whole horizon; "auto" (the default): the steps nearest
    #: 0.3 and 0.6 of the horizon ([3, 6] for 10)
    prune_steps: tuple | str = "auto"
    prune_keep: float = 0.5
    start_on_floor: bool = True  #: start state lowered/raised so its lowest foot corner touches z = 0 (|shift| <= 10 cm)
    #: bend each toe of the corrected motion up where its tip would be below the simulated floor (the humanoid has
    #: no toes: ``mapping.floor_toes``; False: the toes keep the source's local rotation, tips may pass the floor)
    toe_floor: bool = True
    # failure
    fall_height: float = 0.35  #: m, pelvis height deviation from the reference that counts as a fall
    fall_angle_deg: float = 60.0  #: pelvis up-vector deviation from the reference's that counts as a fall
    error_limit: float = 0.5  #: m, mean body-position error above which the clip fails
    stop_on_failure: bool = True  #: stop simulating a clip once it has failed
    # recovery: on a failure, go back ``backtrack_s`` and plan that stretch again with fresh noise
    retries: int = 6  #: how many times a clip may back up and replan after a failure (0: never)
    backtrack_s: float = 1.5  #: s of motion discarded before the failed frame on each retry
    retry_samples: int | None = 64  #: K on a retried stretch (None: ``samples``)
    #: knobs changed for one more attempt, from the start of the clip, when a clip still fails after its retries
    #: (``correct_motion``; None or {}: none). The default corrects a clip that fails pruned once more unpruned
    fallback: dict | None = field(default_factory=lambda: {"prune_steps": []})
    #: with a fallback, the first attempt gives up after this many retries (None: after ``retries``); the fallback
    #: attempt has all ``retries``
    fallback_after: int | None = 3

    def __post_init__(self):
        if isinstance(self.prune_steps, (list, np.ndarray)):  # JSON / TOML give lists
            object.__setattr__(self, "prune_steps", tuple(self.prune_steps))

    def criteria(self) -> FailureCriteria:
        """The failure criteria (``fall_height``, ``fall_angle_deg``, ``error_limit``)."""
        return FailureCriteria(fall_height=self.fall_height, fall_angle_deg=self.fall_angle_deg,
                               error_limit=self.error_limit)

    def prune_plan(self) -> tuple:
        """The control steps pruned before: ``prune_steps`` with ``"auto"`` resolved for this horizon."""
        if isinstance(self.prune_steps, str):
            return tuple(sorted({h for h in (int(round(f * self.horizon)) for f in PRUNE_AUTO) if 1 <= h < self.horizon}))
        return self.prune_steps

    def fallback_config(self) -> "MPCConfig | None":
        """The config of the fallback attempt (``fallback`` applied, no further fallback), or None when there is
        none or it would change nothing."""
        if not self.fallback:
            return None
        alt = MPCConfig.from_dict({**self.to_dict(), **self.fallback, "fallback": None})

        def resolved(c):
            return {**c.to_dict(), "prune_steps": c.prune_plan(), "fallback": None}

        if resolved(alt) == resolved(self):
            return None
        return alt

    def to_dict(self) -> dict[str, Any]:
        """The knobs as one flat dict: the actuation's fields, then the planner's."""
        d = {f.name: copy.deepcopy(getattr(self, f.name)) for f in dataclasses.fields(self) if f.name != "actuation"}
        return {**self.actuation.to_dict(), **d}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "MPCConfig":
        """The config a dict describes (:meth:`to_dict`'s flat form, or an ``actuation`` table); unknown knobs and
        values of the wrong type are refused."""
        from physaug.physics.knobs import REMOVED_MPC, drop_removed

        d = drop_removed(d, REMOVED_MPC, "MPCConfig")
        act, d = split_actuation(d, CORRECTOR_ACTUATION, "MPCConfig")
        names = {f.name for f in dataclasses.fields(cls)} - {"actuation"}
        bad = [k for k in d if k not in names]
        if bad:
            raise ValidationError(f"MPCConfig: unknown knobs {bad} (known: {sorted(names | set(act.to_dict()))})")
        from physaug.fields import check_field_types

        check_field_types(cls, d, "MPCConfig")
        return cls(actuation=act, **d)

    def replace(self, **knobs) -> "MPCConfig":
        """This config with ``knobs`` changed, actuation fields included (``cfg.replace(kv_cap=0.0)``)."""
        return MPCConfig.from_dict({**self.to_dict(), **knobs})

    def validate(self) -> None:
        if not isinstance(self.actuation, ActuationConfig):
            raise ValidationError(f"MPCConfig: actuation must be an ActuationConfig, got {self.actuation!r}")
        self.actuation.validate("MPCConfig")
        if self.samples < 1 or self.horizon < 1 or self.knots < 1 or self.replan_every < 1:
            raise ValidationError("MPCConfig: samples, horizon, knots and replan_every must be >= 1")
        if self.replan_every > self.horizon:
            raise ValidationError(f"MPCConfig: replan_every {self.replan_every} exceeds the horizon {self.horizon}")
        if self.sigma < 0:
            raise ValidationError("MPCConfig: sigma must be >= 0")
        if self.w_local < 0:
            raise ValidationError("MPCConfig: w_local must be >= 0")
        if isinstance(self.prune_steps, str) and self.prune_steps != "auto":
            raise ValidationError(f"MPCConfig: prune_steps must be a list of control steps or \"auto\", "
                                  f"got {self.prune_steps!r}")
        ps = self.prune_plan()
        if not isinstance(ps, tuple) or (any(isinstance(h, bool) or not isinstance(h, (int, np.integer)) or not 1 <= h < self.horizon for h in ps)
                or list(ps) != sorted(set(ps))):
            raise ValidationError(f"MPCConfig: prune_steps must be increasing control steps in 1 .. horizon-1 "
                                  f"({self.horizon - 1}), got {ps}")
        if not 0.0 < self.prune_keep <= 1.0:
            raise ValidationError(f"MPCConfig: prune_keep must be in (0, 1], got {self.prune_keep}")
        if self.retries < 0 or self.backtrack_s <= 0:
            raise ValidationError("MPCConfig: retries must be >= 0 and backtrack_s > 0")
        if self.fallback_after is not None and (isinstance(self.fallback_after, bool) or not isinstance(
                self.fallback_after, (int, np.integer)) or self.fallback_after < 0):
            raise ValidationError(f"MPCConfig: fallback_after must be an integer >= 0 or null, got {self.fallback_after!r}")
        if self.fallback is not None:
            if not isinstance(self.fallback, dict):
                raise ValidationError(f"MPCConfig: fallback must be a table of knobs or null, got {self.fallback!r}")
            if "fallback" in self.fallback:
                raise ValidationError("MPCConfig: fallback cannot set fallback")
            fixed = sorted(set(self.fallback) & {"control_hz", "reference_feet"})
            if fixed:
                raise ValidationError(f"MPCConfig: fallback cannot change {fixed}: it tracks the same reference")
            alt = self.fallback_config()  # unknown knobs raise here
            if alt is not None:
                try:
                    alt.validate()
                except ValidationError as e:
                    raise ValidationError(f"MPCConfig: fallback {self.fallback}: {e}") from None
        if self.retry_samples is not None and self.retry_samples < 1:
            raise ValidationError("MPCConfig: retry_samples must be >= 1")
        if not isinstance(self.toe_floor, (bool, np.bool_)):
            raise ValidationError(f"MPCConfig: toe_floor must be true or false, got {self.toe_floor!r}")


def _ctrl_from_offsets(ref_quats: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """``log(q^ exp(a))``: ref joint quats ``[..., 15, 4]``, offsets ``[..., 45]`` -> servo goals ``[..., 45]``."""
    lead = offsets.shape[:-1]
    a = offsets.reshape(lead + (15, 3))
    return R.to_rotvec(R.mul(ref_quats, R.from_rotvec(a))).reshape(lead + (45,))


class MPCTracker(RolloutPoolOwner):
    """Predictive-sampling tracking controller for one humanoid (reuse it across clips)."""

    def __init__(self, humanoid: HumanoidModel, config: MPCConfig | None = None):
        import mujoco
        from mujoco import rollout

        self.cfg = config or MPCConfig()
        self.cfg.validate()
        self._prune_plan = self.cfg.prune_plan()  # "auto" resolved once
        self.humanoid = humanoid
        self.m = humanoid.compile()
        act = self.cfg.actuation
        self.m.opt.timestep = 1.0 / act.sim_hz
        self.nsub = act.nsub
        self.kp = np.array(humanoid.kp, dtype=float)
        self.kd = np.array(humanoid.kd, dtype=float)
        # a rollout that blows up must stay non-finite (its cost inf, the executed step a "nan" failure), not be
        # reset silently to the model's rest pose by MuJoCo
        self.m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        act.cap_damping(self.m, self.kd)
        self._mj = mujoco
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.nstate = mujoco.mj_stateSize(self.m, self._spec)
        self._datas = [mujoco.MjData(self.m) for _ in range(max(1, self.cfg.nthread))]
        self._pool = rollout.Rollout(nthread=max(1, self.cfg.nthread))
        scale = np.array([self.cfg.sigma_scale.get(_group(b), 1.0) for b in JOINT_BODIES])
        self.sigma = np.repeat(scale, 3) * self.cfg.sigma  # [45]
        self._hips = [JOINT_BODIES.index("l_thigh"), JOINT_BODIES.index("r_thigh")]
        H, nk = self.cfg.horizon, self.cfg.knots
        # linear interpolation matrix knots -> control steps [H, nk]
        if nk == 1:
            self.interp = np.ones((H, 1))
        else:
            s = np.linspace(0.0, nk - 1, H) if H > 1 else np.zeros(1)
            W = np.zeros((H, nk))
            for h, x in enumerate(s):
                i = min(int(np.floor(x)), nk - 2)
                f = x - i
                W[h, i], W[h, i + 1] = 1.0 - f, f
            self.interp = W

    # ------------------------------------------------------------------
    def _state(self, qpos, qvel) -> np.ndarray:
        s = np.zeros(self.nstate)
        s[1:1 + NQ] = qpos
        s[1 + NQ:1 + NQ + NV] = qvel
        return s

    def _feedback(self, st, q, fb, h):
        """Balance feedback on the joint targets ``q [K, 15, 4]`` from the states ``st [K, nstate]`` (numpy,
        vectorised over the samples, once per control step): each swing hip turns its thigh by ``root_feedback``
        x (1 - the reference's contact weight of that foot) of the pelvis orientation error. ``fb``: per-step
        reference arrays (``root [H, 4]``, ``contact [H, 2]``)."""
        P = st[:, 4:8]
        E = R.to_rotvec(R.mul(R.conj(P), fb["root"][h][None]))  # [K, 3] pelvis-frame rotvec of P^-1 P^
        w = fb["contact"][h]  # [2] stance weights (left, right)
        q = q.copy()
        for k, hip in enumerate(self._hips):
            a = (1.0 - w[k]) * self.cfg.root_feedback
            if a:
                q[:, hip] = R.mul(R.from_rotvec(a * E), q[:, hip])
        return q

    def substep_goals(self, ctrl: np.ndarray) -> np.ndarray:
        """``[T-1, nsub, 45]`` the servo goal of every physics substep of an executed trajectory whose per-step
        goals are ``ctrl [T-1, 45]`` (``TrackResult.ctrl``), as the tracker simulated them
        (:meth:`ActuationConfig.substep_goals`)."""
        return self.cfg.actuation.substep_goals(ctrl)

    def _rollout(self, state, base_q, ff, fb, S_buf, C_buf=None, prune=None, prev_ctrl=None, Q_buf=None):
        """Roll ``K`` plans out for ``H`` control steps into ``S_buf [K, H, nstate]`` (states at control steps).

        ``base_q [K, H, 15, 4]`` joint targets (reference * exp(offset)), ``ff [H, 45]``,
        ``fb``: reference arrays per step for the feedback (pelvis orientation, contacts, CoM, velocity).
        ``prune(alive, h)``, called before each step in ``cfg.prune_steps``, returns the samples (a subset of
        ``alive``, in order) simulated further. Returns the surviving sample indices and the physics steps
        taken; rows of ``S_buf`` / ``C_buf`` of pruned samples are only valid before their pruning step."""
        K, H = base_q.shape[:2]
        nsub = self.nsub
        st = np.ascontiguousarray(np.broadcast_to(state, (K, self.nstate)))
        alive = np.arange(K)
        ramp = self.cfg.actuation.ctrl_ramp and prev_ctrl is not None
        ctrl = np.empty((K, nsub if ramp else 1, NU))
        if ramp:
            w_sub = (np.arange(1, nsub + 1) / nsub)[None, :, None]
            prev = np.array(np.broadcast_to(prev_ctrl, (K, NU)))
        out = np.empty((K, nsub, self.nstate))
        cuts = set(self._prune_plan) if prune is not None else set()
        steps = 0
        for h in range(H):
            if h in cuts:
                keep = prune(alive, h)
                sel = np.searchsorted(alive, keep)
                st = st[sel]
                if ramp:
                    prev = prev[sel]
                alive = keep
            k = len(alive)
            q = self._feedback(st, base_q[alive, h], fb, h)
            goal = R.to_rotvec(q).reshape(k, NU) + ff[h]
            if ramp:
                ctrl[:k] = prev[:, None] + w_sub * (goal - prev)[:, None]
                prev = goal
            else:
                ctrl[:k, 0] = goal
            if C_buf is not None:
                C_buf[alive, h] = goal
            self._pool.rollout([self.m] * k, self._datas, st, ctrl[:k], nstep=nsub, state=out[:k])
            st = out[:k, -1].copy()
            st[:, 0] = 0.0
            S_buf[alive, h] = st
            if Q_buf is not None:  # the state after every substep, for the written motion
                Q_buf[alive, h] = out[:k, :, 1:1 + NQ]
            steps += k * nsub
        return alive, steps

    def sample_noise(self, rng: np.random.Generator, samples: int | None = None) -> np.ndarray:
        """``[K, knots, 45]`` knot offsets for one replanning (``K = samples``, default the config's):
        Gaussian, ``sigma`` per joint group, sample 0 zero (the nominal plan)."""
        c = self.cfg
        noise = rng.standard_normal((samples or c.samples, c.knots, NU)) * self.sigma
        noise[0] = 0.0
        return noise

    def _plan_cost(self, S, U, t_idx, refs) -> np.ndarray:
        """Total cost ``[n]`` of rollout states ``S [n, h, nstate]`` of plans ``U [n, h, 45]`` over frames ``t_idx [h]``."""
        return self._stage_cost(S[..., 1:1 + NQ], S[..., 1 + NQ:1 + NQ + NV], U, t_idx, refs).sum(axis=1)

    def _stage_cost(self, qpos, qvel, U, t_idx, refs):
        """Cost ``[K, H]`` of states ``qpos [K, H, 67]``; ``t_idx [H]`` reference frames; the last of the ``H``
        steps carries the terminal weight."""
        c = self.cfg
        hm = self.humanoid
        xpos, xmat = hm.fk_mat(qpos)
        com = hm.com(qpos, xpos, xmat)
        rq, rv, rc, rx, rup = (refs[k][t_idx] for k in ("qpos", "qvel", "com", "xpos", "up"))
        r, _ = humanoid_reward(qpos, qvel, com, rq, rv, rc)
        e_body = np.mean(np.sum((xpos - rx) ** 2, axis=-1), axis=-1)
        e_local = 0.0
        if c.w_local:
            e_local = np.mean(np.sum(((xpos - xpos[..., :1, :]) - (rx - rx[..., :1, :])) ** 2, axis=-1), axis=-1)
        up = xmat[..., 0, :, 2]
        e_up = 1.0 - np.sum(up * rup, axis=-1)
        e_h = (qpos[..., 2] - rq[..., 2]) ** 2
        e_com = np.sum((com[..., :2] - rc[..., :2]) ** 2, axis=-1)
        e_u = np.mean(U ** 2, axis=-1)
        cost = (-c.w_reward * r + c.w_body * e_body + c.w_local * e_local + c.w_up * e_up + c.w_height * e_h
                + c.w_com * e_com + c.w_ctrl * e_u)
        cost[..., -1] *= 1.0 + c.w_terminal
        return cost

    #: a state whose joint or root speed exceeds this (rad/s or m/s) has blown up (with MuJoCo's warnings)
    UNSTABLE_SPEED = 1e3

    def track(self, ref: ReferenceTrajectory, seed: int = 0, progress=None, max_steps: int | None = None,
              checkpoint: Checkpoint | None = None) -> TrackResult:
        """:meth:`_track` with MuJoCo's warnings counted instead of printed (``info["mujoco_warnings"]``; the
        sampled rollouts that diverge raise them too). Where the executed motion itself blew up (a non-finite
        state, or a speed above :attr:`UNSTABLE_SPEED`), the failure reads ``unstable: N MuJoCo warnings``.

        ``checkpoint``: the loop's whole state is saved there every ``checkpoint.every_s`` wall seconds (at a
        replanning), and once more at the end when it was saved before; a track given a checkpoint of the same
        reference, settings and seed resumes from it and returns what the uninterrupted track would."""
        from physaug.physics.sim import MujocoWarnings

        if checkpoint is not None:
            cfg = {k: v for k, v in self.cfg.to_dict().items() if k != "nthread"}
            checkpoint = checkpoint.keyed(ref.qpos, ref.qvel, cfg, int(seed), max_steps)
        with MujocoWarnings() as w:
            tr = self._track(ref, seed=seed, progress=progress, max_steps=max_steps, checkpoint=checkpoint,
                             warnings=w)
        tr.info["mujoco_warnings"] = int(w.count)
        blown = (not np.all(np.isfinite(tr.qpos_sim)) or not np.all(np.isfinite(tr.qvel))
                 or float(np.abs(tr.qvel).max(initial=0.0)) > self.UNSTABLE_SPEED)
        if blown:
            tr.success = False
            tr.info["failure"] = f"unstable: {w.count} MuJoCo warnings"
        return tr

    def _track(self, ref: ReferenceTrajectory, seed: int = 0, progress=None, max_steps: int | None = None,
               checkpoint: Checkpoint | None = None, warnings=None) -> TrackResult:
        """Run the controller along ``ref`` (at ``control_hz``) from its first frame.

        ``max_steps``: stop after this many control steps (the rest of ``ref`` is still the horizon's
        target; None: to the end). A stopped run is not a success."""
        c = self.cfg
        act = c.actuation
        if abs(ref.fps - act.control_hz) > 1e-6:
            raise ValidationError(f"MPC: reference at {ref.fps} fps, expected control_hz {act.control_hz}")
        T = ref.n_frames
        if T < 2:
            raise ValidationError("MPC: reference has fewer than 2 frames")
        t0 = time.perf_counter()
        rng = np.random.default_rng(seed)
        hm = self.humanoid
        K, H, nsub = c.samples, c.horizon, self.nsub
        # reference arrays padded by the horizon (the last frame held)
        pad = np.r_[np.arange(T), np.full(H + 1, T - 1)]
        _, rxmat = hm.fk_mat(ref.qpos)
        refs = {"qpos": ref.qpos[pad], "qvel": ref.qvel[pad], "com": ref.com[pad], "xpos": ref.xpos[pad],
                "up": rxmat[pad, 0, :, 2]}
        ref_jq = ref.qpos[pad, 7:].reshape(-1, 15, 4)
        contact = ref.meta.get("contact") if isinstance(ref.meta, dict) or hasattr(ref.meta, "get") else None
        if contact is None and act.ff_support != "off":
            raise ValidationError(f"MPC: ff_support {act.ff_support!r} needs the reference's contact labels "
                                  "(Retargeter.to_reference(feet=\"contact\")); this reference has none")
        contact = np.zeros((T, 2)) if contact is None else np.asarray(contact, dtype=float)
        refs["contact"] = contact[pad]
        fbr = {"root": ref.qpos[pad, 3:7], "contact": contact[pad]}
        ff = act.feedforward_offsets(self.m, ref, self.kp, self.kd, "MPC")[pad]  # the reference's torques
        qpos_out = np.zeros((T, NQ))
        qvel_out = np.zeros((T, NV))
        ctrl_out = np.zeros((max(T - 1, 0), NU))
        qpos_out[0], qvel_out[0] = ref.qpos[0], ref.qvel[0]
        q0 = ref.qpos[0].copy()
        if c.start_on_floor:
            q0[2] -= float(np.clip(hm.foot_corners(q0)[..., 2].min(), -0.1, 0.1))
        qpos_out[0] = q0
        fine = np.zeros(((T - 1) * nsub + 1, NQ))  # the executed physics state after every physics step
        fine[0] = q0
        state = self._state(q0, ref.qvel[0])
        plan = np.zeros((H, NU))
        last_ctrl = None  # the servo goal of the last executed control step (the ramp's start; ctrl_ramp)
        steps = 0
        t = 0
        bufs: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # per sample count: rollout states, executed controls
        cos_fall = np.cos(np.deg2rad(c.fall_angle_deg))
        failed = None
        fell = False
        # recovery: the planner's (state, plan) at every replanning, to back up to after a failure
        saved: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        retries, retry_until = 0, -1
        retry_log: list[dict] = []  # per retry: the failed frame, why, and the frame planned again from
        back = max(1, int(round(c.backtrack_s * act.control_hz)))
        n_best = n_plans = 0  # replannings won by the nominal plan, in all
        t_stop = T - 1 if max_steps is None else min(T - 1, max(1, int(max_steps)))
        keep_from = back + c.replan_every  # a retry backs up to a replanning at most this many steps before its failure
        wall0 = 0.0  # wall seconds of the run a checkpoint resumed
        finished = False  # a checkpoint saved at the end of the loop
        snap = None if checkpoint is None else checkpoint.load()
        if snap is not None:
            a, v = snap
            t, steps, retries, retry_until = int(v["t"]), int(v["steps"]), int(v["retries"]), int(v["retry_until"])
            n_best, n_plans, failed, retry_log = int(v["n_best"]), int(v["n_plans"]), v["failed"], v["retry_log"]
            rng.bit_generator.state = v["rng"]
            state, plan = a["state"].copy(), a["plan"].copy()
            last_ctrl = a["last_ctrl"].copy() if v["has_last_ctrl"] else None
            qpos_out[:t + 1], qvel_out[:t + 1], ctrl_out[:t] = a["qpos"], a["qvel"], a["ctrl"]
            fine[:t * nsub + 1] = a["fine"]
            saved = {int(k): (a["saved_state"][i], a["saved_plan"][i],
                              a["saved_last_ctrl"][i] if a["saved_has_last"][i] else None)
                     for i, k in enumerate(a["saved_t"])}
            wall0, finished = float(v["wall_s"]), bool(v["done"])
            if warnings is not None:
                warnings.count += int(v["warnings"])
            if progress is not None:
                progress(t)

        def save_checkpoint(done: bool = False):
            ks = list(saved)
            checkpoint.save(
                {"state": state, "plan": plan, "last_ctrl": np.zeros(NU) if last_ctrl is None else last_ctrl,
                 "qpos": qpos_out[:t + 1], "qvel": qvel_out[:t + 1], "ctrl": ctrl_out[:t], "fine": fine[:t * nsub + 1],
                 "saved_t": np.array(ks, dtype=np.int64),
                 "saved_state": np.array([saved[k][0] for k in ks]).reshape(len(ks), self.nstate),
                 "saved_plan": np.array([saved[k][1] for k in ks]).reshape(len(ks), H, NU),
                 "saved_last_ctrl": np.array([np.zeros(NU) if saved[k][2] is None else saved[k][2]
                                              for k in ks]).reshape(len(ks), NU),
                 "saved_has_last": np.array([saved[k][2] is not None for k in ks], dtype=bool)},
                {"t": t, "steps": steps, "retries": retries, "retry_until": retry_until, "n_best": n_best,
                 "n_plans": n_plans, "failed": failed, "retry_log": retry_log, "rng": rng.bit_generator.state,
                 "has_last_ctrl": last_ctrl is not None, "done": done, "wall_s": wall0 + time.perf_counter() - t0,
                 "warnings": 0 if warnings is None else int(warnings.count)})

        while t < t_stop and not finished:
            # the replannings the remaining retries can still back up to: each goes back at most keep_from steps
            # from the failure, which is past where the previous one went (frame 0 always stays)
            oldest = t - (c.retries - retries + 1) * keep_from
            while len(saved) > 1 and list(saved)[1] < oldest:
                del saved[list(saved)[1]]
            if checkpoint is not None and checkpoint.due():
                save_checkpoint()
            saved[t] = (state.copy(), plan.copy(), None if last_ctrl is None else last_ctrl.copy())
            n_plans += 1
            K = (c.retry_samples or c.samples) if t < retry_until else c.samples
            if K not in bufs:
                bufs[K] = (np.empty((K, H, self.nstate)), np.empty((K, H, NU)), np.empty((K, H, nsub, NQ)))
            S_buf, C_buf, Q_buf = bufs[K]
            # samples: nominal + perturbed knots
            noise = self.sample_noise(rng, samples=K)
            U = plan[None] + np.einsum("hk,nku->nhu", self.interp, noise)  # [K, H, 45]
            tf = np.arange(t + 1, t + 1 + H)  # reference frames the H steps aim at
            base_q = R.mul(ref_jq[tf][None], R.from_rotvec(U.reshape(K, H, 15, 3)))  # [K, H, 15, 4]
            fbt = {k: v[tf] for k, v in fbr.items()}
            prune = None
            if self._prune_plan:
                def prune(alive, h, S=S_buf, U=U, tf=tf):
                    return self._survivors(alive, self._plan_cost(S[alive, :h], U[alive, :h], tf[:h], refs))
            alive, n_steps = self._rollout(state, base_q, ff[tf], fbt, S_buf, C_buf, prune, last_ctrl, Q_buf)
            steps += n_steps
            S = S_buf
            rows = alive if len(alive) < K else slice(None)  # no copy of the states when nothing was pruned
            cost = np.full(K, np.inf)
            cost[rows] = self._plan_cost(S[rows], U[rows], tf, refs)
            cost = np.where(np.isfinite(cost), cost, np.inf)
            best = int(np.argmin(cost))
            n_best += best == 0
            S_sel, C_sel, U_sel = S[best], C_buf[best], U[best]  # the executed plan: the best sample
            n_exec = min(c.replan_every, t_stop - t)
            fine[t * nsub + 1:(t + n_exec) * nsub + 1] = Q_buf[best, :n_exec].reshape(-1, NQ)
            qpos_out[t + 1:t + 1 + n_exec] = S_sel[:n_exec, 1:1 + NQ]
            qvel_out[t + 1:t + 1 + n_exec] = S_sel[:n_exec, 1 + NQ:1 + NQ + NV]
            ctrl_out[t:t + n_exec] = C_sel[:n_exec]
            last_ctrl = C_sel[n_exec - 1].copy()
            state = S_sel[n_exec - 1].copy()
            state[0] = 0.0
            # warm start: shift the executed plan
            nxt = np.empty_like(plan)
            nxt[:H - n_exec] = U_sel[n_exec:]
            nxt[H - n_exec:] = U_sel[-1]
            plan = c.nominal_decay * nxt
            # failure check on the executed frames
            for k in range(t + 1, t + 1 + n_exec):
                if failed is None:
                    why = self._failed(qpos_out[k], refs, k, cos_fall)
                    if why is not None:
                        failed = k
            t += n_exec
            if progress is not None:
                progress(n_exec)
            if failed is not None and retries < c.retries:
                # back up: the latest replanning at least `back` frames before the failure, fresh noise
                retries += 1
                tb = max(k for k in saved if k <= max(0, failed - back))
                state, plan, last_ctrl = (None if a is None else a.copy() for a in saved[tb])
                saved = {k: v for k, v in saved.items() if k <= tb}
                if progress is not None:
                    progress(tb - t)
                retry_until = failed + 1
                retry_log.append({"failed": int(failed), "why": why, "from": int(tb)})
                t, failed = tb, None
                rng = np.random.default_rng([seed, retries])
                continue
            if failed is not None and c.stop_on_failure:
                break
        if checkpoint is not None and checkpoint.saves and not finished:  # a long track: its end too (a fallback
            save_checkpoint(done=True)  # attempt after it resumes past it)
        Tn = t + 1
        qpos_out, qvel_out = qpos_out[:Tn], qvel_out[:Tn]
        rew, err, fall_mask = self.evaluate(qpos_out, qvel_out, ref)
        fell = bool(fall_mask.any())
        failed, kind = c.criteria().first_failure(err, fall_mask)
        success = failed is None and Tn == T
        return TrackResult(qpos=qpos_out, qvel=qvel_out, reward=rew, body_error=err, fell=fell, failed_frame=failed,
                           success=success, physics_steps=steps, wall_s=wall0 + time.perf_counter() - t0,
                           info={"frames": T, "simulated_frames": Tn, "failure": kind, "retries": retries,
                                 "retry_log": retry_log, "replannings": n_plans, "nominal_best": n_best},
                           ctrl=ctrl_out[:Tn - 1], qpos_sim=fine[:(Tn - 1) * nsub + 1],
                           sim_hz=float(c.actuation.sim_hz))

    def _survivors(self, alive: np.ndarray, j: np.ndarray) -> np.ndarray:
        """The samples (indices, ascending) that stay after a pruning step: the ``ceil(prune_keep * n)`` lowest
        partial costs ``j`` of the ``n`` samples ``alive`` (non-finite costs last, ties by index), the nominal
        plan (sample 0) always among them."""
        j = np.where(np.isfinite(j), j, np.inf)
        j[alive == 0] = -np.inf
        n_keep = max(1, int(np.ceil(self.cfg.prune_keep * len(alive))))
        return np.sort(alive[np.argsort(j, kind="stable")[:n_keep]])

    def _failed(self, qpos, refs, k, cos_fall) -> str | None:
        """Why simulated frame ``k`` fails ("nan", "height", "tilt", "error"), or None."""
        if not np.all(np.isfinite(qpos)):
            return "nan"
        xpos, xmat = self.humanoid.fk_mat(qpos)
        if abs(qpos[2] - refs["qpos"][k, 2]) > self.cfg.fall_height:
            return "height"
        if float(np.dot(xmat[0, :, 2], refs["up"][k])) < cos_fall:
            return "tilt"
        if float(np.mean(np.linalg.norm(xpos - refs["xpos"][k], axis=-1))) > self.cfg.error_limit:
            return "error"
        return None

    def evaluate(self, qpos, qvel, ref: ReferenceTrajectory):
        """Per-frame reward, body-position error (m) and fall mask of a simulated trajectory against ``ref``
        (:meth:`FailureCriteria.evaluate` with the config's criteria)."""
        return self.cfg.criteria().evaluate(self.humanoid, qpos, qvel, ref)


def make_tracker(humanoid: HumanoidModel, cfg: MPCConfig):
    """The sampling corrector for ``cfg``: an :class:`MPCTracker`, or with a fallback (``cfg.fallback_config()``)
    a :class:`FallbackTracker` whose first attempt gives up after ``fallback_after`` retries and whose second
    tracks the clip once more with the fallback knobs."""
    cfg.validate()
    alt = cfg.fallback_config()
    if alt is None:
        return MPCTracker(humanoid, cfg)
    first = cfg if cfg.fallback_after is None else dataclasses.replace(cfg, retries=min(cfg.retries, cfg.fallback_after))
    return FallbackTracker(MPCTracker(humanoid, first), lambda: MPCTracker(humanoid, alt), knobs=cfg.fallback)
