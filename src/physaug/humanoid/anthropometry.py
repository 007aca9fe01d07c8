"""Segment masses, centres of mass and radii of gyration (de Leva 1996), and a default body.

Source: P. de Leva, "Adjustments to Zatsiorsky-Seluyanov's segment inertia
parameters", J. Biomechanics 29(9):1223-1230, 1996, Table 4 (males; stature
1741 mm, mass 73.0 kg). Per segment: length (m), mass (fraction of body mass),
centre of mass (fraction of the length from the *proximal* end point) and radii
of gyration (fractions of the length) about the sagittal, transverse and
longitudinal axes.

The humanoid's 16 bodies take these segments: pelvis = lower trunk, abdomen =
middle trunk, chest = upper trunk, head = head + neck, and the limbs one to one.
The fractions sum to exactly 1, so the model's mass equals the requested mass.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DE_LEVA_STATURE = 1.741  #: m, the reference male of de Leva's Table 4
DE_LEVA_MASS = 73.0  #: kg


@dataclass(frozen=True)
class Segment:
    length: float  #: m, for the reference male
    mass: float  #: fraction of body mass
    com: float  #: fraction of the length from the proximal end point
    r_sag: float  #: radius of gyration / length, sagittal axis
    r_trans: float  #: transverse axis
    r_long: float  #: longitudinal axis


#: de Leva (1996) Table 4, males. Proximal end points: head VERT (vertex), upper
#: trunk CERV, mid trunk XYPH, lower trunk OMPH, upper arm SJC, forearm EJC, hand
#: WJC, thigh HJC, shank KJC, foot HEEL.
DE_LEVA_MALE: dict[str, Segment] = {
    "head": Segment(0.2033, 0.0694, 0.5976, 0.362, 0.376, 0.312),
    "upper_trunk": Segment(0.2421, 0.1596, 0.2999, 0.716, 0.454, 0.659),
    "mid_trunk": Segment(0.2155, 0.1633, 0.4502, 0.482, 0.383, 0.468),
    "lower_trunk": Segment(0.1457, 0.1117, 0.6115, 0.615, 0.551, 0.587),
    "upper_arm": Segment(0.2817, 0.0271, 0.5772, 0.285, 0.269, 0.158),
    "forearm": Segment(0.2689, 0.0162, 0.4574, 0.276, 0.265, 0.121),
    "hand": Segment(0.0862, 0.0061, 0.7900, 0.628, 0.513, 0.401),
    "thigh": Segment(0.4222, 0.1416, 0.4095, 0.329, 0.329, 0.149),
    "shank": Segment(0.4340, 0.0433, 0.4459, 0.255, 0.249, 0.103),
    "foot": Segment(0.2581, 0.0137, 0.4415, 0.257, 0.245, 0.124),
}

#: humanoid body -> de Leva segment
BODY_SEGMENT: dict[str, str] = {
    "pelvis": "lower_trunk", "abdomen": "mid_trunk", "chest": "upper_trunk", "head": "head",
    "l_upper_arm": "upper_arm", "l_forearm": "forearm", "l_hand": "hand",
    "r_upper_arm": "upper_arm", "r_forearm": "forearm", "r_hand": "hand",
    "l_thigh": "thigh", "l_shin": "shank", "l_foot": "foot",
    "r_thigh": "thigh", "r_shin": "shank", "r_foot": "foot",
}


def mass_fractions() -> dict[str, float]:
    """Body -> fraction of total mass (sums to 1 up to rounding of the table)."""
    f = {b: DE_LEVA_MALE[s].mass for b, s in BODY_SEGMENT.items()}
    tot = sum(f.values())
    return {b: v / tot for b, v in f.items()}


def default_keypoints() -> dict[str, np.ndarray]:
    """The default body's rest keypoints (physaug frame: Y up, +Z forward, +X left), metres.

    Built from de Leva's segment lengths for the 1741 mm reference male, standing
    upright in a T-pose with vertical legs (the model builder scales it to the
    requested height)."""
    S = DE_LEVA_MALE
    ankle_y = 0.075
    knee_y = ankle_y + S["shank"].length
    hip_y = knee_y + S["thigh"].length
    omph = hip_y + S["lower_trunk"].length
    xyph = omph + S["mid_trunk"].length
    cerv = xyph + S["upper_trunk"].length
    vert = cerv + S["head"].length
    kp: dict[str, list[float]] = {
        "pelvis": [0.0, hip_y + 0.08, 0.0],
        "abdomen": [0.0, hip_y + 0.08, 0.0],
        "chest": [0.0, xyph, 0.0],
        "neck": [0.0, cerv, 0.0],
        "head_top": [0.0, vert, 0.0],
    }
    sh_y, sh_x = cerv - 0.06, 0.18
    for side, sx in (("l", 1.0), ("r", -1.0)):
        kp[f"hip_{side}"] = [sx * 0.085, hip_y, 0.0]
        kp[f"knee_{side}"] = [sx * 0.085, knee_y, 0.0]
        kp[f"ankle_{side}"] = [sx * 0.085, ankle_y, 0.0]
        kp[f"toe_{side}"] = [sx * 0.09, 0.025, 0.14]
        kp[f"toe_end_{side}"] = [sx * 0.09, 0.025, 0.20]
        x = sh_x
        kp[f"shoulder_{side}"] = [sx * x, sh_y, 0.0]
        x += S["upper_arm"].length
        kp[f"elbow_{side}"] = [sx * x, sh_y, 0.0]
        x += S["forearm"].length
        kp[f"wrist_{side}"] = [sx * x, sh_y, 0.0]
        kp[f"hand_end_{side}"] = [sx * (x + 0.18), sh_y, 0.0]
    return {k: np.asarray(v, dtype=float) for k, v in kp.items()}
