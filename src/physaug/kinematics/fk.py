"""Forward kinematics and the kinematic operations built on it.

All functions are pure and batched over leading axes (``[B, T, ...]`` or
``[T, ...]``): there is no Python loop over frames, only over joints.
"""
from __future__ import annotations

import numpy as np

from physaug import rotations as R
from physaug.conventions import UP_AXIS
from physaug.tree_fk import _CHUNK, tree_fk
from physaug.types import Motion, Skeleton


def fk(skeleton: Skeleton, rotations: np.ndarray, root_pos: np.ndarray | None = None,
       *, chunk: int = _CHUNK, backend: str = "auto") -> tuple[np.ndarray, np.ndarray]:
    """Global joint positions and rotations (:func:`physaug.tree_fk.tree_fk` on the skeleton's tree).

    Args:
        skeleton: the skeleton (``J`` joints).
        rotations: ``[..., J, 4]`` local rotations (wxyz).
        root_pos: ``[..., 3]`` root positions in metres; default: the root's rest offset.

        backend: ``"auto"`` (compiled kernel when numba is there), ``"numba"`` or
            ``"numpy"`` (a loop over joints only, vectorised over frames).

    Returns:
        ``(positions [..., J, 3], global_rotations [..., J, 4])``.
    """
    return tree_fk(skeleton.parents, skeleton.offsets, rotations, root_pos, chunk=chunk, backend=backend)


def fk_reference(skeleton: Skeleton, rotations: np.ndarray, root_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Slow, obviously-correct FK with 4x4 homogeneous matrices (the test oracle)."""
    rotations = np.asarray(rotations, dtype=np.float64)
    lead = rotations.shape[:-2]
    J = skeleton.n_joints
    q = rotations.reshape(-1, J, 4)
    rp = np.asarray(root_pos, dtype=np.float64).reshape(-1, 3)
    out_p = np.zeros((q.shape[0], J, 3))
    out_q = np.zeros((q.shape[0], J, 4))
    for n in range(q.shape[0]):
        M = [None] * J
        for j in range(J):
            T = np.eye(4)
            T[:3, :3] = R.to_matrix(q[n, j])
            T[:3, 3] = rp[n] if j == 0 else skeleton.offsets[j]
            M[j] = T if j == 0 else M[skeleton.parents[j]] @ T
            out_p[n, j] = M[j][:3, 3]
            out_q[n, j] = R.from_matrix(M[j][:3, :3])
    return out_p.reshape(lead + (J, 3)), out_q.reshape(lead + (J, 4))


def rest_positions(skeleton: Skeleton) -> np.ndarray:
    """``[J, 3]`` joint positions of the rest pose."""
    return fk(skeleton, R.identity((skeleton.n_joints,)))[0]


def motion_fk(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """``(positions [T, J, 3], global rotations [T, J, 4])`` of a Motion."""
    return fk(motion.skeleton, motion.rotations, motion.root_pos)


# ---------------------------------------------------------------------------
# resampling
# ---------------------------------------------------------------------------
def resample(motion: Motion, fps: float) -> Motion:
    """The motion at a new frame rate: linear for the root, slerp for rotations.

    New frames sit at ``t_k = k / fps`` for ``k = 0 .. floor(duration * fps)``,
    so 120 -> 30 Hz keeps every 4th frame exactly.
    """
    fps = float(fps)
    if fps <= 0:
        raise ValueError(f"resample: fps must be positive, got {fps}")
    n_new = int(np.floor(motion.duration * fps + 1e-9)) + 1
    t = np.arange(n_new) * (motion.fps / fps)  # in source-frame units
    i0 = np.clip(np.floor(t + 1e-9).astype(int), 0, motion.n_frames - 1)
    i1 = np.minimum(i0 + 1, motion.n_frames - 1)
    a = np.clip(t - i0, 0.0, 1.0)
    a = np.where(a < 1e-9, 0.0, a)
    root = motion.root_pos[i0] * (1 - a)[:, None] + motion.root_pos[i1] * a[:, None]
    rot = R.slerp(motion.rotations[i0], motion.rotations[i1], np.broadcast_to(a[:, None], (n_new, motion.skeleton.n_joints)))
    return motion.replace(fps=fps, root_pos=root, rotations=rot)


# ---------------------------------------------------------------------------
# heading and canonical frames
# ---------------------------------------------------------------------------
_LEFT_RIGHT = [("lfemur", "rfemur"), ("LeftUpLeg", "RightUpLeg"), ("CC_Base_L_Thigh", "CC_Base_R_Thigh"),
               ("lhipjoint", "rhipjoint"), ("LHipJoint", "RHipJoint")]


def rest_forward(skeleton: Skeleton) -> np.ndarray:
    """Unit forward direction ``[3]`` of the rest pose in the root frame.

    From the hips when the skeleton names them (forward = left-to-right hip
    vector crossed with up, in a right-handed Y-up frame); else +Z."""
    p = rest_positions(skeleton)
    names = set(skeleton.joint_names)
    for left, right in _LEFT_RIGHT:
        if left in names and right in names:
            lat = p[skeleton.index(left)] - p[skeleton.index(right)]
            lat[UP_AXIS] = 0.0
            if np.linalg.norm(lat) > 1e-6:
                f = np.cross(lat, np.eye(3)[UP_AXIS])
                return f / np.linalg.norm(f)
    return np.array([0.0, 0.0, 1.0])


def heading(skeleton: Skeleton, root_rot: np.ndarray) -> np.ndarray:
    """``[...]`` heading angles (rad about +Y, 0 = facing +Z) from root rotations ``[..., 4]``."""
    f = R.apply(root_rot, np.broadcast_to(rest_forward(skeleton), np.shape(root_rot)[:-1] + (3,)))
    return np.arctan2(f[..., 0], f[..., 2])


def heading_quat(angle: np.ndarray) -> np.ndarray:
    """``[..., 4]`` rotations about +Y by ``angle [...]``."""
    return R.from_axis_angle(np.array([0.0, 1.0, 0.0]), angle)


def canonicalize(skeleton: Skeleton, positions: np.ndarray, root_rot: np.ndarray, *, per_frame: bool = True) -> np.ndarray:
    """Heading-aligned, root-relative joint positions.

    Args:
        positions: ``[..., T, J, 3]`` global joint positions.
        root_rot: ``[..., T, 4]`` global root rotations.
        per_frame: if True each frame is expressed in its own heading frame
            (root over the origin, facing +Z); else every frame uses the
            first frame's root position and heading (trajectory kept).

    Returns:
        ``[..., T, J, 3]``; the vertical coordinate is unchanged.
    """
    positions = np.asarray(positions, dtype=np.float64)
    h = heading(skeleton, root_rot)
    origin = positions[..., :, 0:1, :].copy()
    if not per_frame:
        h = np.broadcast_to(h[..., :1], h.shape)
        origin = np.broadcast_to(origin[..., :1, :, :], origin.shape).copy()
    origin[..., UP_AXIS] = 0.0
    inv = heading_quat(-h)[..., None, :]
    return R.apply(np.broadcast_to(inv, positions.shape[:-1] + (4,)), positions - origin)


# ---------------------------------------------------------------------------
# velocities
# ---------------------------------------------------------------------------
def linear_velocity(positions: np.ndarray, fps: float) -> np.ndarray:
    """``[..., T, J, 3]`` m/s by central differences over the time axis (-3)."""
    positions = np.asarray(positions, dtype=np.float64)
    if positions.shape[-3] < 2:
        return np.zeros_like(positions)
    return np.gradient(positions, axis=-3) * fps


def angular_velocity(rotations: np.ndarray, fps: float) -> np.ndarray:
    """``[..., T, J, 3]`` rad/s of rotations ``[..., T, J, 4]``, in the frame they are given in.

    ``w_t = log(q_{t+1} * conj(q_t)) * fps`` (forward differences, the last
    frame repeats the one before)."""
    q = np.asarray(rotations, dtype=np.float64)
    if q.shape[-3] < 2:
        return np.zeros(q.shape[:-1] + (3,))
    d = R.mul(q[..., 1:, :, :], R.conj(q[..., :-1, :, :]))
    w = R.to_rotvec(d) * fps
    return np.concatenate([w, w[..., -1:, :, :]], axis=-3)


def floor_height(positions: np.ndarray, q: float = 1.0) -> float:
    """Floor estimate: the ``q``-th percentile of each frame's lowest joint height."""
    low = np.asarray(positions)[..., UP_AXIS].min(axis=-1)
    return float(np.percentile(low, q))
