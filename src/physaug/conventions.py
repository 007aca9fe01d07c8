"""The conventions every part of physaug shares.

* **Units**: metres for lengths, seconds for time, radians for angles inside
  the library (file formats in degrees are converted on load and save).
* **Axes**: right-handed, **Y up** (as ASF/AMC and BVH files are). The ground
  is the plane ``y = 0`` after :func:`physaug.kinematics.fk.place_on_floor`.
  The physics code (MuJoCo, Z up) converts at its own boundary.
* **Quaternions**: ``[w, x, y, z]`` (scalar first, as MuJoCo), unit norm, shape
  ``[..., 4]``. A quaternion ``q`` maps a vector ``v`` in the child frame to
  the parent frame: ``v_parent = q * v * conj(q)``.
* **Local rotations**: a Motion's ``rotations[t, j]`` rotates joint ``j``
  relative to its parent, in the skeleton's rest frame (rest pose = identity
  everywhere). Global rotation = parent global rotation * local rotation.
  Positions: ``p_j = p_parent + R_parent_global @ offset_j``.
* **Euler orders** are written in *matrix product order*: ``"zyx"`` means
  ``R = Rz @ Ry @ Rx`` (so x is applied first to a vector). BVH lists its
  channels in this order; ASF/AMC ``dof rx ry rz`` (static axes) is ``"zyx"``.
* **Frame rate**: frames per second as a float (``fps``); HDM05 and CMU are 120.
"""
from __future__ import annotations

import numpy as np

UP_AXIS = 1  #: index of the up axis (Y)
FORWARD_AXIS = 2  #: index of the axis a character faces at rest (+Z)
UNIT_LENGTH = "m"
UNIT_TIME = "s"
QUAT_ORDER = "wxyz"
DTYPE = np.float64

INCH = 0.0254  #: metres per inch
#: ASF ``:units length L`` means file length units are ``1/L`` inches (CMU/VICON convention).
ASF_LENGTH_TO_M_NUMERATOR = INCH

DEFAULT_FPS = 120.0
