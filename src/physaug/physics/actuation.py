"""The humanoid's actuation, shared by both trackers (the sampling MPC and the PPO environment).

The 45 position servos (three per ball joint) are driven at ``control_hz`` towards goals that the tracker
chooses; the physics runs at ``sim_hz``, ``nsub = sim_hz / control_hz`` steps per control step.
:class:`ActuationConfig` holds everything that decides how a goal becomes a joint torque: the rates, the
feed-forward from inverse dynamics of the reference (``feedforward``, ``ff_clip``, ``ff_support``), the servo
damping cap (``kv_cap``), the goal ramp over a control step (``ctrl_ramp``) and the kind of reference tracked
(``reference_feet``). :data:`CORRECTOR_ACTUATION` and :data:`PPO_ACTUATION` are the two trackers' defaults.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from physaug.errors import ValidationError
from physaug.humanoid.mapping import ReferenceTrajectory
from physaug.humanoid.mjcf import NV

#: Retargeter.to_reference feet modes: "contact" (flat stance feet on the floor) or "source" (the round-trip map)
REFERENCE_FEET = ("contact", "source")


@dataclass(frozen=True)
class ActuationConfig:
    """How the humanoid's servo goals become joint torques (the defaults are the sampling corrector's)."""

    control_hz: float = 30.0  #: control rate (the reference's frame rate)
    sim_hz: float = 240.0  #: physics rate, a multiple of control_hz
    #: add the reference's inverse-dynamics feed-forward (:func:`feedforward_targets`: the ``mj_inverse`` torque /
    #: kp plus the servo velocity lead) to every servo goal
    feedforward: bool = True
    ff_clip: float = 0.5  #: rad, clamp of the feed-forward term per component
    #: cap each servo's kv at ``kv_cap * 2 I / dt`` (:func:`cap_servo_damping`: ``I`` the smallest of its joint's
    #: three diagonal inertias at the rest pose, armature included; ``dt`` the physics step); 0: no cap. Above
    #: ``2 I / dt`` a servo at its torque limit chatters: MuJoCo drops the damping of a clamped actuator from the
    #: implicit step, the light foot overshoots the servo's linear band in one step and the torque flips between
    #: its limits every step. 1 caps the feet, forearms, upper arms and shins
    kv_cap: float = 1.0
    #: first-order hold of the servo goals: over each control step's substeps the goal moves linearly from the
    #: previous step's goal to this step's (the first step holds its goal). False: each goal is held over its whole
    #: step, so the servos' goals jump every control step
    ctrl_ramp: bool = True
    #: with feedforward, the inverse dynamics' root residual (the floor's support) put on the feet the reference
    #: has in contact, so that the stance leg's torques carry the body: "full" all of it, "feasible" the part a
    #: floor can apply to each foot (no pull, friction cone, centre of pressure inside the sole), "off" none (the
    #: legs' torques hold only themselves); "full" and "feasible" need reference_feet "contact"
    ff_support: str = "off"
    #: the references tracked (Retargeter.to_reference's feet mode): "contact" or "source"
    reference_feet: str = "contact"

    @property
    def nsub(self) -> int:
        """Physics steps per control step."""
        return int(round(self.sim_hz / self.control_hz))

    def validate(self, where: str = "ActuationConfig") -> None:
        """One ValidationError, starting with ``where``, for the first bad value."""
        nsub = self.sim_hz / self.control_hz if self.control_hz > 0 else float("nan")
        if not (np.isfinite(nsub) and abs(nsub - round(nsub)) <= 1e-9 and nsub >= 1):
            raise ValidationError(f"{where}: sim_hz {self.sim_hz} must be a multiple of control_hz {self.control_hz}")
        if not (np.isfinite(self.kv_cap) and self.kv_cap >= 0):
            raise ValidationError(f"{where}: kv_cap must be >= 0, got {self.kv_cap}")
        if not (np.isfinite(self.ff_clip) and self.ff_clip >= 0):
            raise ValidationError(f"{where}: ff_clip must be >= 0, got {self.ff_clip}")
        if self.ff_support not in FF_SUPPORT_MODES:
            raise ValidationError(f"{where}: ff_support must be one of {FF_SUPPORT_MODES}, got {self.ff_support!r}")
        if self.reference_feet not in REFERENCE_FEET:
            raise ValidationError(f"{where}: reference_feet must be 'contact' or 'source', got {self.reference_feet!r}")
        for name in ("feedforward", "ctrl_ramp"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValidationError(f"{where}: {name} must be true or false, got {getattr(self, name)!r}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "ActuationConfig",
                  base: "ActuationConfig | None" = None) -> "ActuationConfig":
        """``base`` (default: the class defaults) with the fields ``d`` sets; unknown keys and values of the
        wrong type are refused, naming ``where``."""
        if not isinstance(d, dict):
            raise ValidationError(f"{where}: actuation must be a table, got {d!r}")
        bad = sorted(set(d) - ACTUATION_KEYS)
        if bad:
            raise ValidationError(f"{where}: unknown actuation keys {bad} (known: {sorted(ACTUATION_KEYS)})")
        from physaug.fields import check_field_types

        check_field_types(cls, d, where)
        out = dataclasses.replace(base or cls(), **d)
        out.validate(where)
        return out

    def substep_goals(self, ctrl: np.ndarray) -> np.ndarray:
        """``[T-1, nsub, 45]`` the servo goal of every physics substep of an executed trajectory whose per-step
        goals are ``ctrl [T-1, 45]``: each step's goal held, or with ``ctrl_ramp`` moved linearly from the
        previous step's goal (the first step's held)."""
        ctrl = np.asarray(ctrl, dtype=float)
        if not self.ctrl_ramp:
            return np.repeat(ctrl[:, None], self.nsub, axis=1)
        start = np.concatenate([ctrl[:1], ctrl[:-1]])
        w = (np.arange(1, self.nsub + 1) / self.nsub)[None, :, None]
        return start[:, None] + w * (ctrl - start)[:, None]

    def cap_damping(self, model, kd: np.ndarray) -> None:
        """Cap, in place, the servos' kv in ``model`` and ``kd [15]`` at ``kv_cap`` (:func:`cap_servo_damping`)."""
        cap_servo_damping(model, kd, float(self.kv_cap))

    def feedforward_offsets(self, model, ref: ReferenceTrajectory, kp: np.ndarray, kd: np.ndarray,
                            where: str = "actuation") -> np.ndarray:
        """``[T, 45]`` the feed-forward servo-goal offsets of ``ref`` (:func:`feedforward_targets` with this
        config's clip and support; zeros without ``feedforward``). ``kp``, ``kd [15]``: the servos' gains."""
        if not self.feedforward:
            return np.zeros((ref.n_frames, 3 * len(kp)))
        contact = None
        if self.ff_support != "off":
            contact = ref.meta.get("contact") if hasattr(ref.meta, "get") else None
            if contact is None:
                raise ValidationError(f"{where}: ff_support {self.ff_support!r} needs the reference's contact labels "
                                      "(reference_feet \"contact\"); this reference has none")
        return feedforward_targets(model, ref, kp, kd, self.ff_clip, contact=contact, support=self.ff_support)


ACTUATION_KEYS = frozenset(f.name for f in dataclasses.fields(ActuationConfig))

#: the sampling corrector's actuation (MPCConfig's default)
CORRECTOR_ACTUATION = ActuationConfig()
#: the PPO environment's actuation (TrainConfig's default)
PPO_ACTUATION = ActuationConfig(sim_hz=120.0, feedforward=False, kv_cap=0.0, ctrl_ramp=False, reference_feet="source")


def split_actuation(d: dict[str, Any], base: ActuationConfig, where: str) -> tuple[ActuationConfig, dict[str, Any]]:
    """The actuation a config dict describes and the rest of it: its ``actuation`` table and any actuation field
    given at its top level (the flat spelling, ``sim_hz = 480`` or ``--set sim_hz=480``) applied onto ``base``
    (both at once may not set the same field)."""
    d = dict(d)
    table = d.pop("actuation", None) or {}
    if isinstance(table, ActuationConfig):
        table = table.to_dict()
    if not isinstance(table, dict):
        raise ValidationError(f"{where}: actuation must be a table, got {table!r}")
    flat = {k: d.pop(k) for k in list(d) if k in ACTUATION_KEYS}
    both = sorted(set(flat) & set(table))
    if both:
        raise ValidationError(f"{where}: {both} given both flat and in the actuation table")
    return ActuationConfig.from_dict({**table, **flat}, where, base=base), d


#: how the feed-forward treats the root's residual (``ActuationConfig.ff_support``, ``feedforward_targets(support=)``)
FF_SUPPORT_MODES = ("off", "full", "feasible")

#: m, the lever that weighs a contact moment against a contact force where two feet share the support
#: (:func:`support_wrenches`)
SUPPORT_LEVER = 0.1


def support_wrenches(jacs: list[np.ndarray], weights, residual: np.ndarray) -> list[np.ndarray]:
    """World wrenches ``[6]`` (force, moment) on the feet that supply a floating body's root residual.

    ``jacs``: per foot its ``[6, nv]`` body Jacobian (``mj_jacBody``: translation of its origin, then rotation);
    ``weights``: per foot its share of the support (the reference's contact weight; a foot at 0 carries nothing);
    ``residual [6]``: the root's generalized force that inverse dynamics found no actuator for (free joint: world
    force, then the moment in the root's frame). Returns the wrenches ``W_i`` with ``sum_i J_i[:, :6]^T W_i =
    residual`` of least weighted norm (each foot's squared force plus squared moment over ``SUPPORT_LEVER^2``,
    divided by its weight): one foot in contact carries it all, two share it by their weights."""
    w = np.asarray(weights, dtype=float)
    on = [i for i in range(len(jacs)) if w[i] > 0.0]
    out = [np.zeros(6) for _ in jacs]
    if not on:
        return out
    B = np.hstack([jacs[i][:, :6].T for i in on])  # [6, 6n]: foot wrenches -> the root's generalized force
    D = np.concatenate([w[i] * np.r_[np.ones(3), np.full(3, SUPPORT_LEVER ** 2)] for i in on])
    lam = np.linalg.solve((B * D) @ B.T, residual)
    W = D * (B.T @ lam)
    for k, i in enumerate(on):
        out[i] = W[6 * k:6 * k + 6]
    return out


def feedforward_targets(mjmodel, ref: ReferenceTrajectory, kp: np.ndarray, kd: np.ndarray,
                        clip: float = 0.5, lead: float | np.ndarray = 1.0, contact: np.ndarray | None = None,
                        support: str = "off", feet=("l_foot", "r_foot")) -> np.ndarray:
    """``[T, 45]`` servo-goal offsets that make the PD servos produce the reference's joint torques.

    ``tau = mj_inverse(q^, w^, dw^/dt)`` (joint dofs; ``qacc`` by central differences
    of the reference velocities), offset ``= (tau + kv w^) / kp`` clamped to ``+-clip``; ``kp`` and ``kd``
    are per joint ``[15]`` or per frame and joint ``[T, 15]`` (gains that change with the contact phase).
    The 6 root components of ``tau`` are the residual the actuators cannot supply: the floor's support, since the
    reference's feet rest on the floor without pressing into it. ``support`` "off": they are ignored, so the
    joints' torques hold the legs but not the body on them. "full": the residual is put on the feet the contact
    labels ``contact [T, 2]`` (the reference's contact weights of ``feet``) have in contact
    (:func:`support_wrenches`), and the joints get the torques that carry it, ``tau_joints - sum_i (J_i^T
    W_i)_joints``; frames with no foot in contact keep the plain torques. "feasible": the same, each foot's wrench
    first cut to what the floor can apply to it (:func:`feasible_wrench`: no pull, friction cone, centre of
    pressure inside the sole)."""
    import mujoco

    T = ref.n_frames
    qacc = np.zeros((T, NV))
    if T >= 3:
        qacc[1:-1] = (ref.qvel[2:] - ref.qvel[:-2]) * (ref.fps / 2.0)
        qacc[0], qacc[-1] = qacc[1], qacc[-2]
    d = mujoco.MjData(mjmodel)
    tau = np.zeros((T, NV))
    if support not in FF_SUPPORT_MODES:
        raise ValidationError(f"feedforward_targets: support must be one of {FF_SUPPORT_MODES}, got {support!r}")
    feasible = support == "feasible"
    if support == "off":
        contact = None
    elif contact is None:
        raise ValidationError(f"feedforward_targets: support {support!r} needs the reference's contact labels")
    else:
        contact = np.asarray(contact, dtype=float)
        if contact.shape != (T, len(feet)):
            raise ValidationError(f"feedforward_targets: contact shape {contact.shape}, expected {(T, len(feet))}")
        bodies = [mujoco.mj_name2id(mjmodel, mujoco.mjtObj.mjOBJ_BODY, f) for f in feet]
        jacs = [np.zeros((6, NV)) for _ in feet]
        if feasible:
            soles = [foot_sole(mjmodel, f) for f in feet]
            mus = [float(mjmodel.geom_friction[mujoco.mj_name2id(mjmodel, mujoco.mjtObj.mjOBJ_GEOM, f), 0]) for f in feet]
    for t in range(T):
        d.qpos[:] = ref.qpos[t]
        d.qvel[:] = ref.qvel[t]
        d.qacc[:] = qacc[t]
        mujoco.mj_inverse(mjmodel, d)
        tau[t] = d.qfrc_inverse
        if contact is not None and np.any(contact[t] > 0.0):
            for b, J in zip(bodies, jacs):
                mujoco.mj_jacBody(mjmodel, d, J[:3], J[3:], b)
            for i, (J, Wf) in enumerate(zip(jacs, support_wrenches(jacs, contact[t], tau[t, :6]))):
                if feasible and contact[t, i] > 0.0:
                    Wf = feasible_wrench(Wf, d.xmat[bodies[i]].reshape(3, 3), soles[i], mus[i])
                tau[t] -= J.T @ Wf
    kp3 = np.repeat(kp, 3, axis=-1)
    kd3 = np.repeat(kd, 3, axis=-1)
    lead3 = np.repeat(np.broadcast_to(np.asarray(lead, dtype=float), kp.shape[-1:]), 3)
    off = (tau[:, 6:] + lead3 * kd3 * ref.qvel[:, 6:]) / kp3
    return np.clip(off, -clip, clip)


def cap_servo_damping(model, kd: np.ndarray, cap: float) -> None:
    """Cap, in place, the kv of every ball joint's three servos at ``cap * 2 I / dt`` (:func:`capped_damping`), in
    ``model`` and in the gain array ``kd [15]``.

    Why: a position servo's force is ``kp (u - q) - kv qdot``, clamped to ``forcerange``; MuJoCo's implicit step
    keeps ``-kv`` in the mass matrix only while the force is unclamped. At the limit the step is explicit, and the
    velocity jumps ``F dt / I``; if that exceeds the servo's linear band in velocity, ``2 F / kv``, the next
    step is clamped at the other limit, and so on: the torque flips between its limits every step. The band holds
    the jump while ``kv <= 2 I / dt``."""
    new = capped_damping(model, kd, cap)
    capped = new < kd
    factor = np.ones(len(kd))
    factor[capped] = new[capped] / kd[capped]
    model.actuator_biasprm[:, 2] *= np.repeat(factor, 3)
    kd[:] = new


def capped_damping(model, kd: np.ndarray, cap: float) -> np.ndarray:
    """``[15]`` the gains ``kd``, each at most ``cap * 2 I / dt`` (``I``: the smallest of the joint's diagonal
    inertias ``dof_M0``, armature included; ``dt``: ``model.opt.timestep``); ``cap`` 0: unchanged. A new array;
    ``model`` is not touched."""
    kd = np.array(kd, dtype=float)
    if cap <= 0:
        return kd
    n = len(kd)
    lim = cap * 2.0 * model.dof_M0[6:6 + 3 * n].reshape(n, 3).min(axis=1) / float(model.opt.timestep)
    return np.minimum(kd, lim)


def _chord(poly: np.ndarray, axis: int) -> tuple[float, float]:
    """The extent along the other axis of the convex polygon ``poly [n, 2]`` (vertices in order) on its line
    through the origin where coordinate ``axis`` is 0 (None, None where the line misses it)."""
    other, hits = 1 - axis, []
    for p, q in zip(poly, np.roll(poly, -1, axis=0)):
        if (p[axis] <= 0.0 <= q[axis] or q[axis] <= 0.0 <= p[axis]) and p[axis] != q[axis]:
            hits.append(p[other] + (0.0 - p[axis]) * (q[other] - p[other]) / (q[axis] - p[axis]))
    return (min(hits), max(hits)) if hits else (None, None)


def foot_sole(model, name: str) -> tuple[float, float, float, float, float]:
    """The sole of foot box geom ``name`` in its body's frame: ``(x0, x1, y0, y1, z)``, the ends of its chords
    through the body's origin (the ankle) along x and along y (the box's outline seen from above) and the height of
    its lowest corner."""
    import mujoco
    from scipy.spatial import ConvexHull

    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
    if g < 0 or model.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX:
        raise ValidationError(f"foot_sole: the model has no foot box {name!r}")
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[g])
    signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], dtype=float)
    corners = model.geom_pos[g] + (signs * model.geom_size[g]) @ rot.reshape(3, 3).T  # [8, 3] foot frame
    xy = corners[:, :2]
    sole = xy[ConvexHull(xy).vertices]
    (y0, y1), (x0, x1) = _chord(sole, 0), _chord(sole, 1)
    if None in (y0, x0) or not (y0 < 0 < y1 and x0 < 0 < x1):
        raise ValidationError(f"foot_sole: the ankle of {name!r} is not above its foot box")
    return float(x0), float(x1), float(y0), float(y1), float(corners[:, 2].min())


def feasible_wrench(W: np.ndarray, R: np.ndarray, sole, mu: float) -> np.ndarray:
    """The part of a world wrench ``W [6]`` (force, moment about the foot body's origin) that a floor can apply to a
    flat foot: the normal force not negative, the horizontal force inside the friction cone (``mu``), the centre
    of pressure inside the sole (``sole`` from :func:`foot_sole`; ``R [3, 3]`` the foot body's orientation, its z
    taken as the floor's normal) and the moment about the foot's z axis through the ankle kept (the ankle's yaw
    torque). Nothing where the floor would have to pull."""
    x0, x1, y0, y1, zs = sole
    F, M = R.T @ W[:3], R.T @ W[3:]  # foot frame
    if F[2] <= 0.0:
        return np.zeros(6)
    # the centre of pressure r = (rx, ry, zs) of the force F with the moment M about the origin (M = r x F + a yaw
    # moment), moved into the sole; then the horizontal force cut to the cone, at that centre of pressure
    ry = float(np.clip((M[0] + zs * F[1]) / F[2], y0, y1))
    rx = float(np.clip((zs * F[0] - M[1]) / F[2], x0, x1))
    h = float(np.hypot(F[0], F[1]))
    if h > mu * F[2]:
        F[:2] *= mu * F[2] / h
    Mf = np.cross(np.array([rx, ry, zs]), F)
    Mf[2] = M[2]
    return np.r_[R @ F, R @ Mf]


