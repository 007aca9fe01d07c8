"""Scores of a physics correction: how far the corrected motion is from what it tracked, and how plausible the
input and the output are (skating, penetration, floating) on the floors each stands on."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from physaug.evaluate.plausibility import estimate_floor, plausibility
from physaug.types import Motion


@dataclass(frozen=True)
class CorrectionScores:
    """The scores of one corrected clip."""

    mpjpe: np.ndarray  #: [T] m, root-aligned mean per-body position error of the tracked bodies
    floor: float  #: the input's estimated floor (source units, physaug Y): ``before`` is scored on it
    before: dict  #: plausibility of the input (at the control rate) against its estimated floor
    after: dict  #: plausibility of the corrected motion against the simulated floor
    #: with a known capture floor: ``input_floor_m``, ``floor_plane_m`` (the simulated plane),
    #: ``before_real_floor`` (the input against its capture floor) and ``after_real_floor`` (the output against the
    #: plane); empty otherwise
    real: dict = field(default_factory=dict)

    def row(self) -> dict:
        """The manifest row's score fields."""
        return {"mpjpe_m": float(self.mpjpe.mean()), "floor_m": self.floor,
                "before": {k: float(v) for k, v in self.before.items()},
                "after": {k: float(v) for k, v in self.after.items()}, **self.real}


def root_aligned_error(xpos: np.ndarray, ref_xpos: np.ndarray) -> np.ndarray:
    """``[T]`` mean distance over the bodies of ``xpos [T, B, 3]`` to ``ref_xpos [T, B, 3]`` (the first ``T``
    frames) after moving each frame's first body (the root) onto the reference's: the MPJPE per frame."""
    rx = ref_xpos[:len(xpos)]
    return np.mean(np.linalg.norm((xpos - xpos[:, :1]) - (rx - rx[:, :1]), axis=-1), axis=-1)


def score_correction(source: Motion, source_ctrl: Motion, corrected: Motion, *, xpos: np.ndarray,
                     ref_xpos: np.ndarray, floor_sim: float, contact: np.ndarray | None = None,
                     input_floor: float | None = None, floor_plane: float | None = None) -> CorrectionScores:
    """Score a correction of ``source`` (``source_ctrl``: it at the control rate, the frames tracked; ``corrected``:
    the corrected motion at that rate, on the source skeleton).

    ``xpos [T, B, 3]`` / ``ref_xpos [>= T, B, 3]``: the simulated and reference body positions (the MPJPE);
    ``floor_sim``: the simulated floor in source units, at the skeleton's lowest joint (``after``'s floor);
    ``contact [T_ref, 2]``: the reference's foot contact labels, so that skating scores input and output on the
    same frames and joints (None: a height test); ``input_floor`` (m, the capture floor where it is known) and
    ``floor_plane`` (the simulated plane in source units) add the ``real`` scores."""
    floor = float(estimate_floor(source))
    before = plausibility(source_ctrl, floor, contact=contact)
    after = plausibility(corrected, floor_sim, contact=None if contact is None else contact[:corrected.n_frames])
    real = {}
    if input_floor is not None:  # each motion against the floor it stands on: joints below it are in the floor
        real = {"input_floor_m": float(input_floor), "floor_plane_m": floor_plane,
                "before_real_floor": {k: float(v) for k, v in plausibility(source_ctrl, input_floor).items()},
                "after_real_floor": {k: float(v) for k, v in plausibility(corrected, floor_plane).items()}}
    return CorrectionScores(mpjpe=root_aligned_error(xpos, ref_xpos), floor=floor, before=before, after=after,
                            real=real)
