"""Retargeting both ways between a source skeleton and the humanoid.

* :func:`~physaug.humanoid.keypoints.detect_convention` (in :mod:`physaug.humanoid.keypoints`, imported here
  too): which source joint each humanoid keypoint is: the exact name tables (ASF of HDM05 and CMU; the cgspeed
  BVH conversion of CMU), else the automatic mapping of :mod:`physaug.kinematics.bodymap` (names, topology, a user
  joint map). A skeleton that is no humanoid raises :class:`MappingError` naming what it lacks. A rig whose rest
  pose is no standing figure is fitted in its canonical rest (:mod:`physaug.kinematics.rest`); motions come back
  on the rig's own skeleton.
* :class:`Retargeter` binds a humanoid to a source skeleton.
  :meth:`Retargeter.to_reference` maps a :class:`~physaug.types.Motion` to a
  :class:`ReferenceTrajectory` (qpos/qvel per frame, feet on the floor);
  :meth:`Retargeter.to_motion` maps humanoid qpos back to a Motion on the source
  skeleton.

Forward map, per humanoid body: the rotation of the source segment is the
weighted least-squares (Kabsch) rotation taking the segment's rest keypoints
(relative to its joint) to their current positions, plus three "frame" points
that carry the twist of the source joint just above the distal keypoint. For a
single-bone segment (thigh, shin, arm...) that is exactly the source joint's
global rotation; for the multi-bone torso segments (abdomen = lowerback +
upperback, chest = thorax + clavicles, head = neck bones + head) it is the best
rigid fit. Backward map: each body's rotation goes to its *primary* source joint
(the one at the body's joint); other joints inside the segment get the identity
local rotation; joints beyond the humanoid (toes, fingers, thumbs) too. Given the
source motion the humanoid imitated (``to_motion(..., like=motion)``, what the
correctors do), those joints keep the source's local rotations instead and each
primary joint turns by its body's change, so the map back is exact on the source's
own reference and keeps clavicle, toe and finger motion in corrected clips.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from physaug import rotations as R
from physaug.errors import PhysaugError, ValidationError
from physaug.humanoid.keypoints import (ASF, CGSPEED, CONVENTIONS, Convention, MappingError,  # noqa: F401 (API)
                                       detect_convention, rest_change, skeleton_keypoints)
from physaug.humanoid.mjcf import (BODIES, BODY_NAMES, BODY_PARENTS, KEYPOINTS, NQ, NV, HumanoidModel, from_mj_quat,
                                   from_mj_vec, to_mj_quat, to_mj_vec)
from physaug.kinematics.fk import fk, rest_positions
from physaug.types import Motion, Skeleton


#: source keypoints whose positions the humanoid reproduces (the "mapped joints" of the round trip)
MAPPED_KEYPOINTS = ("pelvis", "abdomen", "chest", "neck", "hip_l", "knee_l", "ankle_l", "toe_l", "hip_r", "knee_r",
                    "ankle_r", "toe_r", "shoulder_l", "elbow_l", "wrist_l", "shoulder_r", "elbow_r", "wrist_r")
#: segment tips reported beside them: the head top also depends on the folded neck bones
END_KEYPOINTS = ("head_top",)

# extra keypoints used in the fit of each body (besides the distal one)
_FIT_EXTRA = {"pelvis": ("hip_l", "hip_r"), "chest": ("shoulder_l", "shoulder_r")}
_FRAME_WEIGHT = 0.05
#: horizontal lengths of the unit ankle -> toe vector between which a reference foot's heading passes from the
#: pelvis's (below) to the source toe's own (above): ``to_reference(feet="contact")``
H_TRUST = (0.3, 0.7)


def _lateral_axes(level: np.ndarray, body: np.ndarray, trust: np.ndarray) -> np.ndarray:
    """``[T, 3]`` a swing foot's lateral (hinge) axis, before it is made perpendicular to the sole: the blend
    ``trust * level + (1 - trust) * body`` of the foot's own level axis ``level [T, 3]`` (known up to its
    sign) and the pelvis's ``body [T, 3]``. Each frame takes the sign of ``level`` nearer the previous frame's
    axis (the first frame's: nearer ``body``), so the axis never flips between frames. The sign nearer the
    pelvis's axis would flip the foot by up to 172 degrees in a frame where the toe turns past 90 degrees
    from the pelvis's heading (a foot swinging back with its toe down and behind: CMU 11_01's right foot);
    the sign that turns the foot's upper side towards the shin, and the sign nearer the sum of the previous
    axis and the pelvis's, flip more feet in the kicks and cartwheels."""
    lt = np.empty_like(level)
    prev = body[0]
    for t in range(len(level)):
        lv = level[t] if float(np.dot(level[t], prev)) >= 0.0 else -level[t]
        lt[t] = trust[t] * lv + (1.0 - trust[t]) * body[t]
        prev = lt[t]
    return lt


def _kabsch(v: np.ndarray, u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Rotations ``[..., 4]`` minimising sum_k w_k |R v_k - u_k|^2; v, u ``[..., K, 3]``, w ``[K]``."""
    H = np.einsum("...ki,...kj,k->...ij", u, v, w)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.ones(H.shape[:-2] + (3,))
    D[..., 2] = np.where(d == 0, 1.0, d)
    Rm = (U * D[..., None, :]) @ Vt
    return R.from_matrix(Rm)


@dataclass(frozen=True, eq=False)
class ReferenceTrajectory:
    """A motion as the humanoid's reference: per control frame, MuJoCo frame (Z up).

    ``qpos [T, 67]``, ``qvel [T, 51]`` (free joint: world linear, body-frame angular
    velocity; ball joints: joint-frame angular velocity, as MuJoCo), ``com [T, 3]``,
    ``xpos [T, 16, 3]`` and ``xquat [T, 16, 4]`` body poses. ``scale`` and
    ``offset`` take source root positions to the humanoid:
    ``pelvis = M (scale * root) + offset``.
    """

    qpos: np.ndarray
    qvel: np.ndarray
    fps: float
    com: np.ndarray
    xpos: np.ndarray
    xquat: np.ndarray
    scale: float
    offset: np.ndarray
    label: str | None = None
    source: str | None = None
    meta: Mapping[str, object] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.qpos.shape[0])

    def save(self, path) -> None:
        from physaug.io.atomic import atomic_write

        arrays = dict(qpos=self.qpos, qvel=self.qvel, com=self.com, xpos=self.xpos, xquat=self.xquat,
                      fps=np.array(self.fps), scale=np.array(self.scale), offset=self.offset,
                      label=np.array(self.label or ""), source=np.array(self.source or ""))
        def write(p):
            with open(p, "wb") as f:
                np.savez(f, **arrays)

        atomic_write(path, write)

    @classmethod
    def load(cls, path) -> "ReferenceTrajectory":
        z = np.load(path)
        return cls(qpos=z["qpos"], qvel=z["qvel"], fps=float(z["fps"]), com=z["com"], xpos=z["xpos"],
                   xquat=z["xquat"], scale=float(z["scale"]), offset=z["offset"], label=str(z["label"]) or None,
                   source=str(z["source"]) or None)


def qvel_from_qpos(qpos: np.ndarray, fps: float) -> np.ndarray:
    """``[T, 51]`` velocities of a qpos trajectory ``[T, 67]`` by central differences (one-sided at the ends)."""
    qpos = np.asarray(qpos, dtype=float)
    T = qpos.shape[0]
    qvel = np.zeros((T, NV))
    if T < 2:
        return qvel
    i0 = np.r_[0, np.arange(T - 2), T - 2]
    i1 = np.r_[1, np.arange(2, T), T - 1]
    dt = (i1 - i0) / fps
    qvel[:, 0:3] = (qpos[i1, 0:3] - qpos[i0, 0:3]) / dt[:, None]
    quats = np.concatenate([qpos[:, 3:7][:, None], qpos[:, 7:].reshape(T, 15, 4)], axis=1)  # [T, 16, 4]
    d = R.mul(R.conj(quats[i0]), quats[i1])  # body/joint frame
    w = R.to_rotvec(d) / dt[:, None, None]
    qvel[:, 3:6] = w[:, 0]
    qvel[:, 6:] = w[:, 1:].reshape(T, 45)
    return qvel


class Retargeter:
    """Maps motions between a source skeleton and a humanoid (either proportions)."""

    def __init__(self, model: HumanoidModel, skeleton: Skeleton):
        self.model = model
        self.skeleton = skeleton
        self.convention = detect_convention(skeleton)
        cmap = self.convention.keypoints
        self.kp_index = {k: skeleton.index(v) for k, v in cmap.items()}
        #: the rig's canonical rest where its own rest pose is no standing figure (else None)
        self.rest_change = rest_change(skeleton)
        self._sk = skeleton if self.rest_change is None else self.rest_change.skeleton
        self.rest = rest_positions(self._sk)
        src_kp = {k: self.rest[i] for k, i in self.kp_index.items()}
        hum_kp = model.keypoints
        # uniform scale source -> humanoid: ratio of leg lengths (hip to ankle)
        def leg(kp):
            return sum(np.linalg.norm(kp[f"knee_{s}"] - kp[f"hip_{s}"]) + np.linalg.norm(kp[f"ankle_{s}"] - kp[f"knee_{s}"])
                       for s in "lr")
        self.scale = float(leg(hum_kp) / leg(src_kp))
        #: the humanoid was built from this skeleton (uniformly scaled): fit positions, else directions
        self.same_proportions = all(
            np.linalg.norm((hum_kp[k] - hum_kp["pelvis"]) - self.scale * (src_kp[k] - src_kp["pelvis"])) < 1e-3
            for k in KEYPOINTS)
        # per body: origin index, fit points, frame joint, primary joint, rest correction C
        self.bodies = []
        for b, par, k, dist in BODIES:
            origin = self.kp_index[k]
            pts = []
            if dist is not None and b not in ("l_hand", "r_hand"):
                pts.append(dist)
            pts += list(_FIT_EXTRA.get(b, ()))
            if b == "pelvis" or dist is None or b.endswith("_hand"):
                frame = origin
            else:
                frame = skeleton.parents[self.kp_index[dist]]
            # rest correction: humanoid rest segment -> source rest segment
            if len(pts) >= 2:
                v_h = np.stack([hum_kp[p] - hum_kp[k] for p in pts])
                v_s = np.stack([src_kp[p] - src_kp[k] for p in pts])
                C = _kabsch(v_h / self.scale, v_s, np.ones(len(pts)))
            elif len(pts) == 1:
                C = R.between_vectors(hum_kp[pts[0]] - hum_kp[k], src_kp[pts[0]] - src_kp[k])
            else:
                C = R.identity()
            pidx = [self.kp_index[p] for p in pts]
            v_rest = np.stack([self.rest[i] - self.rest[origin] for i in pidx]) if pidx else np.zeros((0, 3))
            L = max(float(np.max(np.linalg.norm(v_rest, axis=-1))) if pidx else 0.0, 0.05)
            self.bodies.append(dict(name=b, origin=origin, pts=pidx, pt_names=pts, frame=frame, C=C, L=L, v_rest=v_rest))
        # primary source joint of each body, and the body each source joint belongs to
        self.primary = {self.kp_index[k]: i for i, (b, par, k, dist) in enumerate(BODIES)}
        # mapped joints (for the round trip)
        self.mapped = {k: self.kp_index[k] for k in MAPPED_KEYPOINTS + END_KEYPOINTS}

    # ------------------------------------------------------------------
    def body_rotations(self, motion: Motion, *, fk_result: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """``[T, 16, 4]`` humanoid body world rotations (physaug frame) for ``motion``.

        Bodies are fitted root to leaves: each body's joint sits where its parent
        put it, and the body turns (weighted Kabsch) so that its rest keypoints
        point at the scaled source keypoints (when the humanoid has the source's
        proportions; otherwise along the source's segment directions), with the
        twist taken from the source frame joint (three axis points of small weight).
        ``fk_result``: the motion's ``fk`` (positions, global rotations) when the caller has it."""
        if (motion.skeleton is not self.skeleton and motion.skeleton is not self._sk
                and not motion.skeleton.allclose(self.skeleton, atol=1e-6)):
            raise ValidationError("Retargeter: the motion's skeleton differs from the bound skeleton "
                                  f"({motion.skeleton.name!r} vs {self.skeleton.name!r})")
        if self.rest_change is not None and motion.skeleton is not self._sk:
            motion = self.rest_change.forward(motion)
            fk_result = None
        pos, grot = fk(self._sk, motion.rotations, motion.root_pos) if fk_result is None else fk_result
        pos = pos * self.scale
        T = motion.n_frames
        hum = self.model.keypoints
        G = np.empty((T, 16, 4))
        O = np.empty((T, 16, 3))
        eye = np.eye(3)
        for i, ((b, par, k, dist), bd) in enumerate(zip(BODIES, self.bodies)):
            if i == 0:
                O[:, 0] = pos[:, bd["origin"]]
            else:
                p = BODY_PARENTS[i]
                O[:, i] = O[:, p] + R.apply(G[:, p], hum[k] - hum[BODIES[p][2]])
            L = bd["L"]
            Gf = R.mul(grot[:, bd["frame"]], bd["C"])
            v_f = np.broadcast_to(eye * L, (T, 3, 3))
            u_f = R.apply(Gf[:, None, :], v_f)
            if len(bd["pts"]) == 1:
                # one keypoint: the frame's twist, then the smallest turn that points at it
                base = O[:, i] if self.same_proportions else pos[:, bd["origin"]]
                u = pos[:, bd["pts"][0]] - base
                v = R.apply(Gf, hum[bd["pt_names"][0]] - hum[k])
                G[:, i] = R.mul(R.between_vectors(v, u), Gf)
            elif bd["pts"]:
                v_h = np.stack([hum[q] - hum[k] for q in bd["pt_names"]])
                v = np.concatenate([np.broadcast_to(v_h, (T,) + v_h.shape), v_f], axis=1)
                base = O[:, i] if self.same_proportions else pos[:, bd["origin"]]
                u = np.concatenate([pos[:, bd["pts"]] - base[:, None], u_f], axis=1)
                w = np.r_[np.ones(len(bd["pts"])), np.full(3, _FRAME_WEIGHT)]
                G[:, i] = _kabsch(v, u, w)
            else:
                G[:, i] = Gf
        return split_limb_twists(G, hum)

    def to_reference(self, motion: Motion, *, fps: float | None = None, floor_percentile: float = 1.0,
                     floor: str = "feet", feet: str = "source") -> ReferenceTrajectory:
        """The humanoid's reference trajectory for ``motion``.

        Args:
            fps: resample first (e.g. the control rate); default: keep the motion's rate.
            floor_percentile: the clip is shifted vertically so that this percentile of the
                per-frame lowest foot-box corner lies on the floor (z = 0).
            feet: ``"source"`` (default): the feet follow the source's foot joints (twist
                included) and one global vertical shift places the clip (the round-trip
                map). ``"contact"``: a reference for physics tracking: each foot turns by
                the source's heading and pitch only (no roll, no twist from the source
                ankle joint), is flattened (sole parallel to the floor) while in contact,
                and the clip gets a per-frame vertical shift so that the stance feet touch
                the floor (:func:`stance_placement`); ``meta["contact"]`` holds the per-foot
                contact weights ``[T, 2]`` (left, right) and ``offset`` the mean shift.
        """
        from physaug.kinematics.fk import resample

        if feet not in ("source", "contact"):
            raise ValidationError(f"to_reference: feet must be 'source' or 'contact', got {feet!r}")
        if fps is not None and abs(fps - motion.fps) > 1e-9:
            motion = resample(motion, fps)
        G = self.body_rotations(motion)
        if feet == "contact":
            return self._contact_reference(motion, G)
        qpos = self._qpos_from_rotations(motion, G)  # canonical quaternion sign (w >= 0)
        low = self.model.foot_corners(qpos)[..., 2].min(axis=-1)
        dz = -float(np.percentile(low, floor_percentile))
        offset = np.array([0.0, 0.0, dz])
        qpos[:, 0:3] += offset
        qvel = qvel_from_qpos(qpos, motion.fps)
        xpos, xquat = self.model.fk(qpos)
        com = self.model.com(qpos)
        return ReferenceTrajectory(qpos=qpos, qvel=qvel, fps=motion.fps, com=com, xpos=xpos, xquat=xquat,
                                   scale=self.scale, offset=offset, label=motion.label, source=motion.source,
                                   meta={"convention": self.convention.name, "skeleton": self.skeleton.name})

    def _qpos_from_rotations(self, motion: Motion, G: np.ndarray) -> np.ndarray:
        T = motion.n_frames
        Gmj = to_mj_quat(G)
        qpos = np.zeros((T, NQ))
        pel = self.kp_index["pelvis"]  # the root, or a joint below it (a static or floor-level root node)
        pelvis_pos = motion.root_pos if pel == 0 else motion.positions()[:, pel]
        qpos[:, 0:3] = to_mj_vec(pelvis_pos * self.scale)
        qpos[:, 3:7] = Gmj[:, 0]
        for b in range(1, 16):
            p = BODY_PARENTS[b]
            qpos[:, 7 + 4 * (b - 1): 11 + 4 * (b - 1)] = R.mul(R.conj(Gmj[:, p]), Gmj[:, b])
        quats = qpos[:, 3:].reshape(T, 16, 4)
        quats = np.where(quats[..., :1] < 0, -quats, quats)
        qpos[:, 3:] = quats.reshape(T, 64)
        return qpos

    def _contact_reference(self, motion: Motion, G: np.ndarray) -> ReferenceTrajectory:
        """``to_reference(feet="contact")``: heading/pitch feet, flat in stance, per-frame stance placement."""
        T = motion.n_frames
        hum = self.model.keypoints
        pos = motion.positions() * self.scale  # [T, J, 3] physaug frame (Y up)
        up = np.array([0.0, 1.0, 0.0])
        foot_ids = [BODY_NAMES.index("l_foot"), BODY_NAMES.index("r_foot")]
        pitch = np.zeros((T, 2))
        yawq = np.empty((T, 2, 4))
        # per side: the humanoid's rest ankle -> toe vector and the source's, per frame
        toe_vec = {s: (hum[f"toe_{s}"] - hum[f"ankle_{s}"],
                       pos[:, self.kp_index[f"toe_{s}"]] - pos[:, self.kp_index[f"ankle_{s}"]]) for s in "lr"}
        # how far each foot's heading can be read off its source toe: the smoothstep weight ``trust`` of the
        # horizontal length h of the unit ankle -> toe vector (1 above H_TRUST[1], 0 below H_TRUST[0]). Where the
        # toe points steeply up or down, the pelvis's heading (turned as the rest foot is) stands in for it.
        # Below h ~0.3 the toe's heading swings by 100+ degrees a frame when the toe moves by a few centimetres
        # (a kick's chamber, a walk's toe-off), and a foot following it would turn with it
        trust = []
        for k, s in enumerate("lr"):
            v, u = toe_vec[s]
            vh, uh = v * [1, 0, 1], u * [1, 0, 1]
            h = np.linalg.norm(uh, axis=-1) / np.maximum(np.linalg.norm(u, axis=-1), 1e-9)
            a = np.clip((h - H_TRUST[0]) / (H_TRUST[1] - H_TRUST[0]), 0.0, 1.0)
            trust.append(a * a * (3.0 - 2.0 * a))
            d = R.apply(G[:, 0], np.broadcast_to(vh, (T, 3))) * [1, 0, 1]  # the rest toe, pelvis-turned
            pelvis_dir = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-9)
            # the heading angle passes from the pelvis's to the toe's (the shorter way round), so a toe whose
            # heading is read reliably (trust 1) sets it alone, whichever way the pelvis faces (a cartwheel's)
            p_toe = np.arctan2(uh[:, 0], uh[:, 2])
            p_pel = np.arctan2(pelvis_dir[:, 0], pelvis_dir[:, 2])
            dpsi = np.mod(p_toe - p_pel + np.pi, 2 * np.pi) - np.pi
            psi = p_pel + trust[k] * dpsi - np.arctan2(vh[0], vh[2])
            yawq[:, k] = R.from_axis_angle(np.broadcast_to(up, (T, 3)), psi)
            ev = np.arcsin(np.clip(v[1] / np.linalg.norm(v), -1, 1))
            eu = np.arcsin(np.clip(u[:, 1] / np.maximum(np.linalg.norm(u, axis=-1), 1e-9), -1, 1))
            pitch[:, k] = eu - ev  # > 0: toes up
        lat = []
        for s in "lr":
            vh = toe_vec[s][0] * [1, 0, 1]
            a = np.cross(vh, up)  # pitching about a by +angle lifts the toes
            lat.append(a / np.linalg.norm(a))

        # swing feet: the sole points along the source's ankle -> toe direction u. Its lateral (hinge)
        # axis is level: perpendicular to u's heading while u is near horizontal (the heading-and-pitch
        # foot), turning to the pelvis's level lateral axis as u steepens. The heading of u alone is
        # ill-defined when the foot points up or down (a kick's pointed toe: elevation ~90 degrees, a
        # 5 mm horizontal length), where heading * pitch would flip the foot by up to 180 degrees between
        # frames. (The fitted shin's lateral axis is no better a reference: its twist comes from the
        # source's hip and is 100 degrees off at a CMU walk's toe-off.)
        hips = (hum["hip_l"] - hum["hip_r"]) * [1, 0, 1]
        hips /= np.linalg.norm(hips)
        swing = []
        for k, s in enumerate("lr"):
            v, u = toe_vec[s]
            f0 = v / np.linalg.norm(v)
            l0 = lat[k] - np.dot(lat[k], f0) * f0
            l0 /= np.linalg.norm(l0)
            M0 = np.stack([f0, l0, np.cross(f0, l0)], axis=-1)  # rest sole frame (columns)
            f = u / np.maximum(np.linalg.norm(u, axis=-1, keepdims=True), 1e-9)
            level = np.cross(f * [1, 0, 1], up)  # |level| = the horizontal length of f
            h = np.linalg.norm(level, axis=-1, keepdims=True)
            level = level / np.maximum(h, 1e-9)
            rest_axis = hips if np.dot(hips, lat[k]) > 0 else -hips  # the pelvis's left-right axis, as lat[k] at rest
            # ... in this frame; not made level: a cartwheel's pelvis turns its left-right axis upright
            body = R.apply(G[:, 0], np.broadcast_to(rest_axis, (T, 3)))
            # the foot's own level axis above h = H_TRUST[1], the pelvis's below H_TRUST[0]
            lt = _lateral_axes(level, body, trust[k])
            l = lt - np.sum(lt * f, axis=-1, keepdims=True) * f
            n = np.linalg.norm(l, axis=-1, keepdims=True)
            l = l / np.maximum(n, 1e-9)
            Gs = R.from_matrix(np.stack([f, l, np.cross(f, l)], axis=-1) @ M0.T)
            old = R.mul(yawq[:, k], R.from_axis_angle(np.broadcast_to(lat[k], (T, 3)), pitch[:, k]))
            swing.append(np.where(n < 0.2, old, Gs))  # the toe along the lateral axis: keep heading * pitch

        def feet_rot(w):
            Gf = G.copy()
            for k in range(2):
                Gf[:, foot_ids[k]] = R.slerp(swing[k], yawq[:, k], w[:, k])
            return Gf

        q0 = self._qpos_from_rotations(motion, feet_rot(np.zeros((T, 2))))
        xpos, xmat = self.model.fk_mat(q0)
        corners = self.model.foot_corners(q0, xpos, xmat)
        low = np.stack([corners[:, :8, 2].min(-1), corners[:, 8:, 2].min(-1)], axis=-1)  # [T, 2]
        w = stance_weights(low, corners[..., :2].reshape(T, 2, 8, 2), motion.fps)
        qpos = self._qpos_from_rotations(motion, feet_rot(w))
        xpos, xmat = self.model.fk_mat(qpos)
        corners = self.model.foot_corners(qpos, xpos, xmat)
        low = np.stack([corners[:, :8, 2].min(-1), corners[:, 8:, 2].min(-1)], axis=-1)
        dz = stance_placement(low, w, motion.fps)
        dz = swing_clearance(dz, low, motion.fps)  # and no foot (a dipping swing foot) below the floor
        qpos[:, 2] += dz
        qvel = qvel_from_qpos(qpos, motion.fps)
        xpos, xquat = self.model.fk(qpos)
        com = self.model.com(qpos)
        offset = np.array([0.0, 0.0, float(np.mean(dz))])
        return ReferenceTrajectory(qpos=qpos, qvel=qvel, fps=motion.fps, com=com, xpos=xpos, xquat=xquat,
                                   scale=self.scale, offset=offset, label=motion.label, source=motion.source,
                                   meta={"convention": self.convention.name, "skeleton": self.skeleton.name,
                                         "feet": "contact", "contact": w, "dz": dz})

    def to_motion(self, qpos: np.ndarray, fps: float, *, offset: np.ndarray | None = None,
                  label: str | None = None, source: str | None = None, like: Motion | None = None) -> Motion:
        """A humanoid trajectory ``[T, 67]`` as a Motion on the source skeleton.

        ``offset`` (default: none) is the translation :meth:`to_reference` added; the
        root position is ``M^T (pelvis - offset) / scale``.

        ``like`` (optional): the source motion the humanoid imitated, at the trajectory's
        frame rate (at least ``T`` frames; the first ``T`` are used). Without it, each
        humanoid body's rotation goes to its primary source joint and every other joint
        (the second spine bone, clavicles, neck bones, toes, fingers) gets the identity
        local rotation. With it, those joints keep ``like``'s local rotations, and each
        primary joint turns by the body's change against ``like``: its global rotation
        is ``G_sim G_like^-1 glob_like``, where ``G_like`` is the body rotation
        :meth:`body_rotations` fits to ``like``. So a trajectory equal to ``like``'s
        reference maps back to ``like`` itself, and a corrected motion keeps the
        clavicle, toe and finger motion of its source.
        """
        qpos = np.asarray(qpos, dtype=float)
        if qpos.ndim != 2 or qpos.shape[1] != NQ:
            raise ValidationError(f"to_motion: qpos shape {qpos.shape}, expected (T, {NQ})")
        T = qpos.shape[0]
        _, xquat = self.model.fk(qpos)
        G = from_mj_quat(xquat)  # [T, 16, 4] physaug frame
        sk = self._sk
        J = sk.n_joints
        if like is not None and self.rest_change is not None:
            like = self.rest_change.forward(like)
        glob = np.empty((T, J, 4))
        if like is not None:
            if like.n_frames < T:
                raise ValidationError(f"to_motion: 'like' has {like.n_frames} frames, fewer than the trajectory's {T}")
            if abs(like.fps - fps) > 1e-6:
                raise ValidationError(f"to_motion: 'like' is at {like.fps:g} fps, the trajectory at {fps:g}")
            like = like.slice(0, T)
            pos_like, glob_like = fk(sk, like.rotations, like.root_pos)
            G_like = self.body_rotations(like, fk_result=(pos_like, glob_like))
            delta = R.mul(G, R.conj(G_like))  # [T, 16, 4] each body's change against like
            for j in range(J):
                if j in self.primary:
                    glob[:, j] = R.mul(delta[:, self.primary[j]], glob_like[:, j])
                else:
                    glob[:, j] = R.mul(glob[:, sk.parents[j]], like.rotations[:, j]) if j else glob_like[:, 0]
        else:
            Rseg = R.mul(G, R.conj(np.stack([bd["C"] for bd in self.bodies]))[None])
            for j in range(J):
                if j in self.primary:
                    glob[:, j] = Rseg[:, self.primary[j]]
                else:
                    glob[:, j] = glob[:, sk.parents[j]] if j else Rseg[:, 0]
        local = np.empty((T, J, 4))
        local[:, 0] = glob[:, 0]
        par = np.array(sk.parents[1:])
        local[:, 1:] = R.mul(R.conj(glob[:, par]), glob[:, 1:])
        local = np.where(local[..., :1] < 0, -local, local)
        off = np.zeros(3) if offset is None else np.asarray(offset, dtype=float)
        root = from_mj_vec(qpos[:, 0:3] - off) / self.scale  # the pelvis joint's position
        for k in sk.chain(self.kp_index["pelvis"])[:0:-1]:  # a root above the pelvis: back up its chain
            root = root - R.apply(glob[:, sk.parents[k]], sk.offsets[k])
        out = Motion(sk, fps, root, R.normalize(local), label=label, source=source,
                     meta={"from": "humanoid", "convention": self.convention.name})
        return out if self.rest_change is None else self.rest_change.backward(out)

    def mapped_positions(self, motion: Motion, keys=MAPPED_KEYPOINTS) -> np.ndarray:
        """``[T, K, 3]`` positions of ``keys`` (default :data:`MAPPED_KEYPOINTS`) in a motion on the source skeleton."""
        return motion.positions()[:, [self.mapped[k] for k in keys]]


#: rad: a limb twist below the first is left as it is; the share moved to the limb's other joint rises smoothly to
#: one half above the second
TWIST_SPLIT = (np.deg2rad(60.0), np.deg2rad(120.0))
#: (parent, limb, child) bodies: each limb is a capsule along its bone, so its twist about the bone is free
TWIST_CHAINS = (("l_upper_arm", "l_forearm", "l_hand"), ("r_upper_arm", "r_forearm", "r_hand"),
                ("l_thigh", "l_shin", "l_foot"), ("r_thigh", "r_shin", "r_foot"))


def split_limb_twists(G: np.ndarray, keypoints: Mapping[str, np.ndarray]) -> np.ndarray:
    """Body world rotations ``G [T, 16, 4]`` with each large limb twist about its bone (:data:`TWIST_CHAINS`: the
    forearms and shins) shared between the limb's two joints: where the joint with the parent carries a twist
    beyond 60°, the limb turns about its own bone by a share of it (smoothly up to one half at 120° and beyond,
    :data:`TWIST_SPLIT`) and the joint to the child takes that share; smaller twists are left as they are. A
    capsule turned about its axis is the same body, and every position is unchanged; a ball-joint servo, whose angle is a rotation vector
    that wraps at 180°, no longer sees a joint near 180° where the source's frames put a large twist on one joint
    (HDM05 actor dg's left radius: 161°). ``keypoints``: the humanoid's rest keypoints (the bone axes)."""
    G = np.array(G, dtype=float)
    for par, mid, child in TWIST_CHAINS:
        ip, im, ic = (BODY_NAMES.index(b) for b in (par, mid, child))
        a = np.asarray(keypoints[BODIES[ic][2]], dtype=float) - np.asarray(keypoints[BODIES[im][2]], dtype=float)
        a = a / np.linalg.norm(a)
        local = R.mul(R.conj(G[:, ip]), G[:, im])  # [T, 4] wxyz
        tau = 2.0 * np.arctan2(local[:, 1:] @ a, local[:, 0])  # the twist about the bone (swing * twist)
        tau = np.mod(tau + np.pi, 2 * np.pi) - np.pi
        x = np.clip((np.abs(tau) - TWIST_SPLIT[0]) / (TWIST_SPLIT[1] - TWIST_SPLIT[0]), 0.0, 1.0)
        share = 0.5 * x * x * (3.0 - 2.0 * x)  # 0 below TWIST_SPLIT[0], one half above TWIST_SPLIT[1]
        if np.any(share > 0):
            G[:, im] = R.mul(G[:, im], R.from_axis_angle(np.broadcast_to(a, (len(G), 3)), -share * tau))
    return G


def describe_mapping(skeleton: Skeleton) -> dict:
    """What the mapping of ``skeleton`` onto the humanoid found, for a user to check: ``method`` (a table's
    name, ``"names"``, ``"topology"`` or ``"user"``), ``rows`` (per keypoint: the humanoid body it places,
    the source joint and how it was found), ``stand_ins`` (keypoint -> why) and ``canonical_rest`` (whether
    the rig is measured in a canonical standing rest because its zero pose is no standing figure)."""
    c = detect_convention(skeleton)
    body_of = {k: b for b, _, k, _ in BODIES}
    for b, _, _, dist in BODIES:
        if dist is not None:
            body_of.setdefault(dist, f"{b} (end)")
    rows = [{"keypoint": k, "body": body_of.get(k, "-"), "joint": c.keypoints[k],
             "how": c.how.get(k, "table")} for k in KEYPOINTS]
    return {"skeleton": skeleton.name, "method": c.name, "rows": rows, "stand_ins": dict(c.stand_ins),
            "canonical_rest": rest_change(skeleton) is not None,
            "joint_map_file": skeleton.meta.get("joint_map_file")}


def _smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing along axis 0 (edge-padded), ``sigma`` in frames."""
    if sigma <= 0 or x.shape[0] < 2:
        return x.copy()
    r = int(np.ceil(3 * sigma))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= k.sum()
    xp = np.concatenate([np.repeat(x[:1], r, 0), x, np.repeat(x[-1:], r, 0)], axis=0)
    out = np.zeros_like(x, dtype=float)
    for i, kk in enumerate(k):
        out += kk * xp[i:i + x.shape[0]]
    return out


def stance_weights(low: np.ndarray, corner_xy: np.ndarray, fps: float, *, height: float = 0.20,
                   above_other: float = 0.06, speed: float = 0.5) -> np.ndarray:
    """Per-foot contact weights ``[T, 2]`` in [0, 1] from the lowest box corner ``low [T, 2]`` (m, any common
    vertical origin) and the horizontal positions of the foot-box corners ``[T, 2, C, 2]``.

    A foot is in contact in a frame when its slowest corner (the pivot: a planted foot
    rolling over heel or toes keeps one corner still) moves horizontally slower than
    ``speed`` (m/s), its lowest corner is within ``height`` of the clip's floor (2nd
    percentile of the lower foot) and no more than ``above_other`` above the other foot's.
    (Retargeted stance feet float several cm, so the height test is loose and speed decides.)
    Isolated single-frame contacts are dropped; the 0/1 flags are then ramped over ~2 frames."""
    T = low.shape[0]
    floor = float(np.percentile(low.min(axis=-1), 2.0))
    v = np.zeros((T, 2))
    if T > 1:
        d = np.linalg.norm(np.diff(corner_xy, axis=0), axis=-1).min(axis=-1) * fps  # [T-1, 2]
        v[1:-1] = 0.5 * (d[1:] + d[:-1]) if T > 2 else d[:1]
        v[0], v[-1] = d[0], d[-1]
    c = (v < speed) & (low - floor < height) & (low - low.min(axis=-1, keepdims=True) < above_other)
    if T > 2:
        prev = np.r_[c[:1] * False, c[:-1]]
        nxt = np.r_[c[1:], c[:1] * False]
        c &= prev | nxt
    return np.clip(_smooth(c.astype(float), 0.8) * 1.5, 0.0, 1.0)


def stance_placement(low: np.ndarray, w: np.ndarray, fps: float, *, max_shift: float = 0.15) -> np.ndarray:
    """Per-frame vertical shift ``[T]`` putting the stance feet on the floor (z = 0).

    In frames with a stance foot (weight > 0.5) the shift brings the lowest stance corner to
    z = 0; between stance phases (flight) it is interpolated linearly, then smoothed (Gaussian,
    1.5 frames at 30 Hz) and clamped to ``+-max_shift`` around its median. With no stance at
    all: the clip's 1st percentile of the lowest corner goes to z = 0."""
    T = low.shape[0]
    st = w > 0.5
    big = np.where(st, low, np.inf).min(axis=-1)
    has = np.isfinite(big)
    if not has.any():
        return np.full(T, -float(np.percentile(low.min(axis=-1), 1.0)))
    t = np.arange(T)
    dz = np.interp(t, t[has], -big[has])
    dz = _smooth(dz, 1.5 * fps / 30.0)
    med = float(np.median(dz))
    return np.clip(dz, med - max_shift, med + max_shift)


def swing_clearance(dz: np.ndarray, low: np.ndarray, fps: float) -> np.ndarray:
    """``dz [T]`` raised, smoothly, where a foot would be below the floor (``low [T, 2]``: each foot's lowest
    box corner before the shift).

    The lift a frame needs, ``max(0, -min(low) - dz)``, is dilated over +-2 frames (at 30 Hz) and smoothed
    with a Gaussian of half that, so a swing foot dipping below the floor for a frame lifts the body over
    a few frames instead of in one (a per-frame lift put the reference's centre of mass through vertical
    accelerations beyond g). The smoothing keeps at least 95 % of a single frame's lift, so a fraction of
    a millimetre of penetration may remain."""
    need = np.maximum(0.0, -low.min(axis=-1) - dz)
    if not need.any():
        return dz
    r = max(1, int(round(2 * fps / 30.0)))
    pad = np.concatenate([np.zeros(r), need, np.zeros(r)])
    dil = np.max(np.stack([pad[i:i + len(need)] for i in range(2 * r + 1)]), axis=0)
    return dz + _smooth(dil, r / 2.0)


def retarget(motion: Motion, model: HumanoidModel, **kw) -> ReferenceTrajectory:
    """Shortcut: ``Retargeter(model, motion.skeleton).to_reference(motion, **kw)``."""
    return Retargeter(model, motion.skeleton).to_reference(motion, **kw)


#: deg, the most a toe is flexed by :func:`floor_toes` (a human toe dorsiflexes to about 60-70 deg)
TOE_FLEX_MAX_DEG = 60.0


def floor_toes(motion: Motion, floor: float, *, max_flex_deg: float = TOE_FLEX_MAX_DEG) -> tuple[Motion, int]:
    """The motion with each toe bent up, where its tip would be below ``floor`` (m, physaug up axis), so that
    the tip rests on the floor; and the number of (frame, toe) pairs changed.

    The humanoid has one rigid box per foot and no toes, so a corrected motion's toes are not simulated:
    :meth:`Retargeter.to_motion` gives them the source's local rotation, and where the simulated foot tilts
    onto its front edge (heel off, as in push-off) a toe held at that angle would pass through the floor.
    A real toe bends there. Per frame and side, the toe joint (convention keypoint ``toe``) is turned about
    its flexion axis by the smallest angle that puts its end site (``toe_end``) at the floor's height, at most
    ``max_flex_deg``; nothing else moves (the toe joint's own position is untouched, joints above it too).
    The flexion axis is the joint's dof axis when it has one dof (ASF ``ltoes``: ``rx``), so the rotation
    stays in the joint's dof subspace; with two or three dofs it is the horizontal axis across the toe.
    A toe joint without dofs, or whose end site is not its child, is left as it is."""
    from physaug.conventions import UP_AXIS

    sk = motion.skeleton
    try:
        conv = detect_convention(sk)
    except PhysaugError:
        return motion, 0
    rots = np.array(motion.rotations, dtype=float)
    pos, glob = fk(sk, rots, motion.root_pos)
    up = np.zeros(3)
    up[UP_AXIS] = 1.0
    lim = np.deg2rad(float(max_flex_deg))
    changed = 0
    for s in "lr":
        names = conv.keypoints.get(f"toe_{s}"), conv.keypoints.get(f"toe_end_{s}")
        if None in names or not all(n in sk.joint_names for n in names):
            continue
        j, e = sk.index(names[0]), sk.index(names[1])
        order = sk.rot_orders[j]
        if sk.parents[e] != j or not order:
            continue
        below = np.nonzero(pos[:, e, UP_AXIS] < floor)[0]
        if not len(below):
            continue
        d = pos[below, e] - pos[below, j]  # [n, 3] the toe segment, world frame
        if len(order) == 1:  # its dof axis, in the joint's frame, then in the world
            a_loc = np.broadcast_to(R.apply(sk.axes[j], np.eye(3)["xyz".index(order)]), d.shape)
            a = R.apply(glob[below, j], a_loc)
        else:
            a = np.cross(d, up)
            n = np.linalg.norm(a, axis=-1, keepdims=True)
            ok = n[:, 0] > 1e-9
            below, d, a = below[ok], d[ok], a[ok] / n[ok]
            a_loc = R.apply(R.conj(glob[below, j]), a)
        # tip height after a turn by t about a (Rodrigues): A + B cos t + C sin t = floor
        par = np.sum(a * d, axis=-1, keepdims=True) * a
        A = pos[below, j, UP_AXIS] + par[:, UP_AXIS]
        B = (d - par)[:, UP_AXIS]
        C = np.cross(a, d)[:, UP_AXIS]
        rho = np.hypot(B, C)
        phi = np.arctan2(C, B)
        c = np.arccos(np.clip((floor - A) / np.maximum(rho, 1e-12), -1.0, 1.0))  # 0 when out of reach: highest tip
        cand = np.angle(np.exp(1j * np.stack([phi + c, phi - c])))
        t = np.clip(np.take_along_axis(cand, np.argmin(np.abs(cand), axis=0)[None], axis=0)[0], -lim, lim)
        rots[below, j] = R.normalize(R.mul(rots[below, j], R.from_rotvec(t[:, None] * a_loc)))
        changed += len(below)
    if not changed:
        return motion, 0
    return motion.replace(rotations=rots), changed
