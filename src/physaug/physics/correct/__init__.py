"""Physics correction with no training: a sampling-based tracking MPC (docs/correct.md).

``correct_motion(motion)`` -> :class:`~physaug.physics.correct.runner.Correction`;
``correct_files(files, out)`` runs a resumable batch (local processes or Ray).
"""
from physaug.physics.correct.mpc import MPCConfig, MPCTracker, TrackResult, feedforward_targets
from physaug.physics.correct.runner import METHODS, Correction, correct_files, correct_motion, load_input, seed_for

__all__ = ["MPCConfig", "MPCTracker", "TrackResult", "feedforward_targets", "Correction", "correct_motion",
           "correct_files", "load_input", "seed_for", "METHODS"]
