"""The learning representation of the CVAE: fixed-length windows of per-frame features.

Per frame ``t`` (at ``spec.fps``, default 30 Hz), in this order:

=============  ====  ==========================================================
``root_vel``   2     root velocity (m/s) on the ground plane, in the heading frame
                     of frame ``t``: ``Ry(-h_t) (p_{t+1} - p_t) * fps`` (x, z)
``yaw_rate``   1     heading change (rad/s): ``wrap(h_{t+1} - h_t) * fps``
``height``     1     root height (m, the Y coordinate)
``rot6d``      6 K   per modelled joint, the first two columns of its rotation
                     matrix (Zhou et al. 2019); the root's rotation has its
                     heading removed (``Ry(-h_t) q_root``); the others are local.
=============  ====  ==========================================================

The last frame repeats the velocities of the one before. Heading ``h`` is
:func:`physaug.kinematics.heading` (about +Y, 0 = facing +Z).

Modelled joints are the joints with degrees of freedom (end sites and other
fixed joints are left at identity). Decoding turns 6-D back into rotations by
Gram-Schmidt and integrates the root from a start position and heading. Joints
with fewer than 3 dofs (HDM05 knees ``ltibia``: ``rx``) are modelled with a full
6-D rotation; :func:`decode` projects them onto the joint's dofs by default
(``project_dofs=True``, the same projection the AMC writer makes) and
:func:`dof_projection_error` measures the angle that removes.

Windows: a clip longer than the window is cropped; a shorter one is padded by
holding its first and last pose (zero velocity), see :func:`crop_or_pad`.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Sequence

import numpy as np

from physaug import rotations as R
from physaug.errors import ValidationError
from physaug.types import Motion, Skeleton

N_ROOT = 4  #: root_vel (2) + yaw_rate (1) + height (1)


@dataclass(frozen=True)
class ReprSpec:
    """What a window holds: modelled joints, frame rate and window length."""

    joint_names: tuple[str, ...]
    fps: float = 30.0
    length: int = 96

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def n_features(self) -> int:
        return N_ROOT + 6 * self.n_joints

    def slices(self) -> dict[str, slice]:
        return {"root_vel": slice(0, 2), "yaw_rate": slice(2, 3), "height": slice(3, 4),
                "rot6d": slice(4, self.n_features)}

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["joint_names"] = list(self.joint_names)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "ReprSpec":
        return cls(tuple(d["joint_names"]), float(d["fps"]), int(d["length"]))

    @classmethod
    def for_skeleton(cls, skeleton: Skeleton, fps: float = 30.0, length: int = 96) -> "ReprSpec":
        """The joints of ``skeleton`` that have dofs (the root first)."""
        names = [skeleton.joint_names[0]] + [n for j, n in enumerate(skeleton.joint_names)
                                             if j > 0 and skeleton.rot_orders[j]]
        return cls(tuple(names), float(fps), int(length))

    def indices(self, skeleton: Skeleton) -> np.ndarray:
        """Indices of the modelled joints in ``skeleton`` (raises naming a missing joint)."""
        try:
            return np.array([skeleton.index(n) for n in self.joint_names], dtype=int)
        except KeyError as e:
            raise ValidationError(f"skeleton {skeleton.name!r} lacks a modelled joint: {e.args[0]}") from None


# ---------------------------------------------------------------------------
# 6-D rotations
# ---------------------------------------------------------------------------
def quat_to_6d(q: np.ndarray) -> np.ndarray:
    """``[..., 6]``: first two columns of the rotation matrix, column-major ``(c0, c1)``."""
    m = R.to_matrix(q)
    return np.concatenate([m[..., :, 0], m[..., :, 1]], axis=-1)


def matrix_from_6d(d6: np.ndarray) -> np.ndarray:
    """``[..., 3, 3]`` rotation matrices from 6-D by Gram-Schmidt (Zhou et al. 2019)."""
    d6 = np.asarray(d6, dtype=np.float64)
    a1, a2 = d6[..., :3], d6[..., 3:6]
    b1 = a1 / np.maximum(np.linalg.norm(a1, axis=-1, keepdims=True), 1e-12)
    a2 = a2 - np.sum(b1 * a2, axis=-1, keepdims=True) * b1
    b2 = a2 / np.maximum(np.linalg.norm(a2, axis=-1, keepdims=True), 1e-12)
    b3 = np.cross(b1, b2)
    return np.stack([b1, b2, b3], axis=-1)


def quat_from_6d(d6: np.ndarray) -> np.ndarray:
    return R.from_matrix(matrix_from_6d(d6))


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _heading_q(h: np.ndarray) -> np.ndarray:
    return R.from_axis_angle(np.array([0.0, 1.0, 0.0]), h)


# ---------------------------------------------------------------------------
# encode / decode
# ---------------------------------------------------------------------------
def encode(motion: Motion, spec: ReprSpec, *, resample: bool = True) -> np.ndarray:
    """``[T, F]`` features of every frame of ``motion`` (resampled to ``spec.fps`` first)."""
    from physaug.kinematics.fk import heading, resample as _resample

    m = _resample(motion, spec.fps) if resample and abs(motion.fps - spec.fps) > 1e-9 else motion
    idx = spec.indices(m.skeleton)
    rot = m.rotations[:, idx]  # [T, K, 4]
    T = m.n_frames
    h = heading(m.skeleton, rot[:, 0])
    rot = rot.copy()
    rot[:, 0] = R.mul(_heading_q(-h), rot[:, 0])
    root = m.root_pos
    vel = np.zeros((T, 3))
    yaw = np.zeros(T)
    if T >= 2:
        d = root[1:] - root[:-1]
        d[:, 1] = 0.0
        vel[:-1] = R.apply(_heading_q(-h[:-1]), d) * m.fps
        yaw[:-1] = _wrap(h[1:] - h[:-1]) * m.fps
        vel[-1], yaw[-1] = vel[-2], yaw[-2]
    feats = np.concatenate([vel[:, [0, 2]], yaw[:, None], root[:, 1:2], quat_to_6d(rot).reshape(T, -1)], axis=1)
    return feats


def decode(features: np.ndarray, spec: ReprSpec, skeleton: Skeleton, *, start_xz: Sequence[float] = (0.0, 0.0),
           start_heading: float = 0.0, project_dofs: bool = True, label: str | None = None,
           actor: str | None = None, meta: dict[str, Any] | None = None) -> Motion:
    """A Motion at ``spec.fps`` on ``skeleton`` from features ``[T, F]``.

    The root starts at ``start_xz`` (ground-plane x, z) facing ``start_heading``;
    joints not in ``spec`` get identity. ``project_dofs`` projects every joint
    onto its skeleton dofs (exact for joints with 3 dofs)."""
    f = np.asarray(features, dtype=np.float64)
    if f.ndim != 2 or f.shape[1] != spec.n_features:
        raise ValidationError(f"decode: features shape {f.shape}, expected (T, {spec.n_features})")
    T = f.shape[0]
    sl = spec.slices()
    vel = f[:, sl["root_vel"]]
    yaw = f[:, 2]
    dt = 1.0 / spec.fps
    h = start_heading + np.concatenate([[0.0], np.cumsum(yaw[:-1] * dt)])
    d = np.zeros((T, 3))
    d[:, 0], d[:, 2] = vel[:, 0], vel[:, 1]
    step = R.apply(_heading_q(h), d) * dt
    root = np.zeros((T, 3))
    root[:, 0] = start_xz[0]
    root[:, 2] = start_xz[1]
    root[1:] += np.cumsum(step[:-1], axis=0)
    root[:, 1] = f[:, 3]
    q = quat_from_6d(f[:, sl["rot6d"]].reshape(T, spec.n_joints, 6))
    q[:, 0] = R.mul(_heading_q(h), q[:, 0])
    rotations = R.identity((T, skeleton.n_joints))
    rotations[:, spec.indices(skeleton)] = q
    if project_dofs:
        rotations = project_to_dofs(skeleton, rotations)
    return Motion(skeleton, spec.fps, root, rotations, label=label, actor=actor, meta=dict(meta or {}))


def project_to_dofs(skeleton: Skeleton, rotations: np.ndarray) -> np.ndarray:
    """``rotations [T, J, 4]`` projected onto each joint's dofs.

    Joints with 3 dofs are unchanged; joints with none become identity. A joint
    with 1 or 2 dofs: the rotation (in its ``axes`` frame) is decomposed as Euler
    angles with the missing axes last, in both Euler branches (``(a, b, c)`` and
    ``(a + pi, pi - b, c + pi)``); the missing angles are dropped and the branch
    whose result is closer to the input is kept. (Taking only the principal
    branch, as ``io.asfamc.local_to_dofs`` does, flips joints whose middle angle
    exceeds 90 degrees, e.g. HDM05 ``rfoot`` with ``rx`` near -200.)"""
    out = np.array(rotations, dtype=np.float64, copy=True)
    T = out.shape[0]
    for j, o in enumerate(skeleton.rot_orders):
        if len(o) == 3:
            continue
        if not o:
            out[:, j] = R.identity((T,))
            continue
        c = skeleton.axes[j]
        m = R.mul(R.mul(R.conj(c), out[:, j]), c)
        full = o + "".join(a for a in "xyz" if a not in o)
        e = R.to_euler(m, full)
        alt = np.stack([e[:, 0] + np.pi, np.pi - e[:, 1], e[:, 2] + np.pi], axis=-1)
        cands = [R.from_euler(_wrap(b[:, :len(o)]), o) for b in (e, alt)]
        err = [R.angle_between(q, m) for q in cands]
        best = np.where((err[1] < err[0] - 1e-12)[:, None], cands[1], cands[0])
        out[:, j] = R.mul(R.mul(c, best), R.conj(c))
    return out


def dof_projection_error(skeleton: Skeleton, rotations: np.ndarray) -> dict[str, float]:
    """Angle (rad) removed by :func:`project_to_dofs` over joints with 1 or 2 dofs: mean, p95, max."""
    joints = [j for j, o in enumerate(skeleton.rot_orders) if 0 < len(o) < 3]
    if not joints:
        return {"mean": 0.0, "p95": 0.0, "max": 0.0}
    proj = project_to_dofs(skeleton, rotations)
    a = R.angle_between(np.asarray(rotations)[:, joints], proj[:, joints]).ravel()
    return {"mean": float(a.mean()), "p95": float(np.percentile(a, 95)), "max": float(a.max())}


# ---------------------------------------------------------------------------
# windows and normalisation
# ---------------------------------------------------------------------------
def crop_or_pad(features: np.ndarray, length: int, rng: np.random.Generator | None = None,
                start: int | None = None) -> np.ndarray:
    """A window ``[length, F]`` of ``features [T, F]``.

    ``T >= length``: frames ``start : start + length`` (random start with ``rng``,
    else centred). ``T < length``: the clip placed at offset ``start`` (random
    with ``rng``, else centred), the first pose held before it and the last after,
    with zero root and yaw velocity in the held frames."""
    f = np.asarray(features)
    T = f.shape[0]
    if T >= length:
        s = start if start is not None else (int(rng.integers(0, T - length + 1)) if rng is not None
                                             else (T - length) // 2)
        return f[s:s + length].copy()
    pad = length - T
    s = start if start is not None else (int(rng.integers(0, pad + 1)) if rng is not None else pad // 2)
    before = np.repeat(f[:1], s, axis=0)
    after = np.repeat(f[-1:], pad - s, axis=0)
    before[:, :3] = 0.0
    after[:, :3] = 0.0
    out = np.concatenate([before, f, after], axis=0)
    if pad - s > 0:
        out[T + s - 1, :3] = 0.0  # the last real frame's velocity repeats the one before; it now stands
    return out


def sliding_windows(features: np.ndarray, length: int, stride: int | None = None) -> np.ndarray:
    """``[N, length, F]`` windows covering a clip (a short clip: one centred, padded window)."""
    f = np.asarray(features)
    T = f.shape[0]
    if T <= length:
        return crop_or_pad(f, length)[None]
    stride = stride or max(1, length // 2)
    starts = list(range(0, T - length + 1, stride))
    if starts[-1] != T - length:
        starts.append(T - length)
    return np.stack([f[s:s + length] for s in starts])


@dataclass
class Normalizer:
    """Per-feature mean and standard deviation (std floored at ``eps``)."""

    mean: np.ndarray
    std: np.ndarray
    eps: float = field(default=1e-2)

    @classmethod
    def fit(cls, arrays: Sequence[np.ndarray], eps: float = 1e-2) -> "Normalizer":
        x = np.concatenate([np.asarray(a).reshape(-1, np.shape(a)[-1]) for a in arrays], axis=0)
        return cls(x.mean(0), np.maximum(x.std(0), eps), eps)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x) - self.mean) / self.std

    def inverse(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x) * self.std + self.mean

    def to_dict(self) -> dict[str, Any]:
        return {"mean": self.mean.tolist(), "std": self.std.tolist(), "eps": self.eps}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Normalizer":
        return cls(np.asarray(d["mean"], dtype=np.float64), np.asarray(d["std"], dtype=np.float64), float(d["eps"]))
