"""Physics correction of motion files: one clip (:func:`correct_motion`) or a resumable batch
(:func:`correct_files`, local processes or Ray), with either tracker (the sampling MPC, :mod:`physaug.physics.mpc`,
or a trained policy, :mod:`physaug.physics.ppo`); docs/correct.md.
"""
from physaug.correction.runner import METHODS, Correction, correct_files, correct_motion, load_input, seed_for
from physaug.physics.mpc import MPCConfig, MPCTracker
from physaug.physics.tracking import TrackResult

__all__ = ["MPCConfig", "MPCTracker", "TrackResult", "Correction", "correct_motion", "correct_files", "load_input",
           "seed_for", "METHODS"]
