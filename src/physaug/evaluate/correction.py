"""Scores of a physics correction, with the reference judge's definitions (``../shared/tools/judge.py``: world
frame, the source's frame rate, each motion on its own floor, no alignment): how far the corrected motion is from
its input (global MPJPE) and how plausible each is (skating, skating ratio, jerk, penetration, floating)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from physaug.evaluate.plausibility import estimate_floor, global_mpjpe, plausibility
from physaug.types import Motion

#: the figures of a correction, each with the direction that is better and what it is compared against: the
#: reports print them with a verdict (:func:`verdicts`)
FIGURES = (
    # (key in before/after, label, unit)
    ("skate_mm_per_frame", "foot skating", "mm/frame"),
    ("skate_ratio", "skating ratio", ""),
    ("jerk", "jerk", "m/s^3"),
    ("penetration_mm", "penetration", "mm"),
    ("floating_mm", "floating", "mm"),
)


@dataclass(frozen=True)
class CorrectionScores:
    """The scores of one corrected clip."""

    mpjpe: np.ndarray  #: [T] m, root-aligned mean per-body position error of the tracked bodies (control rate)
    g_mpjpe: np.ndarray  #: [F] m, global MPJPE of the written motion against the input (the judge's ``compare``)
    floor: float  #: the input's own floor (source units, physaug Y): ``before`` is scored on it
    floor_out: float  #: the corrected motion's own floor: ``after`` is scored on it
    before: dict  #: plausibility of the input at its frame rate, on its own floor
    after: dict  #: plausibility of the corrected motion at the same rate, on its own floor
    #: with a known capture floor: ``input_floor_m``, ``floor_plane_m`` (the simulated plane),
    #: ``before_real_floor`` (the input against its capture floor) and ``after_real_floor`` (the output against the
    #: plane); empty otherwise
    real: dict = field(default_factory=dict)

    def row(self) -> dict:
        """The manifest row's score fields."""
        b, a = self.before["jerk"], self.after["jerk"]
        return {"mpjpe_m": float(self.mpjpe.mean()), "g_mpjpe_m": float(self.g_mpjpe.mean()),
                "jerk_ratio": float(a / b) if b > 0 else float("nan"), "floor_m": self.floor,
                "floor_out_m": self.floor_out,
                "before": {k: float(v) for k, v in self.before.items()},
                "after": {k: float(v) for k, v in self.after.items()}, **self.real}


def root_aligned_error(xpos: np.ndarray, ref_xpos: np.ndarray) -> np.ndarray:
    """``[T]`` mean distance over the bodies of ``xpos [T, B, 3]`` to ``ref_xpos [T, B, 3]`` (the first ``T``
    frames) after moving each frame's first body (the root) onto the reference's: the MPJPE per frame."""
    rx = ref_xpos[:len(xpos)]
    return np.mean(np.linalg.norm((xpos - xpos[:, :1]) - (rx - rx[:, :1]), axis=-1), axis=-1)


def contact_at(contact: np.ndarray, contact_fps: float, fps: float, n_frames: int) -> np.ndarray:
    """``[n_frames, 2]`` contact labels ``contact [T, 2]`` (at ``contact_fps``) at the frames ``f / fps``: each
    frame takes the label of the nearest labelled frame."""
    k = np.clip(np.rint(np.arange(n_frames) * contact_fps / fps).astype(int), 0, len(contact) - 1)
    return np.asarray(contact, dtype=float)[k]


def score_correction(source: Motion, corrected: Motion, *, xpos: np.ndarray, ref_xpos: np.ndarray,
                     contact: np.ndarray | None = None, contact_fps: float | None = None,
                     input_floor: float | None = None, floor_plane: float | None = None) -> CorrectionScores:
    """Score a correction of ``source`` (``corrected``: the written motion, on the source skeleton at its rate).

    ``xpos [T, B, 3]`` / ``ref_xpos [>= T, B, 3]``: the simulated and reference body positions at the control
    rate (the root-aligned MPJPE); ``contact [T_ref, 2]`` at ``contact_fps``: the reference's foot contact labels,
    which add ``skate_contact_mm_per_frame`` (input and output scored on the same frames and joints);
    ``input_floor`` (m, the capture floor where it is known) and ``floor_plane`` (the simulated plane in source
    units) add the ``real`` scores."""
    cb = ca = None
    if contact is not None:
        cfps = float(contact_fps or source.fps)
        cb = contact_at(contact, cfps, source.fps, source.n_frames)
        ca = contact_at(contact, cfps, corrected.fps, corrected.n_frames)
    before = plausibility(source, contact=cb)
    after = plausibility(corrected, contact=ca)
    real = {}
    if input_floor is not None:  # each motion against the floor it stands on: joints below it are in the floor
        real = {"input_floor_m": float(input_floor), "floor_plane_m": floor_plane,
                "before_real_floor": {k: float(v) for k, v in plausibility(source, input_floor).items()},
                "after_real_floor": {k: float(v) for k, v in plausibility(corrected, floor_plane).items()}}
    return CorrectionScores(mpjpe=root_aligned_error(xpos, ref_xpos), g_mpjpe=global_mpjpe(source, corrected),
                            floor=float(estimate_floor(source)), floor_out=float(estimate_floor(corrected)),
                            before=before, after=after, real=real)


def verdicts(before: dict, after: dict) -> list[tuple[str, float, float, str]]:
    """Per figure of :data:`FIGURES` (lower is better for each): ``(label, input, output, verdict)``, the verdict
    "better", "same" (within 5 %, or 0.2 in the figure's unit near zero) or "worse"."""
    out = []
    for key, label, unit in FIGURES:
        if key not in before or key not in after:
            continue
        b, a = float(before[key]), float(after[key])
        tol = max(0.05 * abs(b), 0.02 if key == "skate_ratio" else 0.2)
        v = "same" if abs(a - b) <= tol else ("better" if a < b else "worse")
        out.append((f"{label} ({unit})" if unit else label, b, a, v))
    return out
