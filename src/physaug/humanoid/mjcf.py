"""The MuJoCo humanoid: 16 bodies, 15 ball joints + a free root (nv = 51), built from a skeleton.

:func:`build_humanoid` turns rest keypoints (from a :class:`~physaug.types.Skeleton`
through :mod:`physaug.humanoid.keypoints`, or the de Leva default body) into a
:class:`HumanoidModel`: the MJCF text plus everything the retargeting and the
environment need (body tree, CoM offsets, masses, foot boxes, PD gains) so that
kinematics can be computed in batched numpy without MuJoCo.

Frames: keypoints are in physaug's frame (Y up, +Z forward, +X left); the MJCF
is Z up with the character facing +X and its left on +Y: ``p_mj = M p``, with
the cyclic permutation ``M`` below (a proper rotation). Every body frame is
world-aligned in the rest pose (``qpos0``), which is the skeleton's own rest
pose, scaled.

PD control: each ball joint carries three MuJoCo ``<position>`` actuators with
``gear`` (1,0,0), (0,1,0), (0,0,1). On a ball joint MuJoCo's actuator length is
``gear . log(q)`` (the joint's rotation vector), and the moment acts about the
gear axis in the joint frame, so the servo is
``tau = kp (target_rotvec - rotvec(q)) - kv omega`` computed in C at every
physics step, with ``kv`` integrated implicitly (``implicitfast``) and the
torque clamped by ``forcerange``. See docs/humanoid.md for why.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from physaug import rotations as R
from physaug.errors import ValidationError
from physaug.humanoid.anthropometry import BODY_SEGMENT, DE_LEVA_MALE, DE_LEVA_STATURE, default_keypoints, mass_fractions
from physaug.humanoid.keypoints import detect_convention, skeleton_keypoints

#: physaug (Y up) -> MuJoCo (Z up) rotation: (x, y, z) -> (z, x, y)
M_TO_MJ = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
Q_TO_MJ = R.from_matrix(M_TO_MJ)

#: (body, parent, keypoint at the body's joint, distal keypoint or None)
BODIES: tuple[tuple[str, str | None, str, str | None], ...] = (
    ("pelvis", None, "pelvis", None),
    ("abdomen", "pelvis", "abdomen", "chest"),
    ("chest", "abdomen", "chest", "neck"),
    ("head", "chest", "neck", "head_top"),
    ("l_upper_arm", "chest", "shoulder_l", "elbow_l"),
    ("l_forearm", "l_upper_arm", "elbow_l", "wrist_l"),
    ("l_hand", "l_forearm", "wrist_l", "hand_end_l"),
    ("r_upper_arm", "chest", "shoulder_r", "elbow_r"),
    ("r_forearm", "r_upper_arm", "elbow_r", "wrist_r"),
    ("r_hand", "r_forearm", "wrist_r", "hand_end_r"),
    ("l_thigh", "pelvis", "hip_l", "knee_l"),
    ("l_shin", "l_thigh", "knee_l", "ankle_l"),
    ("l_foot", "l_shin", "ankle_l", "toe_l"),
    ("r_thigh", "pelvis", "hip_r", "knee_r"),
    ("r_shin", "r_thigh", "knee_r", "ankle_r"),
    ("r_foot", "r_shin", "ankle_r", "toe_r"),
)
BODY_NAMES = tuple(b[0] for b in BODIES)
BODY_PARENTS = tuple(-1 if b[1] is None else BODY_NAMES.index(b[1]) for b in BODIES)
JOINT_BODIES = BODY_NAMES[1:]  #: the 15 bodies with a ball joint (joint name = body name)
KEYPOINTS = ("pelvis", "abdomen", "chest", "neck", "head_top",
             "hip_l", "knee_l", "ankle_l", "toe_l", "toe_end_l", "hip_r", "knee_r", "ankle_r", "toe_r", "toe_end_r",
             "shoulder_l", "elbow_l", "wrist_l", "hand_end_l", "shoulder_r", "elbow_r", "wrist_r", "hand_end_r")
NQ, NV, NU = 7 + 4 * 15, 6 + 3 * 15, 3 * 15

#: joint class of each ball joint: (kp Nm/rad, torque limit Nm, range deg) for a 70 kg, 1.70 m body.
#: Gains follow DeepMimic's humanoid (Peng et al. 2018); range is the cone angle from the rest pose.
JOINT_CLASS = {
    "abdomen": (1000.0, 300.0, 60.0), "chest": (1000.0, 300.0, 60.0), "head": (200.0, 60.0, 80.0),
    "upper_arm": (400.0, 150.0, 170.0), "forearm": (300.0, 100.0, 170.0), "hand": (60.0, 30.0, 90.0),
    "thigh": (1000.0, 300.0, 150.0), "shin": (1000.0, 300.0, 160.0), "foot": (1000.0, 300.0, 90.0),
}
KD_RATIO = 0.1  #: kv = KD_RATIO * kp (DeepMimic's ratio)
REF_MASS, REF_HEIGHT = 70.0, 1.70

# geometry, as fractions of the body's unit length u = stature / 1.7
_RADIUS = {"thigh": 0.065, "shin": 0.05, "upper_arm": 0.045, "forearm": 0.038, "hand": 0.032}


def _jclass(body: str) -> str:
    return body.split("_", 1)[1] if body[:2] in ("l_", "r_") else body


def to_mj_vec(v: np.ndarray) -> np.ndarray:
    """physaug (Y up) vectors ``[..., 3]`` -> MuJoCo (Z up)."""
    return np.asarray(v, dtype=float) @ M_TO_MJ.T


def from_mj_vec(v: np.ndarray) -> np.ndarray:
    return np.asarray(v, dtype=float) @ M_TO_MJ


def to_mj_quat(q: np.ndarray) -> np.ndarray:
    """Rotations ``[..., 4]`` expressed in physaug axes -> the same rotations in MuJoCo axes."""
    return R.mul(R.mul(Q_TO_MJ, q), R.conj(Q_TO_MJ))


def from_mj_quat(q: np.ndarray) -> np.ndarray:
    return R.mul(R.mul(R.conj(Q_TO_MJ), q), Q_TO_MJ)


@dataclass(frozen=True, eq=False)
class HumanoidModel:
    """A built humanoid: MJCF text plus the numbers batched numpy kinematics needs.

    Arrays are in MuJoCo's frame (Z up) unless named ``*_rest`` (physaug frame).
    """

    xml: str
    keypoints: Mapping[str, np.ndarray]  #: rest keypoints, physaug frame, metres (after scaling)
    scale: float  #: factor applied to the source keypoints
    mass: float  #: kg
    height: float  #: m, standing height (foot sole to top of head, legs vertical)
    body_pos: np.ndarray  #: [16, 3] body origin in its parent's frame (rest)
    body_mass: np.ndarray  #: [16]
    body_ipos: np.ndarray  #: [16, 3] CoM in the body frame
    foot_boxes: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]]  #: body -> (centre, half sizes, quat) in body frame
    kp: np.ndarray  #: [15] per ball joint
    kd: np.ndarray  #: [15]
    torque_limit: np.ndarray  #: [15] Nm per axis
    joint_range: np.ndarray  #: [15] rad, cone angle
    timestep: float
    source: str = "default"  #: skeleton name, or "default" (de Leva)
    convention: str | None = None  #: mapping convention of the source skeleton
    meta: Mapping[str, object] = field(default_factory=dict)

    nq = NQ
    nv = NV
    nu = NU
    body_names = BODY_NAMES
    body_parents = BODY_PARENTS
    joint_names = JOINT_BODIES

    # -- MuJoCo -----------------------------------------------------------
    def compile(self):
        """A fresh ``mujoco.MjModel``."""
        import mujoco

        return mujoco.MjModel.from_xml_string(self.xml)

    def save(self, path: str | Path) -> Path:
        """Write the MJCF (opens in ``python -m mujoco.viewer --mjcf FILE``); atomic."""
        from physaug.io.atomic import atomic_write_text

        p = Path(path)
        atomic_write_text(p, self.xml)
        return p

    # -- batched kinematics (numpy, no MuJoCo) ---------------------------------
    def fk(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Body world positions ``[..., 16, 3]`` and rotations ``[..., 16, 4]`` (MuJoCo frame)."""
        qpos = np.asarray(qpos, dtype=float)
        lead = qpos.shape[:-1]
        xpos = np.empty(lead + (16, 3))
        xquat = np.empty(lead + (16, 4))
        xpos[..., 0, :] = qpos[..., 0:3]
        xquat[..., 0, :] = qpos[..., 3:7]
        for b in range(1, 16):
            p = self.body_parents[b]
            xpos[..., b, :] = xpos[..., p, :] + R.apply(xquat[..., p, :], self.body_pos[b])
            a = 7 + 4 * (b - 1)
            xquat[..., b, :] = R.mul(xquat[..., p, :], qpos[..., a:a + 4])
        return xpos, xquat

    def fk_mat(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Body world positions ``[..., 16, 3]`` and rotation matrices ``[..., 16, 3, 3]`` (fast path)."""
        qpos = np.asarray(qpos, dtype=float)
        lead = qpos.shape[:-1]
        mats = R.to_matrix(qpos[..., 3:].reshape(lead + (16, 4)))
        xmat = np.empty_like(mats)
        xpos = np.empty(lead + (16, 3))
        xmat[..., 0, :, :] = mats[..., 0, :, :]
        xpos[..., 0, :] = qpos[..., 0:3]
        for b in range(1, 16):
            p = self.body_parents[b]
            xpos[..., b, :] = xpos[..., p, :] + xmat[..., p, :, :] @ self.body_pos[b]
            xmat[..., b, :, :] = xmat[..., p, :, :] @ mats[..., b, :, :]
        return xpos, xmat

    def com(self, qpos: np.ndarray, xpos=None, xmat=None) -> np.ndarray:
        """Whole-body centre of mass ``[..., 3]`` (MuJoCo frame); ``xpos, xmat`` from :meth:`fk_mat`."""
        if xpos is None:
            xpos, xmat = self.fk_mat(qpos)
        ci = xpos + np.einsum("...bij,bj->...bi", xmat, self.body_ipos)
        return np.einsum("...bk,b->...k", ci, self.body_mass) / self.body_mass.sum()

    def foot_corners(self, qpos: np.ndarray, xpos=None, xmat=None) -> np.ndarray:
        """``[..., 16, 3]`` world corners of the two foot boxes (8 left, then 8 right)."""
        if xpos is None:
            xpos, xmat = self.fk_mat(qpos)
        out = []
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
        for name in ("l_foot", "r_foot"):
            b = self.body_names.index(name)
            c, h, q = self.foot_boxes[name]
            local = c + R.apply(q, signs * h)  # [8, 3]
            out.append(xpos[..., b:b + 1, :] + np.einsum("...ij,kj->...ki", xmat[..., b, :, :], local))
        return np.concatenate(out, axis=-2)

    def rest_qpos(self) -> np.ndarray:
        """``[nq]`` the rest pose standing on the floor (z = 0)."""
        q = np.zeros(NQ)
        q[3] = 1.0
        for b in range(1, 16):
            q[7 + 4 * (b - 1)] = 1.0
        q[2] -= self.foot_corners(q)[..., 2].min()
        return q

    def standing_qpos(self) -> np.ndarray:
        """``[nq]`` a neutral standing pose: feet flat, legs (nearly) straight, rest upper body.

        The whole-body CoM sits 4 cm (x height/1.7) in front of the ankles, and
        the longer leg bends its knee a little when the legs differ in length."""
        kp = self.keypoints
        la = {s: np.linalg.norm(kp[f"knee_{s}"] - kp[f"hip_{s}"]) for s in "lr"}
        lb = {s: np.linalg.norm(kp[f"ankle_{s}"] - kp[f"knee_{s}"]) for s in "lr"}
        reach = min(la[s] + lb[s] for s in "lr") - 1e-3
        shift = np.zeros(3)  # horizontal shift of the ankles (physaug frame)
        for _ in range(4):
            glob = {b: R.identity() for b in BODY_NAMES}
            for s in ("l", "r"):
                a, b = la[s], lb[s]
                ank = np.array([shift[0], 0.0, shift[2]])
                ank[1] = -np.sqrt(max(reach ** 2 - ank[0] ** 2 - ank[2] ** 2, 1e-6))
                D = np.linalg.norm(ank)
                down = ank / D
                cos_a = np.clip((a * a + D * D - b * b) / (2 * a * D), -1.0, 1.0)
                # bend in the plane of the leg line and the forward axis (knee forward)
                fwd = np.array([0.0, 0.0, 1.0]) - down * down[2]
                fwd /= np.linalg.norm(fwd)
                thigh = cos_a * down + np.sqrt(1.0 - cos_a ** 2) * fwd
                knee = a * thigh
                glob[f"{s}_thigh"] = R.between_vectors(kp[f"knee_{s}"] - kp[f"hip_{s}"], thigh)
                glob[f"{s}_shin"] = R.between_vectors(kp[f"ankle_{s}"] - kp[f"knee_{s}"], ank - knee)
                glob[f"{s}_foot"] = R.identity()
            q = np.zeros(NQ)
            q[3] = 1.0
            for i in range(1, 16):
                name, par = BODY_NAMES[i], BODY_NAMES[BODY_PARENTS[i]]
                local = R.mul(R.conj(glob[par]), glob[name])
                q[7 + 4 * (i - 1): 11 + 4 * (i - 1)] = to_mj_quat(local)
            xpos, xmat = self.fk_mat(q)
            com = self.com(q, xpos, xmat)
            ankles = 0.5 * (xpos[..., BODY_NAMES.index("l_foot"), :] + xpos[..., BODY_NAMES.index("r_foot"), :])
            target = ankles + np.array([0.04 * self.meta.get("unit", 1.0), 0.0, 0.0])  # CoM 4 cm before the ankles
            err = from_mj_vec(com - target)
            shift += np.array([err[0], 0.0, err[2]])
        q[2] -= self.foot_corners(q)[..., 2].min()
        return q


def _segment_lengths(kp: Mapping[str, np.ndarray]) -> dict[str, float]:
    """Body -> length from its joint keypoint to its distal keypoint (m)."""
    out = {}
    for b, par, k, dist in BODIES:
        if dist is not None:
            out[b] = float(np.linalg.norm(kp[dist] - kp[k]))
    return out


def _reference_lengths() -> dict[str, float]:
    """Segment lengths of the default (de Leva) body at 1.70 m: the gain table's reference."""
    kp0 = default_keypoints()
    u0 = (kp0["head_top"][1] - min(kp0["toe_l"][1], kp0["toe_r"][1])) / REF_HEIGHT
    s = REF_HEIGHT / _scaled_standing_height(kp0, _soles(kp0, u0))
    return {b: v * s for b, v in _segment_lengths(kp0).items()}


def _scaled_standing_height(kp: Mapping[str, np.ndarray], sole: Mapping[str, float]) -> float:
    """Foot sole to head top with the legs straightened vertically (physaug Y up)."""
    reach = min(np.linalg.norm(kp[f"knee_{s}"] - kp[f"hip_{s}"]) + np.linalg.norm(kp[f"ankle_{s}"] - kp[f"knee_{s}"])
                for s in "lr")
    return float(kp["head_top"][1] - min(kp[f"hip_{s}"][1] - reach - sole[s] for s in "lr"))


def _fmt(v) -> str:
    return " ".join(f"{float(x):.9g}" for x in np.atleast_1d(v))


@dataclass(frozen=True)
class _BodyShape:
    """The scaled rest keypoints and the sizes derived from them (physaug frame, metres)."""

    kp: Mapping[str, np.ndarray]  #: rest keypoints after scaling
    scale: float  #: factor applied to the source keypoints
    u: float  #: unit length (stature / 1.7 for a body of the default proportions)
    stature: float  #: standing height
    sole: Mapping[str, float]  #: per side "l"/"r": ankle height above the sole


@dataclass(frozen=True)
class _MassProperties:
    """Per body (``[16]``, in BODIES order): mass, CoM relative to the body's joint keypoint (physaug frame),
    principal inertia frame and moments; and the foot boxes ``(centre, half sizes, forward direction)``."""

    body_mass: np.ndarray  #: [16] kg
    ipos_rest: np.ndarray  #: [16, 3] m
    inertia: tuple[tuple[np.ndarray, np.ndarray], ...]  #: per body (quat [4] physaug frame, diag [3])
    foot_boxes_rest: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class _Gains:
    """PD servo gains and limits of the 15 ball joints (``[15]`` each), and the joints' armature."""

    kp: np.ndarray  #: Nm/rad
    kd: np.ndarray  #: Nm s/rad
    torque: np.ndarray  #: Nm per axis
    range: np.ndarray  #: rad, cone angle
    armature: float


def _soles(kp: Mapping[str, np.ndarray], u: float) -> dict[str, float]:
    """Per side, the ankle's height above the sole: 2 cm (x ``u``) below the lower of the toe keypoints."""
    return {s: kp[f"ankle_{s}"][1] - (min(kp[f"toe_{s}"][1], kp[f"toe_end_{s}"][1]) - 0.02 * u) for s in "lr"}


def build_humanoid(skeleton=None, *, height: float | None = REF_HEIGHT, mass: float = REF_MASS,
                   timestep: float = 1.0 / 240.0, friction: float = 1.0,
                   keypoints: Mapping[str, np.ndarray] | None = None) -> HumanoidModel:
    """Build the humanoid.

    Args:
        skeleton: a :class:`~physaug.types.Skeleton` whose proportions the body takes
            (mapped with :func:`physaug.humanoid.keypoints.skeleton_keypoints`);
            ``None`` for the de Leva default body.
        height: standing height in metres (default 1.70, the paper's agent); ``None``
            keeps the skeleton's own size.
        mass: body mass in kg, split over the segments by de Leva's fractions.
        timestep: physics step (s), written into ``<option>``.
        friction: sliding friction of the floor and the feet.
        keypoints: rest keypoints (physaug frame), instead of a skeleton.
    """
    _check_build_args(height, mass, timestep)
    kp0, source, convention = _source_keypoints(skeleton, keypoints)
    shape = _scaled_shape(kp0, height)
    props = _mass_properties(shape, mass)
    gains = _joint_gains(shape, mass)
    body_pos = _body_positions(shape.kp)
    ipos = to_mj_vec(props.ipos_rest)
    foot_boxes = _mj_foot_boxes(props.foot_boxes_rest)
    xml = _mjcf(shape, props, gains, body_pos, ipos, foot_boxes, mass=mass, timestep=timestep, friction=friction,
                source=source)
    return HumanoidModel(
        xml=xml, keypoints={k: v.copy() for k, v in shape.kp.items()}, scale=shape.scale, mass=float(mass),
        height=shape.stature, body_pos=body_pos, body_mass=props.body_mass, body_ipos=ipos, foot_boxes=foot_boxes,
        kp=gains.kp, kd=gains.kd, torque_limit=gains.torque, joint_range=gains.range, timestep=float(timestep),
        source=source, convention=convention, meta={"unit": shape.u},
    )


def _check_build_args(height: float | None, mass: float, timestep: float) -> None:
    if mass <= 0 or not np.isfinite(mass):
        raise ValidationError(f"build_humanoid: mass must be positive, got {mass}")
    if height is not None and not (0.3 < height < 3.0):
        raise ValidationError(f"build_humanoid: height {height} m is outside 0.3..3 m")
    if timestep <= 0 or timestep > 0.02:
        raise ValidationError(f"build_humanoid: timestep {timestep} s is outside (0, 0.02]")


def _source_keypoints(skeleton, keypoints: Mapping[str, np.ndarray] | None
                      ) -> tuple[dict[str, np.ndarray], str, str | None]:
    """``(rest keypoints with the pelvis over the origin, source name, convention name or None)``."""
    convention = None
    source = "default"
    if keypoints is None:
        if skeleton is None:
            kp0 = default_keypoints()
        else:
            convention = detect_convention(skeleton).name
            kp0 = skeleton_keypoints(skeleton)
            source = skeleton.name
    else:
        kp0 = {k: np.asarray(v, dtype=float) for k, v in keypoints.items()}
        missing = [k for k in KEYPOINTS if k not in kp0]
        if missing:
            raise ValidationError(f"build_humanoid: keypoints missing {missing}")
    kp0 = {k: v - kp0["pelvis"] * np.array([1.0, 0.0, 1.0]) for k, v in kp0.items()}
    return kp0, source, convention


def _scaled_shape(kp0: Mapping[str, np.ndarray], height: float | None) -> _BodyShape:
    """The keypoints scaled to standing ``height`` (``None``: as they are)."""
    u0 = (kp0["head_top"][1] - min(kp0["toe_l"][1], kp0["toe_r"][1])) / REF_HEIGHT
    h0 = _scaled_standing_height(kp0, _soles(kp0, u0))
    scale = 1.0 if height is None else float(height) / h0
    kp = {k: v * scale for k, v in kp0.items()}
    u = u0 * scale
    return _BodyShape(kp=kp, scale=scale, u=u, stature=h0 * scale, sole=_soles(kp, u))


def _mass_properties(shape: _BodyShape, mass: float) -> _MassProperties:
    """Masses by de Leva's fractions; per body its CoM, longitudinal axis and length, and the inertia
    ``m (L r)^2`` with de Leva's radii of gyration (sagittal, longitudinal, transverse)."""
    frac = mass_fractions()
    sH = shape.stature / DE_LEVA_STATURE
    body_mass = np.array([mass * frac[b] for b in BODY_NAMES])
    ipos_rest = np.zeros((16, 3))
    inert = []
    foot_boxes_rest = {}
    for i, (b, par, k, dist) in enumerate(BODIES):
        seg = DE_LEVA_MALE[BODY_SEGMENT[b]]
        if b.endswith("_foot"):
            foot_boxes_rest[b], L = _foot_box(shape, b, k)
            centre, _, axis = foot_boxes_rest[b]
            c = centre.copy()
        else:
            c, axis, L = _segment_frame(shape, b, k, dist, seg, sH)
        ipos_rest[i] = c
        qz = R.between_vectors(np.array([0.0, 1.0, 0.0]), axis)  # longitudinal axis = physaug Y in inertia frame
        # inertia frame axes (physaug): x = sagittal-ish, y = longitudinal, z = transverse
        diag = body_mass[i] * (L * np.array([seg.r_sag, seg.r_long, seg.r_trans])) ** 2
        inert.append((qz, diag))
    return _MassProperties(body_mass=body_mass, ipos_rest=ipos_rest, inertia=tuple(inert),
                           foot_boxes_rest=foot_boxes_rest)


def _segment_frame(shape: _BodyShape, b: str, k: str, dist: str | None, seg, sH: float
                   ) -> tuple[np.ndarray, np.ndarray, float]:
    """``(CoM [3] relative to the joint keypoint, longitudinal axis [3], length)`` of a body other than a foot."""
    kp = shape.kp
    o = kp[k]
    if b == "pelvis":
        mid = 0.5 * (kp["hip_l"] + kp["hip_r"])
        return 0.5 * (mid - o), np.array([0.0, 1.0, 0.0]), seg.length * sH
    if b == "abdomen":
        return 0.55 * (kp["chest"] - o), kp["chest"] - o, np.linalg.norm(kp["chest"] - o)
    if b == "chest":
        c = 0.70 * (kp["neck"] - o)
        axis, L = kp["neck"] - o, np.linalg.norm(kp["neck"] - o)
        if L < 1e-3:  # chest joint at the neck base (cgspeed BVH): de Leva's length, mass below the joint
            L = seg.length * sH
            axis, c = np.array([0.0, 1.0, 0.0]), np.array([0.0, -0.35 * L, 0.0])
        return c, axis, L
    if b == "head":
        return (1.0 - seg.com) * (kp["head_top"] - o), kp["head_top"] - o, np.linalg.norm(kp["head_top"] - o)
    v = kp[dist] - o
    if b.endswith("_hand"):
        L = seg.length * sH
        return seg.com * L * v / np.linalg.norm(v), v, L
    return seg.com * v, v, np.linalg.norm(v)


def _foot_box(shape: _BodyShape, b: str, k: str) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], float]:
    """A foot's box ``(centre [3] relative to the ankle, half sizes [3] along (forward, lateral, up), forward
    direction [3])`` and its length heel to toe: from 0.28 of the ankle-to-toe-tip length behind the ankle to
    1.5 cm (x ``u``) beyond the toe tip, from the sole to 1 cm (x ``u``) below the ankle, 9.5 cm (x ``u``) wide."""
    kp, u = shape.kp, shape.u
    s = b[0]
    o = kp[k]
    fwd = (kp[f"toe_end_{s}"] - o) * np.array([1.0, 0.0, 1.0])
    flen = np.linalg.norm(fwd)
    fdir = fwd / flen
    back = -0.28 * flen
    front = flen + 0.015 * u
    bottom = o[1] - shape.sole[s]
    top = o[1] - 0.01 * u
    width = 0.095 * u
    centre_h = fdir * (0.5 * (back + front))
    centre = np.array([centre_h[0], 0.5 * (bottom + top) - o[1], centre_h[2]])
    half = np.array([0.5 * (front - back), 0.5 * width, 0.5 * (top - bottom)])
    return (centre, half, fdir), front - back


def _joint_gains(shape: _BodyShape, mass: float) -> _Gains:
    """DeepMimic's gain table for the 70 kg, 1.70 m default body, scaled per segment by
    (mass / 70 kg) * (limb segment length / the default body's), torso joints by stature."""
    kpg, trq, rng = [], [], []
    ref_len = _reference_lengths()
    seg_len = _segment_lengths(shape.kp)
    for i, (b, par, k, dist) in enumerate(BODIES):
        if i == 0:
            continue
        base_kp, base_t, r = JOINT_CLASS[_jclass(b)]
        # the torso is segmented differently by every skeleton: its joints scale with stature
        size = shape.stature / REF_HEIGHT if b in ("abdomen", "chest", "head") else seg_len[b] / ref_len[b]
        g = (mass / REF_MASS) * size
        kpg.append(base_kp * g)
        trq.append(base_t * g)
        rng.append(np.deg2rad(r))
    gscale = (mass / REF_MASS) * (shape.stature / REF_HEIGHT) ** 2  # armature scales like an inertia
    kpg, trq, rng = np.array(kpg), np.array(trq), np.array(rng)
    return _Gains(kp=kpg, kd=KD_RATIO * kpg, torque=trq, range=rng, armature=0.01 * gscale)


def _body_positions(kp: Mapping[str, np.ndarray]) -> np.ndarray:
    """``[16, 3]`` each body's origin (its joint keypoint) in its parent's frame, MuJoCo frame."""
    body_pos = np.zeros((16, 3))
    for i, (b, par, k, dist) in enumerate(BODIES):
        body_pos[i] = to_mj_vec(kp[k] - (kp[BODIES[BODY_PARENTS[i]][2]] if i else np.zeros(3)))
    return body_pos


def _mj_foot_boxes(foot_boxes_rest: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]]
                   ) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The foot boxes in the MuJoCo frame: ``(centre, half sizes, quat yawing the box to the foot)``."""
    foot_boxes = {}
    for b, (centre, half, fdir) in foot_boxes_rest.items():
        f_mj = to_mj_vec(fdir)
        yaw = np.arctan2(f_mj[1], f_mj[0])
        qb = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
        foot_boxes[b] = (to_mj_vec(centre), half.copy(), qb)
    return foot_boxes


def _mjcf(shape: _BodyShape, props: _MassProperties, gains: _Gains, body_pos: np.ndarray, ipos: np.ndarray,
          foot_boxes: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]], *, mass: float, timestep: float,
          friction: float, source: str) -> str:
    """The MJCF text: header, the body tree, the actuators."""
    lines = _mjcf_header(mass=mass, stature=shape.stature, source=source, timestep=timestep, friction=friction,
                         armature=gains.armature)
    _emit_body(lines, 0, 2, shape, props, gains, body_pos, ipos, foot_boxes)
    lines.append('  </worldbody>')
    lines += _mjcf_actuators(gains)
    lines.append('</mujoco>')
    return "\n".join(lines) + "\n"


def _mjcf_header(*, mass: float, stature: float, source: str, timestep: float, friction: float,
                 armature: float) -> list[str]:
    """The MJCF up to the floor: options, defaults, assets, light and floor."""
    return [
        f'<mujoco model="physaug_humanoid">',
        f'  <!-- physaug humanoid: 16 bodies, 15 ball joints + free root (nv=51); mass {mass:g} kg, '
        f'height {stature:.4f} m, source {source} -->',
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{timestep:.8g}" integrator="implicitfast" iterations="50" ls_iterations="10"/>',
        '  <size memory="8M"/>',
        '  <visual><global offwidth="1280" offheight="720"/></visual>',
        '  <default>',
        f'    <joint type="ball" armature="{armature:.4g}" damping="0"/>',
        '    <geom contype="2" conaffinity="1" condim="3" friction="%g 0.005 0.0001" rgba="0.8 0.6 0.45 1"/>' % friction,
        '  </default>',
        '  <asset>',
        '    <texture name="grid" type="2d" builtin="checker" rgb1=".2 .3 .4" rgb2=".3 .4 .5" width="512" height="512"/>',
        '    <material name="grid" texture="grid" texrepeat="8 8" reflectance=".1"/>',
        '  </asset>',
        '  <worldbody>',
        '    <light pos="0 0 4" dir="0 0 -1" directional="true"/>',
        f'    <geom name="floor" type="plane" size="50 50 0.1" material="grid" contype="1" conaffinity="2" '
        f'friction="{friction:g} 0.005 0.0001"/>',
    ]


def _emit_body(lines: list[str], i: int, depth: int, shape: _BodyShape, props: _MassProperties, gains: _Gains,
               body_pos: np.ndarray, ipos: np.ndarray,
               foot_boxes: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]]) -> None:
    """Append body ``i`` (its joint, inertial and geoms) and, nested in it, its children."""
    b, par, k, dist = BODIES[i]
    ind = "  " * depth
    lines.append(f'{ind}<body name="{b}" pos="{_fmt(body_pos[i])}">')
    if i == 0:
        lines.append(f'{ind}  <freejoint name="root"/>')
    else:
        lines.append(f'{ind}  <joint name="{b}" range="0 {gains.range[i - 1]:.5g}"/>')
    qz, diag = props.inertia[i]
    lines.append(f'{ind}  <inertial pos="{_fmt(ipos[i])}" quat="{_fmt(to_mj_quat(qz))}" '
                 f'mass="{props.body_mass[i]:.6g}" diaginertia="{_fmt(diag)}"/>')
    for g in _geoms_xml(shape, b, k, dist, foot_boxes):
        lines.append(f'{ind}  {g}')
    for c in range(16):
        if BODY_PARENTS[c] == i:
            _emit_body(lines, c, depth + 1, shape, props, gains, body_pos, ipos, foot_boxes)
    lines.append(f'{ind}</body>')


def _geoms_xml(shape: _BodyShape, b: str, k: str, dist: str | None,
               foot_boxes: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]]) -> list[str]:
    """The collision geoms of body ``b`` (MuJoCo frame, relative to the body's origin)."""
    kp, u = shape.kp, shape.u
    o = kp[k]
    out = []
    if b == "pelvis":
        a, c = to_mj_vec(kp["hip_l"] - o), to_mj_vec(kp["hip_r"] - o)
        out.append(f'<geom name="pelvis" type="capsule" fromto="{_fmt(a)} {_fmt(c)}" size="{0.09 * u:.5g}"/>')
    elif b in ("abdomen", "chest"):
        v = to_mj_vec(kp[dist] - o)
        r = (0.10 if b == "abdomen" else 0.11) * u
        if np.linalg.norm(v) > 1e-3:
            out.append(f'<geom name="{b}" type="capsule" fromto="0 0 0 {_fmt(v)}" size="{r:.5g}"/>')
        else:  # the segment has no length (cgspeed BVH: Spine1 and Neck coincide): a ball at the joint
            out.append(f'<geom name="{b}" type="sphere" size="{r:.5g}"/>')
        if b == "chest":
            a = to_mj_vec(kp["shoulder_l"] - o)
            c = to_mj_vec(kp["shoulder_r"] - o)
            out.append(f'<geom name="shoulders" type="capsule" fromto="{_fmt(a)} {_fmt(c)}" size="{0.06 * u:.5g}"/>')
    elif b == "head":
        v = kp["head_top"] - o
        out.append(f'<geom name="neck" type="capsule" fromto="0 0 0 {_fmt(to_mj_vec(0.3 * v))}" size="{0.045 * u:.5g}"/>')
        out.append(f'<geom name="head" type="sphere" pos="{_fmt(to_mj_vec(0.6 * v))}" '
                   f'size="{0.4 * np.linalg.norm(v):.5g}"/>')
    elif b.endswith("_foot"):
        c, h, qb = foot_boxes[b]
        out.append(f'<geom name="{b}" type="box" pos="{_fmt(c)}" quat="{_fmt(qb)}" size="{_fmt(h)}" '
                   f'rgba="0.3 0.3 0.35 1"/>')
    else:
        r = _RADIUS[_jclass(b)] * u
        v = kp[dist] - o
        n = np.linalg.norm(v)
        # hands and shins end a radius short of the distal joint: a shin capsule to the ankle would reach
        # below the ankle by its radius, to within millimetres of the floor under a flat foot (CMU skeletons),
        # and land on it before the foot box does
        end = v * max(n - r, 0.5 * n) / n if b.endswith(("_hand", "_shin")) else v
        out.append(f'<geom name="{b}" type="capsule" fromto="0 0 0 {_fmt(to_mj_vec(end))}" size="{r:.5g}"/>')
    return out


def _mjcf_actuators(gains: _Gains) -> list[str]:
    """Three position servos per ball joint (gears x, y, z), with their gains and torque range."""
    lines = ['  <actuator>']
    for j, b in enumerate(JOINT_BODIES):
        for a, g in zip("xyz", ("1 0 0", "0 1 0", "0 0 1")):
            lines.append(f'    <position name="{b}_{a}" joint="{b}" gear="{g}" kp="{gains.kp[j]:.6g}" '
                         f'kv="{gains.kd[j]:.6g}" forcerange="{-gains.torque[j]:.6g} {gains.torque[j]:.6g}"/>')
    lines.append('  </actuator>')
    return lines
