"""The root assist of the imitation environment: MotionAug's PD-residual root wrench, its size, its reward term and
its schedule over training.

An assist is a non-physical wrench on the humanoid's free root joint (``qfrc_applied[:6]``), chosen once per control
step and held over its physics substeps. Its modes (``EnvSettings.residual``):

* ``"none"``: no assist;
* ``"learned"``: 6 more action components, the generalised force ``residual_scale * a`` (N on the root's world
  translation, Nm about the root's local axes);
* ``"pd"``: the PD wrench of :class:`RootPD` pulling the root to the reference's root, always on at weight 1
  (MotionAug's ``rootPD_weight_1``);
* ``"pd_scaled"``: one more action component ``a``; the PD wrench times ``coef_max * (1 + tanh(a)) / 2``, a
  coefficient in [0, ``coef_max``] (MotionAug's ``rootPD``, whose coefficient is bounded to [0, 1]);
* ``"pd_refine"``: the PD wrench plus the learned one (6 more components; MotionAug's ``rootPD_refine``).

Every mode's wrench is multiplied by the assist scale (:meth:`AssistSchedule.scale`, ``set_assist_scale``): at scale 0
the physics is exactly that of ``"none"`` for the same joint actions.

**Gains** (MotionAug, ``CtPDResController.cpp``, DeepMimic's humanoid of ``data/bvh/character.txt``: 45 kg, its body
masses summed): force ``F = 200 (p^ - p) + 100 (v^ - v)``, torque ``tau = 100 rotvec(R^ R^-1) + 10 (w^ - w)``, all in
the world frame, from the root's position ``p``, linear velocity ``v``, orientation ``R`` and angular velocity ``w``
and the reference's (``^``). On a humanoid of mass ``m`` and standing pelvis height ``h`` the force gains are
multiplied by ``m / 45 kg`` (the same accelerations per metre and per m/s of error) and the torque gains by
``m h^2 / (45 kg * (0.87 m)^2)`` (rotational inertia scales as mass times length squared; 0.87 m is the standing hip
height of that humanoid, its hip, knee and ankle offsets plus the foot box, an estimate from the file's numbers). The
force acts at the root body's centre of mass (as Bullet's central force on DeepMimic's root link), the torque on the
root body; :meth:`RootPD.qfrc` turns the pair into the free joint's generalised force (world force on the translation,
``R^T (tau + r x F)`` on the rotation, which MuJoCo expresses in the body's frame; ``r`` the centre of mass offset).

**Reference frame**: the wrench of the step from frame ``t`` to ``t + 1`` is computed from the simulated state at its
start and the reference at frame ``t`` (as MotionAug's controller reads its kinematic character when it applies an
action), so a humanoid on its reference gets none.

**Size**: ``|F| / (m g)`` (body weights) and ``|tau| / (m g h)`` of the applied generalised force (:meth:`RootPD.sizes`;
the torque about the root joint).

**Reward term** ``r_res = exp(-0.01 |(F m_dm / m, tau m_dm h_dm^2 / (m h^2))|)`` (MotionAug's ``exp(-0.01 |f|)`` on the
6-vector of force and torque, in the units of its humanoid), at weight ``w`` beside the imitation reward:
``r = (1 - w) r_imitation + w r_res`` (MotionAug: 0.9 and 0.1).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from physaug import rotations as R
from physaug.errors import ValidationError

RESIDUAL_MODES = ("none", "learned", "pd", "pd_scaled", "pd_refine")
PD_MODES = ("pd", "pd_scaled", "pd_refine")
#: the extra action components of each mode
EXTRA_DIMS = {"none": 0, "learned": 6, "pd": 0, "pd_scaled": 1, "pd_refine": 6}
#: MotionAug's gains on DeepMimic's humanoid: force (N/m, N s/m), torque (Nm/rad, Nm s/rad)
DM_KP_FORCE, DM_KD_FORCE, DM_KP_TORQUE, DM_KD_TORQUE = 200.0, 100.0, 100.0, 10.0
DM_REWARD_K = 0.01  #: MotionAug's r_res = exp(-0.01 |f|)
DM_MASS = 45.0  #: kg, DeepMimic's humanoid as MotionAug builds it (the body masses of data/bvh/character.txt)
DM_PELVIS_HEIGHT = 0.87  #: m, its standing hip height (estimated from the same file's offsets)
DEFAULT_REWARD_WEIGHT = 0.1  #: the reward term's weight in the PD modes (MotionAug)
#: Hz, the lowest physics rate the PD modes are trained at: the PD torque's damping, held over a 30-Hz control step,
#: is far above what the pelvis alone can take (kd T / I about 12), and at 120 Hz the simulation blows up
#: (``benchmarks/assist_stability.py``: 25 MuJoCo resets in 3,200 steps against 2 without the assist; none at 240)
PD_MIN_SIM_HZ = 240.0


def check_mode(mode, where: str) -> str:
    """``mode`` if it is one of :data:`RESIDUAL_MODES`, else one ValidationError naming ``where``."""
    if mode not in RESIDUAL_MODES:
        raise ValidationError(f"{where}: residual must be one of {RESIDUAL_MODES}, got {mode!r}")
    return mode


def check_pd_rate(mode: str, sim_hz: float, where: str) -> None:
    """One ValidationError naming ``where`` if a PD mode is asked for below :data:`PD_MIN_SIM_HZ`."""
    if mode in PD_MODES and sim_hz < PD_MIN_SIM_HZ:
        raise ValidationError(f"{where}: residual {mode!r} needs sim_hz >= {PD_MIN_SIM_HZ:g} (got {sim_hz:g}: the PD "
                              f"wrench makes the simulation unstable): use a 240-Hz config, e.g. the shipped "
                              f"hdm05_kick_240hz, or set sim_hz = 240 in yours")


def reward_weight(mode: str, weight: float | None) -> float:
    """The reward term's weight: ``weight``, or by default :data:`DEFAULT_REWARD_WEIGHT` in the PD modes and 0
    otherwise."""
    if weight is None:
        return DEFAULT_REWARD_WEIGHT if mode in PD_MODES else 0.0
    return float(weight)


def map_residual_force(d: dict, where: str) -> dict:
    """``d`` with a ``residual_force`` switch (the older name of the learned assist) as the ``residual`` mode it
    means: true is ``"learned"``, false ``"none"``; with both given they must agree."""
    if "residual_force" not in d:
        return d
    d = dict(d)
    v = d.pop("residual_force")
    if not isinstance(v, (bool, np.bool_)):
        raise ValidationError(f"{where}: residual_force must be bool, got {v!r} ({type(v).__name__})")
    mode = "learned" if v else "none"
    if "residual" in d and d["residual"] != mode:
        raise ValidationError(f"{where}: residual_force = {bool(v)} and residual = {d['residual']!r} disagree "
                              f"(residual_force = true is residual = 'learned'; give residual alone)")
    d["residual"] = mode
    return d


def pelvis_height(model) -> float:
    """m, the root's height in the humanoid's neutral standing pose (``HumanoidModel.standing_qpos``)."""
    return float(model.standing_qpos()[2])


@dataclass(frozen=True)
class RootPD:
    """MotionAug's root PD wrench, its gains scaled to one humanoid (see the module doc)."""

    kp_force: float  #: N/m
    kd_force: float  #: N s/m
    kp_torque: float  #: Nm/rad
    kd_torque: float  #: Nm s/rad
    mass: float  #: kg, the humanoid's
    pelvis_height: float  #: m, its standing root height
    gravity: float  #: m/s^2
    root_ipos: tuple  #: the root body's centre of mass in its frame (m)

    @classmethod
    def for_humanoid(cls, model, gravity: float = 9.81) -> "RootPD":
        """The gains for ``model`` (a :class:`~physaug.humanoid.mjcf.HumanoidModel`)."""
        m = float(np.sum(model.body_mass))
        h = pelvis_height(model)
        sf = m / DM_MASS
        st = m * h * h / (DM_MASS * DM_PELVIS_HEIGHT ** 2)
        return cls(kp_force=DM_KP_FORCE * sf, kd_force=DM_KD_FORCE * sf, kp_torque=DM_KP_TORQUE * st,
                   kd_torque=DM_KD_TORQUE * st, mass=m, pelvis_height=h, gravity=float(gravity),
                   root_ipos=tuple(float(x) for x in model.body_ipos[0]))

    def wrench(self, qpos: np.ndarray, qvel: np.ndarray, ref_qpos: np.ndarray, ref_qvel: np.ndarray):
        """World force ``[n, 3]`` and torque ``[n, 3]`` pulling the root of ``qpos [n, 67]``, ``qvel [n, 51]`` to the
        reference's ``ref_qpos``, ``ref_qvel`` (MuJoCo's free joint: world position and linear velocity, the
        orientation quaternion and the angular velocity in the body's frame)."""
        q, rq = qpos[..., 3:7], ref_qpos[..., 3:7]
        force = self.kp_force * (ref_qpos[..., 0:3] - qpos[..., 0:3]) + self.kd_force * (ref_qvel[..., 0:3]
                                                                                        - qvel[..., 0:3])
        ang = R.to_rotvec(R.mul(rq, R.conj(q)))  # the world rotation taking the root onto the reference's
        w, rw = R.apply(q, qvel[..., 3:6]), R.apply(rq, ref_qvel[..., 3:6])
        torque = self.kp_torque * ang + self.kd_torque * (rw - w)
        return force, torque

    def qfrc(self, qpos: np.ndarray, force: np.ndarray, torque: np.ndarray) -> np.ndarray:
        """``[n, 6]`` the free joint's generalised force of a world ``force`` at the root body's centre of mass and
        a world ``torque`` on it (``mj_applyFT`` at that point, on the root's dofs)."""
        q = qpos[..., 3:7]
        r = R.apply(q, np.asarray(self.root_ipos))
        return np.concatenate([force, R.apply(R.conj(q), torque + np.cross(r, force))], axis=-1)

    def sizes(self, qfrc: np.ndarray) -> np.ndarray:
        """``[n, 2]`` the size of generalised root forces ``qfrc [n, 6]``: ``|F| / (m g)`` and ``|tau| / (m g h)``."""
        mg = self.mass * self.gravity
        return np.stack([np.linalg.norm(qfrc[..., 0:3], axis=-1) / mg,
                         np.linalg.norm(qfrc[..., 3:6], axis=-1) / (mg * self.pelvis_height)], axis=-1)

    def reward(self, qfrc: np.ndarray) -> np.ndarray:
        """``[n]`` the reward term ``r_res`` of generalised root forces ``qfrc [n, 6]`` (see the module doc)."""
        sf = DM_MASS / self.mass
        st = DM_MASS * DM_PELVIS_HEIGHT ** 2 / (self.mass * self.pelvis_height ** 2)
        f = np.concatenate([qfrc[..., 0:3] * sf, qfrc[..., 3:6] * st], axis=-1)
        return np.exp(-DM_REWARD_K * np.linalg.norm(f, axis=-1))


def scaled_coefficient(a: np.ndarray, coef_max: float) -> np.ndarray:
    """``pd_scaled``'s coefficient ``coef_max * (1 + tanh(a)) / 2`` in [0, ``coef_max``] of its action ``a``."""
    return coef_max * 0.5 * (1.0 + np.tanh(a))


@dataclass(frozen=True)
class AssistSchedule:
    """The assist scale over training: ``start`` at the first step, ``end`` at the last, linear in between (the
    fraction of the total env steps done).

    Written (``TrainConfig.assist_schedule``) as ``"constant"`` (1 throughout), ``"constant:<s>"`` or
    ``"linear:<start>:<end>"``."""

    start: float = 1.0
    end: float = 1.0

    @classmethod
    def parse(cls, text: str, where: str = "assist_schedule") -> "AssistSchedule":
        if not isinstance(text, str):
            raise ValidationError(f"{where}: expected a string such as 'constant' or 'linear:1:0', got {text!r}")
        parts = text.strip().split(":")
        kind, args = parts[0], parts[1:]
        try:
            vals = [float(a) for a in args]
        except ValueError:
            vals = None
        ok = vals is not None and ((kind == "constant" and len(vals) <= 1) or (kind == "linear" and len(vals) == 2))
        if ok and not all(math.isfinite(v) and v >= 0 for v in vals):
            ok = False
        if not ok:
            raise ValidationError(f"{where}: {text!r} is not 'constant', 'constant:<s>' or 'linear:<start>:<end>' "
                                  f"(scales: finite numbers >= 0)")
        if kind == "constant":
            s = vals[0] if vals else 1.0
            return cls(s, s)
        return cls(vals[0], vals[1])

    def scale(self, frac: float) -> float:
        """The scale at ``frac`` of training (clipped to [0, 1])."""
        f = min(max(float(frac), 0.0), 1.0)
        return float(self.start + (self.end - self.start) * f)


class AssistMeter:
    """The mean assist size over the steps of a rollout (for a training log row): :meth:`add` after each step,
    :meth:`row` for the means and a reset."""

    def __init__(self):
        self._sum = np.zeros(2)
        self._n = 0

    def add(self, last_assist: np.ndarray) -> None:
        """``last_assist [n, 2]``: the environment's sizes of its last step (``env.last_assist``)."""
        self._sum += np.asarray(last_assist, dtype=float).mean(axis=0)
        self._n += 1

    def row(self) -> dict:
        m = self._sum / max(self._n, 1)
        self._sum[:] = 0.0
        self._n = 0
        return {"assist_force_bw": float(m[0]), "assist_torque_bwh": float(m[1])}


#: the per-clip assist figures of a correction's manifest row (:func:`assist_stats`)
ASSIST_KEYS = ("residual_force_bw_mean", "residual_force_bw_max", "residual_torque_bwh_mean", "residual_torque_bwh_max")


def assist_stats(sizes: np.ndarray | None) -> dict:
    """Per clip: the mean and max of the assist's ``|F| / (m g)`` and ``|tau| / (m g h)`` over its steps
    (``sizes [T, 2]``; None or empty: 0, a corrector without residual forces)."""
    s = np.zeros((0, 2)) if sizes is None else np.asarray(sizes, dtype=float).reshape(-1, 2)
    if len(s) == 0:
        return {"residual_force_bw_mean": 0.0, "residual_force_bw_max": 0.0, "residual_torque_bwh_mean": 0.0,
                "residual_torque_bwh_max": 0.0}
    return {"residual_force_bw_mean": float(s[:, 0].mean()), "residual_force_bw_max": float(s[:, 0].max()),
            "residual_torque_bwh_mean": float(s[:, 1].mean()), "residual_torque_bwh_max": float(s[:, 1].max())}
