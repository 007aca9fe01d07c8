"""A standing rest pose for rigs whose zero pose is none (iClone's bones each along their own +Y, a lying
figure, a rig facing -Z): :class:`RestChange` re-expresses a skeleton and its motions about a canonical
T-pose (Y up, facing +Z, left on +X, legs straight down, arms level) with every joint position unchanged.

With ``A_j`` the world rotation of joint ``j`` in the canonical pose, the new skeleton's offsets are
``A_parent o_j`` and a motion's local rotations ``A_parent r_j A_j^-1`` (root: ``r_0 A_0^-1``), so its global
rotations are ``G_j A_j^-1``: the identity in the canonical pose. :meth:`RestChange.backward` undoes it exactly.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from physaug import rotations as R
from physaug.tree_fk import tree_fk
from physaug.types import Motion, Skeleton

#: (proximal keypoint, distal keypoint, direction): the segments posed in this order along the default body's
#: directions (:func:`physaug.humanoid.anthropometry.default_keypoints`, a T-pose facing +Z with left on +X; the
#: tests check the two agree). The chest keeps the start pose's angles to the neck and the clavicles: turning it
#: would tilt the shoulders, and the default body's clavicles are no rig's.
_FOOT = (0.033615, -0.336146, 0.94121)
_SEGMENTS = (("abdomen", "chest", (0, 1, 0)), ("neck", "head_top", (0, 1, 0)),
             ("shoulder_l", "elbow_l", (1, 0, 0)), ("elbow_l", "wrist_l", (1, 0, 0)),
             ("wrist_l", "hand_end_l", (1, 0, 0)),
             ("shoulder_r", "elbow_r", (-1, 0, 0)), ("elbow_r", "wrist_r", (-1, 0, 0)),
             ("wrist_r", "hand_end_r", (-1, 0, 0)),
             ("hip_l", "knee_l", (0, -1, 0)), ("knee_l", "ankle_l", (0, -1, 0)), ("ankle_l", "toe_l", _FOOT),
             ("toe_l", "toe_end_l", (0, 0, 1)),
             ("hip_r", "knee_r", (0, -1, 0)), ("knee_r", "ankle_r", (0, -1, 0)),
             ("ankle_r", "toe_r", (-_FOOT[0], _FOOT[1], _FOOT[2])), ("toe_r", "toe_end_r", (0, 0, 1)))
_TOL_DEG = 35.0


def is_standing(kp: Mapping[str, np.ndarray]) -> bool:
    """Whether rest keypoints stand as the humanoid does: upright (spine within 35 degrees of +Y, legs of -Y),
    left on +X and the feet pointing +Z."""
    def ang(v, d):
        n = np.linalg.norm(v)
        return 180.0 if n < 1e-9 else float(np.degrees(np.arccos(np.clip(np.dot(v, d) / n, -1, 1))))

    up, down = np.array([0.0, 1, 0]), np.array([0.0, -1, 0])
    ok = ang(kp["neck"] - kp["pelvis"], up) < _TOL_DEG
    ok &= ang((kp["hip_l"] - kp["hip_r"]) * [1, 0, 1], np.array([1.0, 0, 0])) < _TOL_DEG
    for s in "lr":
        ok &= ang(kp[f"ankle_{s}"] - kp[f"hip_{s}"], down) < _TOL_DEG
        f = (kp[f"toe_{s}"] - kp[f"ankle_{s}"]) * [1, 0, 1]
        ok &= np.linalg.norm(f) < 1e-6 or ang(f, np.array([0.0, 0, 1])) < 60.0
    return bool(ok)


@dataclass(frozen=True, eq=False)
class RestChange:
    """The canonical rest of a skeleton (see the module doc). ``A``: ``[J, 4]`` world rotations of the joints
    in the canonical pose; ``skeleton``: the re-rested skeleton (same names, tree and rotation orders)."""

    source: Skeleton
    skeleton: Skeleton
    A: np.ndarray

    def forward(self, motion: Motion) -> Motion:
        """``motion`` (on the source skeleton) on the re-rested skeleton; same joint positions."""
        par = np.array(self.source.parents)
        q = np.array(motion.rotations)
        out = np.empty_like(q)
        out[:, 0] = R.mul(q[:, 0], R.conj(self.A[0]))
        out[:, 1:] = R.mul(R.mul(self.A[par[1:]], q[:, 1:]), R.conj(self.A[1:]))
        return motion.replace(skeleton=self.skeleton, rotations=R.normalize(out))

    def backward(self, motion: Motion) -> Motion:
        """A motion on the re-rested skeleton back on the source skeleton."""
        par = np.array(self.source.parents)
        q = np.array(motion.rotations)
        out = np.empty_like(q)
        out[:, 0] = R.mul(q[:, 0], self.A[0])
        out[:, 1:] = R.mul(R.mul(R.conj(self.A[par[1:]]), q[:, 1:]), self.A[1:])
        out = np.where(out[..., :1] < 0, -out, out)
        return motion.replace(skeleton=self.source, rotations=R.normalize(out))


def _globals(sk: Skeleton, local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p, g = tree_fk(sk.parents, sk.offsets, local[None])
    return p[0], g[0]


def canonical_rest(sk: Skeleton, kp_joint: Mapping[str, str], start: np.ndarray | None = None) -> RestChange:
    """The skeleton posed into the canonical T-pose from ``start`` (``[J, 4]`` local rotations of a natural
    pose; default the rest), segment by segment along the default body's directions (:data:`_SEGMENTS`)."""
    J = sk.n_joints
    idx = {k: sk.index(v) for k, v in kp_joint.items()}
    local = R.identity((J,)) if start is None else R.normalize(np.array(start, dtype=float))
    # the figure's frame in the start pose: left from the hips (kept level), up along the spine
    p, g = _globals(sk, local)
    lat = p[idx["hip_l"]] - p[idx["hip_r"]]
    if np.linalg.norm(lat) < 1e-9:
        lat = p[idx["shoulder_l"]] - p[idx["shoulder_r"]]
    lat /= max(np.linalg.norm(lat), 1e-12)
    up = p[idx["neck"]] - p[idx["pelvis"]]
    up -= np.dot(up, lat) * lat
    up /= max(np.linalg.norm(up), 1e-12)
    M = np.stack([lat, up, np.cross(lat, up)])  # rows: figure axes -> world X, Y, Z
    local[0] = R.mul(R.from_matrix(M), local[0])
    for a, b, d in _SEGMENTS:
        ja, jb = idx[a], idx[b]
        if ja == jb:
            continue
        p, g = _globals(sk, local)
        v = p[jb] - p[ja]
        if np.linalg.norm(v) < 1e-6:
            continue
        delta = R.between_vectors(v, np.asarray(d, dtype=float))
        gp = g[sk.parents[ja]] if sk.parents[ja] >= 0 else R.identity()
        local[ja] = R.normalize(R.mul(R.mul(R.conj(gp), R.mul(delta, gp)), local[ja]))
    _, A = _globals(sk, local)
    par = np.array(sk.parents)
    off = np.array(sk.offsets)
    off[1:] = R.apply(A[par[1:]], off[1:])
    meta = {k: v for k, v in sk.meta.items() if k != "pose_hint"}  # its rest is the standing pose
    new = Skeleton(sk.joint_names, sk.parents, off, sk.rot_orders, name=sk.name, meta=meta)
    return RestChange(source=sk, skeleton=new, A=A)
