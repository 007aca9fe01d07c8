"""Kinematics: forward kinematics, resampling, canonical frames, velocities."""
from physaug.kinematics.fk import (angular_velocity, canonicalize, fk, fk_reference, floor_height, heading,
                                   linear_velocity, motion_fk, resample, rest_forward, rest_positions)

__all__ = ["fk", "fk_reference", "motion_fk", "resample", "canonicalize", "heading", "rest_forward",
           "rest_positions", "linear_velocity", "angular_velocity", "floor_height"]
