"""Motion debiasing (Maeda & Ukita, MotionAug, CVPR 2022, Sec. 3.3): undo the physics corrector's own bias.

Physics correction moves every motion, a recorded one too: the humanoid's root drifts, its feet sit
flatter, its pelvis tilts. Correcting the real take a motion was made from measures that bias (a
:class:`Bias`: the take and its correction); a corrected augmented motion is then offset by the bias
of its source take, frame by frame on *normalised time* ``u = k / (N - 1)`` of the motion's ``N``
frames:

* ``"linear"`` (:func:`debias_linear`): root position ``p += p_orig(u) - p_phys(u)`` and every
  joint rotation ``R <- (R_orig(u) R_phys(u)^-1) R`` (root orientation included).
* ``"nn"`` (:func:`fit_nn_debiaser`, :func:`debias_nn`): a small per-frame network, trained on the
  (physics -> original) frames of the real takes, maps a corrected pose (and its normalised time) to
  the root offset (in the heading frame) and a rotation offset per joint, applied as above.

The bias is read over the span both the take and its correction cover (a correction that fell
stops early): ``u`` in ``[0, 1]`` maps to the time ``u * min(duration_orig, duration_phys)`` of each,
linear in the root and slerp in the rotations. The debiased motion keeps the input's skeleton,
frame rate and length. Debiasing the correction of a take with the take's own bias returns the take.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from physaug import rotations as R
from physaug.errors import ValidationError
from physaug.types import Motion

DEBIASERS = ("none", "linear", "nn")


@dataclass(frozen=True)
class Bias:
    """One source take's physics bias: the recorded take and its physics correction (same joints)."""

    original: Motion
    corrected: Motion
    source: str  #: the take's name (file stem)

    def __post_init__(self) -> None:
        jo, jc = self.original.skeleton.n_joints, self.corrected.skeleton.n_joints
        if jo != jc or self.original.skeleton.joint_names != self.corrected.skeleton.joint_names:
            raise ValidationError(f"bias of {self.source}: the take has {jo} joints, its correction {jc} "
                                  "(or other joint names)")

    @property
    def span(self) -> float:
        """Seconds both the take and its correction cover."""
        return min(self.original.duration, self.corrected.duration)


def normalised_times(n_frames: int) -> np.ndarray:
    """``[N]`` normalised times ``k / (N - 1)`` (``[0.]`` for one frame)."""
    if n_frames < 1:
        raise ValidationError(f"debias: a motion needs frames, got {n_frames}")
    return np.zeros(1) if n_frames == 1 else np.arange(n_frames) / (n_frames - 1)


def sample_at(motion: Motion, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Root ``[N, 3]`` (linear) and rotations ``[N, J, 4]`` (slerp) of ``motion`` at times ``t [N]`` (s),
    clamped to its first and last frame."""
    f = np.clip(np.asarray(t, dtype=np.float64) * motion.fps, 0.0, motion.n_frames - 1)
    i0 = np.floor(f).astype(np.int64)
    i1 = np.minimum(i0 + 1, motion.n_frames - 1)
    w = f - i0
    root = motion.root_pos[i0] * (1.0 - w)[:, None] + motion.root_pos[i1] * w[:, None]
    ww = np.broadcast_to(w[:, None], (len(w), motion.skeleton.n_joints))
    rot = R.slerp(motion.rotations[i0], motion.rotations[i1], ww)
    return root, rot


def bias_at(bias: Bias, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bias at normalised times ``u [N]``: root offset ``p_orig - p_phys [N, 3]`` and rotation
    offsets ``R_orig R_phys^-1 [N, J, 4]``."""
    t = np.asarray(u, dtype=np.float64) * bias.span
    po, qo = sample_at(bias.original, t)
    pp, qp = sample_at(bias.corrected, t)
    return po - pp, R.normalize(R.mul(qo, R.conj(qp)))


def _check_joints(motion: Motion, bias: Bias) -> None:
    if motion.skeleton.joint_names != bias.original.skeleton.joint_names:
        raise ValidationError(f"debias {motion.source or 'motion'}: its joints differ from those of the take "
                              f"{bias.source} whose bias it is given")


def _with_meta(motion: Motion, root: np.ndarray, rot: np.ndarray, **meta: Any) -> Motion:
    m = dict(motion.meta)
    m.update(meta)
    return motion.replace(root_pos=root, rotations=R.normalize(rot), meta=m)


def debias_linear(motion: Motion, bias: Bias) -> Motion:
    """``motion`` (a physics-corrected motion made from ``bias.source``) offset by the take's bias on
    normalised time: ``p += p_orig - p_phys``, ``R <- (R_orig R_phys^-1) R`` at every frame."""
    _check_joints(motion, bias)
    dp, dq = bias_at(bias, normalised_times(motion.n_frames))
    return _with_meta(motion, motion.root_pos + dp, R.mul(dq, motion.rotations), debias="linear",
                      debias_source=bias.source)


# ---------------------------------------------------------------------------
# the "nn" debiaser
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class NNDebiasConfig:
    """A small MLP, trained full-batch on CPU (seconds on a few takes)."""

    hidden: int = 128
    layers: int = 2
    steps: int = 600
    lr: float = 2e-3
    weight_decay: float = 1e-4
    seed: int = 0
    threads: int = 1


@dataclass
class NNDebiaser:
    """A trained "nn" debiaser: the network and its input/output standardisation."""

    net: Any  #: torch module, features -> standardised offsets
    x_mu: np.ndarray
    x_sd: np.ndarray
    y_mu: np.ndarray
    y_sd: np.ndarray
    joint_names: tuple[str, ...]
    log: dict


def _yaw(angle: np.ndarray) -> np.ndarray:
    return R.from_axis_angle(np.array([0.0, 1.0, 0.0]), angle)


def frame_features(motion: Motion) -> np.ndarray:
    """``[T, 7 + 6 J]`` per-frame inputs: normalised time, root height, root velocity in the heading
    frame (m/s), and each joint's rotation (root: with the heading removed) as the first two columns
    of its matrix."""
    from physaug.kinematics import heading

    T = motion.n_frames
    h = heading(motion.skeleton, motion.rotations[:, 0])
    vel = np.zeros((T, 3))
    if T > 1:
        vel[1:] = np.diff(motion.root_pos, axis=0) * motion.fps
        vel[0] = vel[1]
    vel_h = R.apply(_yaw(-h), vel)
    rot = motion.rotations.copy()
    rot[:, 0] = R.mul(_yaw(-h), rot[:, 0])
    m6 = R.to_matrix(rot)[..., :, :2].reshape(T, -1)
    return np.concatenate([normalised_times(T)[:, None], motion.root_pos[:, 1:2], vel_h, m6], axis=1)


def pair_targets(bias: Bias) -> tuple[np.ndarray, np.ndarray]:
    """Training frames of one take: the correction's frames over the common span as inputs ``[N, F]``
    and their offsets to the take as targets ``[N, 3 + 3 J]`` (root offset in the correction's heading
    frame, rotation offsets as rotation vectors)."""
    from physaug.kinematics import heading

    phys = bias.corrected
    n = max(1, int(np.floor(bias.span * phys.fps + 1e-9)) + 1)
    phys = phys.slice(0, n)
    u = np.arange(n) / phys.fps / bias.span if bias.span > 0 else np.zeros(n)
    po, qo = sample_at(bias.original, u * bias.span)
    x = frame_features(phys)
    x[:, 0] = u
    h = heading(phys.skeleton, phys.rotations[:, 0])
    dp = R.apply(_yaw(-h), po - phys.root_pos)
    dq = R.to_rotvec(R.mul(qo, R.conj(phys.rotations)))
    return x, np.concatenate([dp, dq.reshape(n, -1)], axis=1)


def fit_nn_debiaser(biases: Sequence[Bias], config: NNDebiasConfig | None = None) -> NNDebiaser:
    """Train the "nn" debiaser on the (correction -> take) frames of ``biases`` (seeded, deterministic)."""
    import torch
    from torch import nn

    cfg = config or NNDebiasConfig()
    if not biases:
        raise ValidationError("nn debiaser: no (take, correction) pairs to train on")
    names = biases[0].original.skeleton.joint_names
    for b in biases:
        if b.original.skeleton.joint_names != names:
            raise ValidationError(f"nn debiaser: take {b.source} has other joints than {biases[0].source}")
    xs, ys = zip(*(pair_targets(b) for b in biases))
    x, y = np.concatenate(xs), np.concatenate(ys)
    x_mu, x_sd = x.mean(0), np.maximum(x.std(0), 1e-3)
    y_mu, y_sd = y.mean(0), np.maximum(y.std(0), 1e-3)
    torch.set_num_threads(max(1, int(cfg.threads)))
    torch.manual_seed(cfg.seed)
    dims = [x.shape[1]] + [cfg.hidden] * cfg.layers
    mods: list[Any] = []
    for a, b_ in zip(dims[:-1], dims[1:]):
        mods += [nn.Linear(a, b_), nn.LeakyReLU(0.01)]
    out = nn.Linear(dims[-1], y.shape[1])
    nn.init.zeros_(out.weight)  # starts at the mean offset of the training frames
    nn.init.zeros_(out.bias)
    net = nn.Sequential(*mods, out).double()
    xt = torch.from_numpy((x - x_mu) / x_sd)
    yt = torch.from_numpy((y - y_mu) / y_sd)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    losses = []
    for step in range(cfg.steps):
        loss = (net(xt) - yt).pow(2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if step % 100 == 0 or step == cfg.steps - 1:
            losses.append(float(loss.item()))
    net.eval()
    return NNDebiaser(net, x_mu, x_sd, y_mu, y_sd, tuple(names),
                      {"frames": int(len(x)), "takes": [b.source for b in biases], "loss": losses,
                       "config": dict(cfg.__dict__)})


def debias_nn(motion: Motion, debiaser: NNDebiaser) -> Motion:
    """``motion`` (physics-corrected) offset by the network's predicted bias at every frame."""
    import torch

    from physaug.kinematics import heading

    if motion.skeleton.joint_names != debiaser.joint_names:
        raise ValidationError(f"debias {motion.source or 'motion'}: its joints differ from the nn debiaser's")
    x = (frame_features(motion) - debiaser.x_mu) / debiaser.x_sd
    with torch.no_grad():
        y = debiaser.net(torch.from_numpy(x)).numpy() * debiaser.y_sd + debiaser.y_mu
    h = heading(motion.skeleton, motion.rotations[:, 0])
    dp = R.apply(_yaw(h), y[:, :3])
    dq = R.from_rotvec(y[:, 3:].reshape(motion.n_frames, -1, 3))
    return _with_meta(motion, motion.root_pos + dp, R.mul(dq, motion.rotations), debias="nn")


def debias(motion: Motion, method: str, *, bias: Bias | None = None, debiaser: NNDebiaser | None = None) -> Motion:
    """Dispatch: ``"none"`` returns ``motion``; ``"linear"`` needs its source take's ``bias``; ``"nn"`` a
    trained ``debiaser``."""
    if method == "none":
        return motion
    if method == "linear":
        if bias is None:
            raise ValidationError(f"debias linear {motion.source or 'motion'}: no bias of its source take")
        return debias_linear(motion, bias)
    if method == "nn":
        if debiaser is None:
            raise ValidationError("debias nn: no trained debiaser")
        return debias_nn(motion, debiaser)
    raise ValidationError(f"debias: unknown method {method!r} (choose from {', '.join(DEBIASERS)})")


__all__ = ["Bias", "DEBIASERS", "NNDebiasConfig", "NNDebiaser", "bias_at", "debias", "debias_linear", "debias_nn",
           "fit_nn_debiaser", "frame_features", "normalised_times", "pair_targets", "sample_at"]
