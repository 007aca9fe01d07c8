"""Synthetic BVH rigs for the loader and mapping tests: one small humanoid, written under the joint names of a
naming family, with a channel layout, a unit and an up axis, plus the positions it must read as.

The writer is its own oracle: it poses the figure with rotation matrices (no physaug code), so a test compares
what :func:`physaug.io.load_bvh` reads against positions computed independently here.

* families: the joint names of a common exporter (``FAMILIES``); ``"opaque"`` has no meaningful names;
* layouts: ``"root6"`` (6 channels on the root, 3 elsewhere), ``"all6"`` (6 everywhere, MotionBuilder),
  ``"top"`` (a static top node above a translating hips, 6 everywhere), ``"rotfirst"`` (rotation channels
  before the position channels);
* orders: rotation channel order on every joint (``"ZYX"``, ``"ZXY"``, ``"XYZ"``, ...) or ``"mixed"``;
* units: metres per file unit (``UNITS``), ``"cm2x"`` a figure twice a person's size in cm;
* up: ``"y"`` or ``"z"`` (the file's world and offsets Z up);
* bone_local: offsets in per-bone frames (iClone's style: every bone along its own +Y, so the zero pose is no
  standing figure and the motion's rotations carry the rest).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

# canonical parts: (part, parent part, offset in metres in a Y-up T-pose facing +Z, left on +X)
_PARTS = [
    ("hips", None, (0.0, 1.0, 0.0)),
    ("spine", "hips", (0.0, 0.10, 0.01)),
    ("spine1", "spine", (0.0, 0.13, 0.0)),
    ("chest", "spine1", (0.0, 0.13, -0.01)),
    ("neck", "chest", (0.0, 0.20, 0.0)),
    ("head", "neck", (0.0, 0.10, 0.01)),
    ("head_end", "head", (0.0, 0.18, 0.0)),
]
for _s, _x in (("l", 1.0), ("r", -1.0)):
    _PARTS += [
        (f"upleg_{_s}", "hips", (_x * 0.09, -0.05, 0.0)),
        (f"leg_{_s}", f"upleg_{_s}", (0.0, -0.43, 0.01)),
        (f"foot_{_s}", f"leg_{_s}", (0.0, -0.42, -0.01)),
        (f"toe_{_s}", f"foot_{_s}", (_x * 0.01, -0.06, 0.13)),
        (f"toe_end_{_s}", f"toe_{_s}", (0.0, 0.0, 0.06)),
        (f"clav_{_s}", "chest", (_x * 0.03, 0.15, 0.0)),
        (f"arm_{_s}", f"clav_{_s}", (_x * 0.13, 0.0, 0.0)),
        (f"forearm_{_s}", f"arm_{_s}", (_x * 0.28, 0.0, 0.0)),
        (f"hand_{_s}", f"forearm_{_s}", (_x * 0.25, 0.0, 0.0)),
        (f"hand_end_{_s}", f"hand_{_s}", (_x * 0.18, 0.0, 0.0)),
    ]


def _sided(table: dict[str, str], left: str, right: str) -> dict[str, str]:
    out = {}
    for k, v in table.items():
        if "{s}" in v or "{S}" in v:
            out[f"{k}_l"] = v.format(s=left, S=left.upper())
            out[f"{k}_r"] = v.format(s=right, S=right.upper())
        else:
            out[k] = v
    return out


#: family -> canonical part -> joint name ("" = the part is folded into its parent; end parts ending in "_end"
#: become End Sites unless named)
FAMILIES: dict[str, dict[str, str]] = {
    "cgspeed": _sided({"hips": "Hips", "spine": "LowerBack", "spine1": "Spine", "chest": "Spine1", "neck": "Neck",
                       "head": "Head", "upleg": "{s}UpLeg", "leg": "{s}Leg", "foot": "{s}Foot", "toe": "{s}ToeBase",
                       "clav": "{s}Shoulder", "arm": "{s}Arm", "forearm": "{s}ForeArm", "hand": "{s}Hand"},
                      "Left", "Right"),
    "mixamo": _sided({"hips": "mixamorig:Hips", "spine": "mixamorig:Spine", "spine1": "mixamorig:Spine1",
                      "chest": "mixamorig:Spine2", "neck": "mixamorig:Neck", "head": "mixamorig:Head",
                      "head_end": "mixamorig:HeadTop_End", "upleg": "mixamorig:{s}UpLeg", "leg": "mixamorig:{s}Leg",
                      "foot": "mixamorig:{s}Foot", "toe": "mixamorig:{s}ToeBase", "toe_end": "mixamorig:{s}Toe_End",
                      "clav": "mixamorig:{s}Shoulder", "arm": "mixamorig:{s}Arm", "forearm": "mixamorig:{s}ForeArm",
                      "hand": "mixamorig:{s}Hand", "hand_end": "mixamorig:{s}HandMiddle1"}, "Left", "Right"),
    "iclone": _sided({"hips": "CC_Base_Hip", "spine": "CC_Base_Waist", "spine1": "CC_Base_Spine01",
                      "chest": "CC_Base_Spine02", "neck": "CC_Base_NeckTwist01", "head": "CC_Base_Head",
                      "upleg": "CC_Base_{S}_Thigh", "leg": "CC_Base_{S}_Calf", "foot": "CC_Base_{S}_Foot",
                      "toe": "CC_Base_{S}_ToeBase", "clav": "CC_Base_{S}_Clavicle", "arm": "CC_Base_{S}_Upperarm",
                      "forearm": "CC_Base_{S}_Forearm", "hand": "CC_Base_{S}_Hand", "hand_end": "CC_Base_{S}_Mid1"},
                     "l", "r"),
    "smpl": _sided({"hips": "pelvis", "spine": "spine1", "spine1": "spine2", "chest": "spine3", "neck": "neck",
                    "head": "head", "upleg": "{s}_hip", "leg": "{s}_knee", "foot": "{s}_ankle", "toe": "{s}_foot",
                    "clav": "{s}_collar", "arm": "{s}_shoulder", "forearm": "{s}_elbow", "hand": "{s}_wrist",
                    "hand_end": "{s}_hand"}, "left", "right"),
    "lafan": _sided({"hips": "Hips", "spine": "Spine", "spine1": "Spine1", "chest": "Spine2", "neck": "Neck",
                     "head": "Head", "upleg": "{s}UpLeg", "leg": "{s}Leg", "foot": "{s}Foot", "toe": "{s}Toe",
                     "clav": "{s}Shoulder", "arm": "{s}Arm", "forearm": "{s}ForeArm", "hand": "{s}Hand"},
                    "Left", "Right"),
    "unreal": _sided({"hips": "pelvis", "spine": "spine_01", "spine1": "spine_02", "chest": "spine_03",
                      "neck": "neck_01", "head": "head", "upleg": "thigh_{s}", "leg": "calf_{s}", "foot": "foot_{s}",
                      "toe": "ball_{s}", "clav": "clavicle_{s}", "arm": "upperarm_{s}", "forearm": "lowerarm_{s}",
                      "hand": "hand_{s}"}, "l", "r"),
    "blender": _sided({"hips": "Hips", "spine": "Spine", "spine1": "", "chest": "Chest", "neck": "Neck",
                       "head": "Head", "upleg": "Thigh.{S}", "leg": "Shin.{S}", "foot": "Foot.{S}",
                       "toe": "Toe.{S}", "clav": "Shoulder.{S}", "arm": "UpperArm.{S}", "forearm": "LowerArm.{S}",
                       "hand": "Hand.{S}"}, "L", "R"),
    "lr_prefix": _sided({"hips": "root", "spine": "torso", "spine1": "", "chest": "chest", "neck": "neck",
                         "head": "skull", "upleg": "{s}_hip", "leg": "{s}_knee", "foot": "{s}_ankle",
                         "toe": "{s}_toes", "clav": "{s}_collar", "arm": "{s}_shoulder", "forearm": "{s}_elbow",
                         "hand": "{s}_wrist"}, "l", "r"),
}
def _is_end(part: str) -> bool:
    return part.endswith("_end") or "_end_" in part


FAMILIES["opaque"] = {p: f"b{i:02d}" for i, (p, _, _) in enumerate(_PARTS) if not _is_end(p)}

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "cm2x": 0.005}
#: the keypoint each canonical part is (the answer the automatic mapping must give)
PART_KEYPOINT = {"hips": "pelvis", "spine": "abdomen", "chest": "chest", "neck": "neck", "head_end": "head_top",
                 **{f"{p}_{s}": f"{k}_{s}" for s in "lr" for p, k in (
                     ("upleg", "hip"), ("leg", "knee"), ("foot", "ankle"), ("toe", "toe"), ("toe_end", "toe_end"),
                     ("arm", "shoulder"), ("forearm", "elbow"), ("hand", "wrist"), ("hand_end", "hand_end"))}}


def _rot(axis: str, deg: np.ndarray) -> np.ndarray:
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    m = {"X": [[o, z, z], [z, c, -s], [z, s, c]], "Y": [[c, z, s], [z, o, z], [-s, z, c]],
         "Z": [[c, -s, z], [s, c, z], [z, z, o]]}[axis]
    return np.stack([np.stack(r, -1) for r in m], -2)


def _euler(Rm: np.ndarray, order: str) -> np.ndarray:
    """Angles (deg) whose product ``R_order[0] R_order[1] R_order[2]`` is ``Rm [..., 3, 3]`` (via physaug)."""
    from physaug import rotations as R

    return np.rad2deg(R.to_euler(R.from_matrix(Rm), order.lower()))


#: Z-up file -> Y-up: (x, y, z) -> (x, z, -y)
W_ZUP = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])


@dataclass
class Rig:
    path: Path
    names: list[str]  #: joint names as the loader names them (End Sites: ``<parent>_end``)
    parts: dict[str, str]  #: canonical part -> joint name
    positions: np.ndarray  #: [T, J, 3] metres, Y up (physaug's frame), in ``names`` order
    fps: float


def write_rig(path: Path, family: str = "cgspeed", layout: str = "root6", order: str = "ZYX", unit: str = "cm",
              up: str = "y", bone_local: bool = False, frames: int = 40, fps: float = 30.0, seed: int = 0,
              facing_deg: float = 0.0, amp_deg: float = 18.0, speed: float = 1.0) -> Rig:
    """Write a synthetic rig; returns where and what it must read as. ``facing_deg``: the figure's heading about
    the up axis at rest; ``amp_deg``: the joints' swing; ``speed``: m/s the root moves forward."""
    rng = np.random.default_rng(seed)  # the motion's phases
    rng_rest = np.random.default_rng([seed, 1])  # the bone frames: the same motion with or without them
    table = FAMILIES[family]
    # fold unnamed parts into their parents: their children hang from the nearest kept ancestor
    parent_of, offset_of, name_of, kept, folded = {}, {}, {}, [], {}
    for part, par, off in _PARTS:
        if par is None:
            base, acc = None, np.zeros(3)
        elif par in folded:
            base, acc = folded[par]
        else:
            base, acc = par, np.zeros(3)
        total = acc + np.asarray(off, float)
        nm = table.get(part, "")
        if not nm and not _is_end(part) and part != "hips":
            folded[part] = (base, total)
            continue
        kept.append(part)
        parent_of[part], offset_of[part], name_of[part] = base, total, nm
    # rest rotation about up (facing)
    Fz = _rot("Y", np.array(facing_deg))
    J = len(kept)
    idx = {p: i for i, p in enumerate(kept)}
    par = [idx[parent_of[p]] if parent_of[p] is not None else -1 for p in kept]
    off = np.array([Fz @ offset_of[p] for p in kept])  # metres, Y up
    ends = [_is_end(p) and not name_of[p] for p in kept]
    # per-bone rest frames (bone_local): A_j global rest rotation of each joint's frame
    A = np.broadcast_to(np.eye(3), (J, 3, 3)).copy()
    if bone_local:
        for j in range(J):
            q = rng_rest.normal(size=4)
            q /= np.linalg.norm(q)
            from physaug import rotations as R

            A[j] = R.to_matrix(q)
    if up == "z":
        Wi = W_ZUP.T
    else:
        Wi = np.eye(3)
    s = UNITS[unit]
    # file offsets: in the parent's frame; root: in the file's world
    f_off = np.array([(Wi @ off[j] if par[j] < 0 else A[par[j]].T @ off[j]) for j in range(J)]) / s
    # motion: local rotations (design frame) as smooth sinusoids, root walking along its facing
    t = np.arange(frames) / fps
    amp = np.where(np.array(ends), 0.0, amp_deg)
    ang = amp[None, :, None] * np.sin(2 * np.pi * (0.7 * t[:, None, None] + rng.uniform(0, 1, (1, J, 3))))
    Lr = _rot("Z", ang[..., 0]) @ _rot("Y", ang[..., 1]) @ _rot("X", ang[..., 2])  # [T, J, 3, 3] design local
    Lr[:, 0] = _rot("Y", 25.0 * amp_deg / 18.0 * np.sin(2 * np.pi * 0.3 * t)) @ Lr[:, 0]
    root = off[0] + np.stack([0.3 * np.sin(t), 0.02 * np.sin(6 * t), speed * t], -1) @ Fz.T
    # design FK (Y up, metres): the oracle positions
    G = np.zeros((frames, J, 3, 3))
    P = np.zeros((frames, J, 3))
    for j in range(J):
        if par[j] < 0:
            G[:, j] = Lr[:, j]
            P[:, j] = root
        else:
            G[:, j] = G[:, par[j]] @ Lr[:, j]
            P[:, j] = P[:, par[j]] + G[:, par[j]] @ off[j]
    # file local rotations: r_file = A_p^T L A_j (root: Wi G0 A_0)
    Rf = np.empty_like(Lr)
    for j in range(J):
        if par[j] < 0:
            Rf[:, j] = Wi @ G[:, j] @ A[j]
        else:
            Rf[:, j] = A[par[j]].T @ Lr[:, j] @ A[j]
    orders = []
    for j in range(J):
        o = order if order != "mixed" else ["ZYX", "ZXY", "XYZ", "YXZ", "YZX", "XZY"][j % 6]
        orders.append(o)
    eul = [_euler(Rf[:, j], orders[j]) for j in range(J)]
    root_file = (root @ Wi.T) / s
    names = [name_of[p] if name_of[p] else "" for p in kept]
    for j in range(J):
        if not names[j]:
            names[j] = f"{names[par[j]]}_end"
    # static top node
    top = layout == "top"
    lines = ["HIERARCHY"]
    cols: list[np.ndarray] = []
    depth0 = 0
    if top:
        lines += ["ROOT Reference", "{", "\tOFFSET 0 0 0",
                  "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation"]
        cols.append(np.zeros((frames, 6)))
        depth0 = 1
    kids = {j: [c for c in range(J) if par[c] == j] for j in range(J)}

    def pos_cols(j):
        return root_file if par[j] < 0 else np.broadcast_to(f_off[j], (frames, 3))

    def emit(j, d):
        ind = "\t" * d
        if ends[j]:
            lines.extend([f"{ind}End Site", f"{ind}{{", f"{ind}\tOFFSET " + " ".join(f"{v:.9g}" for v in f_off[j]),
                          f"{ind}}}"])
            return
        kw = "ROOT" if (d == 0) else "JOINT"
        o = np.zeros(3) if par[j] < 0 else f_off[j]  # the root's position is all in its channels
        lines.extend([f"{ind}{kw} {names[j]}", f"{ind}{{", f"{ind}\tOFFSET " + " ".join(f"{v:.9g}" for v in o)])
        rch = [f"{a}rotation" for a in orders[j]]
        pch = ["Xposition", "Yposition", "Zposition"]
        if par[j] < 0 or layout in ("all6", "top", "rotfirst"):
            chs = rch + pch if layout == "rotfirst" else pch + rch
            pv = pos_cols(j)
            blocks = [eul[j], pv] if layout == "rotfirst" else [pv, eul[j]]
        else:
            chs = rch
            blocks = [eul[j]]
        lines.append(f"{ind}\tCHANNELS {len(chs)} " + " ".join(chs))
        cols.extend(blocks)
        for c in kids[j]:
            emit(c, d + 1)
        lines.append(f"{ind}}}")

    emit(0, depth0)
    if top:
        lines.append("}")
    data = np.concatenate(cols, axis=1)
    lines += ["MOTION", f"Frames: {frames}", f"Frame Time: {1.0 / fps:.9g}"]
    lines += [" ".join(f"{v:.9g}" for v in row) for row in data]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    parts = {p: names[idx[p]] for p in kept}
    return Rig(path=path, names=names, parts=parts, positions=P, fps=fps)
