"""The decoder's output put on the manifold that encoded motions lie on, differentiably (torch).

Encoded real motions have exactly orthonormal 6-D columns, and a joint with 1 or 2
dofs (HDM05 knees ``x``, ankles ``zx``) has rotations inside its dof subspace. The
decoder's raw output does not: its 6-D columns are off unit length by a few per
cent, its knees turn a little about the missing axes, and its root rotation, whose
heading the encoding removes, keeps a little. :func:`decode` removes that
(Gram-Schmidt, then :func:`representation.project_to_dofs`), so a sampled
motion never shows it, but a discriminator that sees the raw output can tell
generated from real by it alone. :class:`FeatureProjector` makes the same
projection in torch, so that the discriminators judge the motion the sampler
will output (``adv_project``, docs/cvae.md).

The dof projection follows :func:`representation.project_to_dofs`: in the joint's
``axes`` frame, Euler angles in the order of its dofs followed by the missing
axes; the missing angles are dropped; of the two Euler branches the one whose
result is closer to the input is kept (the choice carries no gradient).
"""
from __future__ import annotations

import numpy as np

from physaug import rotations as R
from physaug.kinematics.fk import rest_forward
from physaug.types import Skeleton

_AXIS = {"x": 0, "y": 1, "z": 2}


def _axis_matrix(torch, axis: str, angle):
    c, s = torch.cos(angle), torch.sin(angle)
    o, z = torch.ones_like(angle), torch.zeros_like(angle)
    if axis == "x":
        rows = [[o, z, z], [z, c, -s], [z, s, c]]
    elif axis == "y":
        rows = [[c, z, s], [z, o, z], [-s, z, c]]
    else:
        rows = [[c, -s, z], [s, c, z], [z, z, o]]
    return torch.stack([torch.stack(r, dim=-1) for r in rows], dim=-2)


def _euler(torch, m, order: str):
    """``[..., 3]`` Euler angles of matrices ``m`` in product ``order`` (as :func:`rotations.to_euler`)."""
    i, j, k = (_AXIS[c] for c in order)
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    sb = torch.clamp(sign * m[..., i, k], -1.0 + 1e-7, 1.0 - 1e-7)
    b = torch.asin(sb)
    a = torch.atan2(-sign * m[..., j, k], m[..., k, k])
    c = torch.atan2(-sign * m[..., i, j], m[..., i, i])
    return torch.stack([a, b, c], dim=-1)


def _compose(torch, angles, order: str):
    out = None
    for n, ax in enumerate(order):
        r = _axis_matrix(torch, ax, angles[..., n])
        out = r if out is None else out @ r
    return out


def gram_schmidt(torch, d6):
    """``[..., 3, 3]`` rotation matrices (columns b1, b2, b3) from 6-D ``[..., 6]``."""
    a1, a2 = d6[..., :3], d6[..., 3:6]
    b1 = a1 / torch.clamp(torch.linalg.vector_norm(a1, dim=-1, keepdim=True), min=1e-8)
    a2 = a2 - (b1 * a2).sum(-1, keepdim=True) * b1
    b2 = a2 / torch.clamp(torch.linalg.vector_norm(a2, dim=-1, keepdim=True), min=1e-8)
    b3 = torch.linalg.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-1)


class FeatureProjector:
    """``project(x)``: normalised features ``[B, T, F]`` -> the same features of the motion :func:`decode` makes.

    Built from the representation's ``spec``, the ``skeleton`` whose dofs the
    joints have and the training ``normalizer``. The root's height passes unchanged;
    its velocity and yaw rate take up the heading removed from its rotation."""

    def __init__(self, spec, skeleton: Skeleton, normalizer, project_dofs: bool = True):
        import torch

        self.torch = torch
        self.n_joints = spec.n_joints
        self.mean = torch.as_tensor(np.asarray(normalizer.mean), dtype=torch.float32)
        self.std = torch.as_tensor(np.asarray(normalizer.std), dtype=torch.float32)
        idx = spec.indices(skeleton)
        self.partial: list[tuple[int, str, str]] = []  # (joint in the window, dof order, full Euler order)
        axes = []
        for k, j in enumerate(idx):
            o = skeleton.rot_orders[j]
            if project_dofs and 0 < len(o) < 3:
                self.partial.append((k, o, o + "".join(a for a in "xyz" if a not in o)))
                axes.append(R.to_matrix(skeleton.axes[j]))
        self.axes = torch.as_tensor(np.array(axes), dtype=torch.float32) if axes else None
        self.forward = torch.as_tensor(rest_forward(skeleton), dtype=torch.float32)
        self.fps = float(spec.fps)

    def __call__(self, x):
        torch = self.torch
        B, T, F = x.shape
        f = x * self.std + self.mean
        root, d6 = f[..., :4], f[..., 4:].reshape(B, T, self.n_joints, 6)
        m = gram_schmidt(torch, d6)  # [B, T, K, 3, 3]
        if self.partial:
            cols = [m[:, :, k] for k in range(self.n_joints)]
            for n, (k, o, full) in enumerate(self.partial):
                c = self.axes[n]
                local = c.transpose(-1, -2) @ cols[k] @ c
                e = _euler(torch, local, full)
                alt = torch.stack([e[..., 0] + np.pi, np.pi - e[..., 1], e[..., 2] + np.pi], dim=-1)
                cands = [_compose(torch, b[..., :len(o)], o) for b in (e, alt)]
                with torch.no_grad():  # the closer branch (Frobenius distance orders angles the same way)
                    err = [((q - local) ** 2).sum((-1, -2)) for q in cands]
                    pick = (err[1] < err[0] - 1e-9)[..., None, None]
                best = torch.where(pick, cands[1], cands[0])
                cols[k] = c @ best @ c.transpose(-1, -2)
            m = torch.stack(cols, dim=2)
        root, m0 = self._remove_heading(root, m[:, :, 0])
        m = torch.cat([m0[:, :, None], m[:, :, 1:]], dim=2)
        d6p = torch.cat([m[..., :, 0], m[..., :, 1]], dim=-1).reshape(B, T, -1)
        return (torch.cat([root, d6p], dim=-1) - self.mean) / self.std

    def _remove_heading(self, root, m0):
        """An encoded root rotation has no heading; a decoded one may have some, ``d``, which
        encoding the decoded motion moves into the root channels (velocity turned by ``-d``,
        yaw rate plus the change of ``d``). The last frame's channels are turned but not repeated from
        the one before as ``encode`` does at a clip's end: a window cut from inside a clip does not repeat them."""
        torch = self.torch
        f = m0 @ self.forward
        d = torch.atan2(f[..., 0], f[..., 2])  # [B, T]
        c, s = torch.cos(d), torch.sin(d)
        o, z = torch.ones_like(d), torch.zeros_like(d)
        ry_inv = torch.stack([torch.stack(r, dim=-1) for r in ([c, z, -s], [z, o, z], [s, z, c])], dim=-2)
        m0 = ry_inv @ m0
        vx, vz = root[..., 0], root[..., 1]
        vx, vz = c * vx - s * vz, s * vx + c * vz
        step = root[..., 2] / self.fps
        step = torch.cat([step[:, :-1] + d[:, 1:] - d[:, :-1], step[:, -1:]], dim=1)
        yaw = torch.remainder(step + np.pi, 2 * np.pi) - np.pi
        yaw = yaw * self.fps
        vel = torch.stack([vx, vz, yaw], dim=-1)
        return torch.cat([vel, root[..., 3:4]], dim=-1), m0


__all__ = ("FeatureProjector", "gram_schmidt")
