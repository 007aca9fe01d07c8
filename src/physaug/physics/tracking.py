"""What a tracker is, for both correctors (the sampling MPC, :mod:`physaug.physics.mpc`, and a trained policy,
:class:`physaug.physics.ppo.correct.PPOTracker`): :class:`Tracker` runs the humanoid along a reference and
returns a :class:`TrackResult`, scored by the same :class:`FailureCriteria`; :class:`FallbackTracker` is a
tracker that tries a second one where the first fails.
"""
from __future__ import annotations

import hashlib
import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Protocol

import numpy as np

from physaug import rotations as R
from physaug.humanoid.mapping import ReferenceTrajectory
from physaug.physics.rewards import humanoid_reward

log = logging.getLogger(__name__)


@dataclass
class TrackResult:
    """What a tracker produced for one reference (MuJoCo frame, control rate)."""

    qpos: np.ndarray  #: [T, 67] simulated states (frame 0 = the reference's start state)
    qvel: np.ndarray  #: [T, 51]
    reward: np.ndarray  #: [T] paper reward per frame (frame 0 included)
    body_error: np.ndarray  #: [T] m, mean over the 16 bodies of |x - x^| (world frame, no alignment)
    fell: bool
    failed_frame: int | None  #: first frame that fell or exceeded the error limit
    success: bool
    physics_steps: int
    wall_s: float
    info: dict = field(default_factory=dict)
    #: [T-1, 45] the servo goals executed on each transition t -> t+1 (feed-forward and feedback included): the
    #: goal reached at the transition's end; with ``ctrl_ramp`` the servos move to it from ``ctrl[t-1]`` over the
    #: substeps (``ctrl[0]`` held). None where the tracker does not record them
    ctrl: np.ndarray | None = None
    #: [S, 67] the executed physics state after every physics step, ``S = (T - 1) * sim_hz / control_hz + 1``
    #: (the written motion is sampled from it: :func:`states_at`); None where the tracker does not record them
    qpos_sim: np.ndarray | None = None
    sim_hz: float = float("nan")  #: the rate of ``qpos_sim`` (Hz)
    #: [T-1, 2] the root assist of each transition, |F| / (m g) and |tau| / (m g h) (physaug.physics.assist);
    #: None for a tracker without residual forces (the sampling corrector)
    assist: np.ndarray | None = None

    def assist_row(self) -> dict:
        """The manifest row's assist figures: mean and max of both sizes (0 without residual forces)."""
        from physaug.physics.assist import assist_stats

        return assist_stats(self.assist)


class Tracker(Protocol):
    """Runs the humanoid along a reference at its control rate, from its first frame."""

    def track(self, ref: ReferenceTrajectory, seed: int = 0, progress: Callable | None = None,
              checkpoint: "Checkpoint | None" = None) -> TrackResult:
        """``progress(n)``: called with the control steps done (negative: steps undone, to be done again);
        ``checkpoint``: where a long track saves its state and resumes from (a tracker may ignore it)."""

    def close(self) -> None:
        """Free the tracker's threads."""


@dataclass(frozen=True)
class FailureCriteria:
    """When a simulated frame counts as failed (a fall, or too far from the reference)."""

    fall_height: float = 0.35  #: m, pelvis height deviation from the reference that counts as a fall
    fall_angle_deg: float = 60.0  #: pelvis up-vector deviation from the reference's that counts as a fall
    error_limit: float = 0.5  #: m, mean body-position error above which the clip fails

    def evaluate(self, humanoid, qpos: np.ndarray, qvel: np.ndarray, ref: ReferenceTrajectory):
        """Per-frame reward ``[T]``, body-position error ``[T]`` (m) and fall mask ``[T]`` of a simulated
        trajectory ``qpos [T, 67]``, ``qvel [T, 51]`` against the first ``T`` frames of ``ref``."""
        Tn = qpos.shape[0]
        xpos, xmat = humanoid.fk_mat(qpos)
        com = humanoid.com(qpos, xpos, xmat)
        rew, _ = humanoid_reward(qpos, qvel, com, ref.qpos[:Tn], ref.qvel[:Tn], ref.com[:Tn])
        err = np.mean(np.linalg.norm(xpos - ref.xpos[:Tn], axis=-1), axis=-1)
        _, rxmat = humanoid.fk_mat(ref.qpos[:Tn])
        cosang = np.sum(xmat[:, 0, :, 2] * rxmat[:, 0, :, 2], axis=-1)
        fall = (np.abs(qpos[:, 2] - ref.qpos[:Tn, 2]) > self.fall_height) | (
            cosang < np.cos(np.deg2rad(self.fall_angle_deg))) | ~np.all(np.isfinite(qpos), axis=-1)
        return rew, err, fall

    def first_failure(self, err: np.ndarray, fall: np.ndarray) -> tuple[int | None, str | None]:
        """The first failed frame of a trajectory (:meth:`evaluate`'s ``err`` and ``fall``) and why ("fall" or
        "error"), or (None, None)."""
        bad = fall | (err > self.error_limit)
        if not bad.any():
            return None, None
        k = int(np.argmax(bad))
        return k, ("fall" if fall[k] else "error")


class Checkpoint:
    """Where a tracker saves its state inside one clip, so that a killed run resumes the clip where it was.

    ``path``: the checkpoint file (``.npz``, written atomically); ``every_s``: wall seconds between saves (0: at
    every replanning); ``key``: what decides the result (the reference, the tracker's settings, the seed); a file
    saved under another key is ignored. The tracker saves arrays and JSON-able scalars; a resumed track gives the
    result of one that was never stopped, bit for bit (``tests/test_checkpoint.py``)."""

    def __init__(self, path: str | Path, every_s: float = 60.0, key: str = ""):
        if not np.isfinite(every_s) or every_s < 0:
            raise ValueError(f"checkpoint interval must be >= 0 s, got {every_s!r}")
        self.path, self.every_s, self.key = Path(path), float(every_s), str(key)
        self._last = time.monotonic()
        self.saves = 0  #: checkpoints written by this object

    def child(self, name: str) -> "Checkpoint":
        """The checkpoint of one part of the work (one attempt of a :class:`FallbackTracker`)."""
        return Checkpoint(self.path.with_name(f"{self.path.stem}.{name}{self.path.suffix}"), self.every_s,
                          self.key + "/" + name)

    def keyed(self, *parts) -> "Checkpoint":
        """This checkpoint under a key that also hashes ``parts`` (arrays by their bytes, the rest as JSON)."""
        h = hashlib.sha256(self.key.encode())
        for p in parts:
            h.update(np.ascontiguousarray(p).tobytes() if isinstance(p, np.ndarray) else
                     json.dumps(p, sort_keys=True, default=str).encode())
        c = Checkpoint(self.path, self.every_s, h.hexdigest())
        c._last, c.saves = self._last, self.saves
        return c

    def due(self) -> bool:
        return time.monotonic() - self._last >= self.every_s

    def save(self, arrays: dict[str, np.ndarray], scalars: dict) -> None:
        """Write ``arrays`` and ``scalars`` (JSON) under this checkpoint's key."""
        from physaug.io.atomic import atomic_write

        meta = json.dumps({"key": self.key, **scalars})

        def write(tmp: Path) -> None:
            with open(tmp, "wb") as f:
                np.savez(f, __meta__=np.array(meta), **arrays)

        atomic_write(self.path, write)
        self._last = time.monotonic()
        self.saves += 1

    def load(self) -> tuple[dict[str, np.ndarray], dict] | None:
        """The arrays and scalars saved under this key, or None (no file, another key, an unreadable file)."""
        if not self.path.is_file():
            return None
        try:
            with np.load(self.path, allow_pickle=False) as z:
                meta = json.loads(str(z["__meta__"]))
                arrays = {k: z[k] for k in z.files if k != "__meta__"}
        except (OSError, ValueError, KeyError) as e:
            log.warning("%s: checkpoint not read (%s); the clip starts again", self.path, e)
            return None
        if meta.pop("key", None) != self.key:
            log.info("%s: checkpoint of other settings, ignored", self.path)
            return None
        return arrays, meta

    def clear(self) -> None:
        """Delete this checkpoint's files and those of its children."""
        for p in self.path.parent.glob(f"{self.path.stem}*{self.path.suffix}"):
            p.unlink(missing_ok=True)


class FallbackTracker:
    """``first``, and where its result fails, a second tracker (made by ``make_second()`` when first needed) from
    the start of the clip once more: the attempt that got further is kept (the second on a tie), the physics steps
    and wall time of both counted, and ``info["fallback"]`` records the other attempt (``knobs``: what the second
    changes)."""

    def __init__(self, first: Tracker, make_second: Callable[[], Tracker], knobs: dict | None = None):
        self.first, self.make_second, self.knobs = first, make_second, dict(knobs or {})
        self.second: Tracker | None = None

    def track(self, ref: ReferenceTrajectory, seed: int = 0, progress: Callable | None = None,
              checkpoint: Checkpoint | None = None) -> TrackResult:
        part = (lambda name: None) if checkpoint is None else checkpoint.child
        first = self.first.track(ref, seed=seed, progress=progress, checkpoint=part("first"))
        if first.success:
            return first
        if progress is not None:  # the frames of the first attempt are done again
            progress(-(len(first.qpos) - 1))
        if self.second is None:
            self.second = self.make_second()
        second = self.second.track(ref, seed=seed, progress=progress, checkpoint=part("fallback"))
        used = len(second.qpos) >= len(first.qpos)  # both failed: keep the attempt that got further
        tr, other = (second, first) if used else (first, second)
        tr.physics_steps += other.physics_steps  # the cost of both attempts
        tr.wall_s += other.wall_s
        tr.info["fallback"] = {"knobs": dict(self.knobs), "used": used,
                               "other_failed_frame": other.failed_frame, "other_failure": other.info.get("failure"),
                               "other_retries": int(other.info.get("retries", 0)),
                               "other_physics_steps": int(other.physics_steps)}
        return tr

    def close(self) -> None:
        self.first.close()
        if self.second is not None:
            self.second.close()


def states_at(qpos_sim: np.ndarray, sim_hz: float, fps: float) -> np.ndarray:
    """``[F, 67]`` the simulated states at a clip's frame times ``f / fps`` from the states ``qpos_sim [S, 67]`` at
    the physics steps ``s / sim_hz``: a frame within 1e-6 step of a physics step is that step's state, any other is
    interpolated between its two adjacent steps (positions linearly, the root's and every ball joint's quaternion by
    slerp), never between control samples. ``F = floor((S - 1) fps / sim_hz) + 1``."""
    q = np.asarray(qpos_sim, dtype=float)
    S = q.shape[0]
    F = int(np.floor((S - 1) * fps / sim_hz + 1e-9)) + 1
    x = np.arange(F) * (sim_hz / fps)
    i0 = np.clip(np.floor(x + 1e-6).astype(int), 0, S - 1)
    a = x - i0
    a = np.where(np.abs(a) < 1e-6, 0.0, a)
    i1 = np.minimum(i0 + 1, S - 1)
    out = q[i0].copy()
    mid = a > 0
    if np.any(mid):
        w = a[mid]
        A, B = q[i0[mid]], q[i1[mid]]
        out[mid, :3] = A[:, :3] * (1 - w)[:, None] + B[:, :3] * w[:, None]
        qa, qb = A[:, 3:].reshape(-1, 16, 4), B[:, 3:].reshape(-1, 16, 4)
        out[mid, 3:] = R.slerp(qa, qb, np.broadcast_to(w[:, None], qa.shape[:2])).reshape(-1, 64)
    return out
