"""Which joints of a skeleton are the humanoid's keypoints (body parts): exact name tables and the automatic
mapping of any humanoid rig.

:func:`detect_convention` gives a skeleton's :class:`Convention`: :data:`ASF` (the Acclaim skeletons of HDM05
and CMU) or :data:`CGSPEED` (the cgspeed BVH conversion of CMU) where the skeleton has every joint they name and
no user joint map, else the automatic mapping; :func:`rest_change` its canonical standing rest where its zero
pose is none (:mod:`physaug.kinematics.rest`). Both are cached per skeleton object.

:func:`auto_keypoints` finds, for each humanoid keypoint (:data:`KEYPOINTS`), the source
joint that is it:

1. **by names**: the joint names are normalised (namespace ``mixamorig:``/``Character1_``, prefixes
   ``CC_Base_``, ``Bip01``, ``DEF-``, case and separators dropped), a side is read from the affixes
   (``Left``/``Right``, ``L_``/``R_``, ``_l``/``_r``, ``.L``/``.R``, ``l_``/``r_``, ``left_``/``right_``) and the
   rest is matched against the words the common families use for each part (CMU/Acclaim, cgspeed,
   MotionBuilder/HumanIK ``LeftUpLeg``, Mixamo, iClone ``CC_Base_``, SMPL-24, LAFAN1, Unreal, Blender);
2. **by topology and rest geometry** where names fail: the pelvis is the joint where two leg chains and a
   spine part, the chest the spine joint where two arm chains and the neck part; along each limb chain the two
   longest consecutive bones are the thigh and shin (upper arm and forearm); left is the side the figure's
   left points to (up x forward, forward from the feet);
3. a **user joint map** (``skeleton.meta["joint_map"]``, from a TOML file: :func:`load_joint_map`) overrides both.

Keypoints with no joint of their own (a toe tip, a head top, a fingertip) take the nearest joint down the chain
as a **stand-in**; :class:`AutoMap` records which (``stand_ins``), and where each keypoint came from
(``how``: ``"names"``, ``"topology"``, ``"user"``, ``"stand-in"``). A skeleton without two legs, a spine with a
head and two arms gets one :class:`MappingError` naming what is missing.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from physaug.errors import PhysaugError
from physaug.kinematics.fk import rest_positions
from physaug.types import Skeleton


#: the humanoid's keypoints (:data:`physaug.humanoid.mjcf.KEYPOINTS`, which the tests check against)
KEYPOINTS = ("pelvis", "abdomen", "chest", "neck", "head_top",
             "hip_l", "knee_l", "ankle_l", "toe_l", "toe_end_l", "hip_r", "knee_r", "ankle_r", "toe_r", "toe_end_r",
             "shoulder_l", "elbow_l", "wrist_l", "hand_end_l", "shoulder_r", "elbow_r", "wrist_r", "hand_end_r")


class MappingError(PhysaugError, ValueError):
    """A skeleton cannot be mapped onto the humanoid."""


#: body-part names accepted beside keypoint names (IK specs, joint maps): part -> keypoint
PART_ALIASES: dict[str, str] = {"pelvis": "pelvis", "hips": "pelvis", "abdomen": "abdomen", "spine": "abdomen",
                                "chest": "chest", "neck": "neck", "head": "neck", "head_top": "head_top"}
for _s, _side in (("l", "left"), ("r", "right")):
    for _kp, _parts in (("hip", ("hip", "thigh")), ("knee", ("knee", "shin")), ("ankle", ("ankle", "foot")),
                        ("toe", ("toe", "toes", "ball")), ("toe_end", ("toe_tip", "toe_end")),
                        ("shoulder", ("shoulder", "upper_arm")), ("elbow", ("elbow", "forearm")),
                        ("wrist", ("wrist", "hand")), ("hand_end", ("hand_end", "fingertip", "hand_tip"))):
        PART_ALIASES[f"{_kp}_{_s}"] = f"{_kp}_{_s}"
        for _p in _parts:
            PART_ALIASES[f"{_side}_{_p}"] = f"{_kp}_{_s}"
            PART_ALIASES[f"{_p}_{_s}"] = f"{_kp}_{_s}"


def keypoint_of(part: str) -> str | None:
    """The humanoid keypoint a body-part name (``left_toe_tip``, ``hip_l``, ``pelvis``) names, else ``None``."""
    return PART_ALIASES.get(part.strip().lower().replace("-", "_").replace(" ", "_"))


@dataclass(frozen=True)
class AutoMap:
    """A skeleton's mapping: humanoid keypoint -> source joint name, and where each came from."""

    keypoints: Mapping[str, str]
    how: Mapping[str, str]  #: keypoint -> "names" | "topology" | "user" | "stand-in"
    stand_ins: Mapping[str, str] = field(default_factory=dict)  #: keypoint -> why a stand-in was taken
    method: str = "names"  #: "names", "topology" or "user" (the main source)


# ---------------------------------------------------------------- names
_PREFIXES = re.compile(r"^(mixamorig\d*|character\d*|cc_base|bip\d*|def|org|mch|b|bn|jnt|j|sk|skel|rig|armature)"
                       r"(?=[_\-. ]|$)[_\-. ]?", re.I)


def _strip(name: str) -> str:
    n = name.split(":")[-1].split("|")[-1]
    for _ in range(2):
        n2 = _PREFIXES.sub("", n)
        if n2 == n:
            break
        n = n2
    return n


_SIDE_PATTERNS = [
    (re.compile(r"^(left|right)[_\-. ]?(.+)$", re.I), 1, 2),
    (re.compile(r"^(.+?)[_\-. ]?(left|right)$", re.I), 2, 1),
    (re.compile(r"^([lr])[_\-. ](.+)$", re.I), 1, 2),
    (re.compile(r"^(.+?)[_\-. ]([lr])$", re.I), 2, 1),
    (re.compile(r"^(L|R)([A-Z].+)$"), 1, 2),
]
#: Acclaim names: a bare l/r before the bone's name
_ACCLAIM = {"hipjoint", "femur", "tibia", "foot", "toes", "clavicle", "humerus", "radius", "wrist", "hand", "fingers",
            "thumb"}


def _side_and_core(name: str) -> tuple[str | None, str]:
    n = _strip(name)
    for pat, si, ci in _SIDE_PATTERNS:
        m = pat.match(n)
        if m:
            side = m.group(si)[0].lower()
            return side, _core(m.group(ci))
    low = n.lower()
    if low[:1] in "lr" and low[1:] in _ACCLAIM:
        return low[0], low[1:]
    return None, _core(n)


def _core(s: str) -> str:
    return re.sub(r"[^a-z0-9]", "", s.lower())


#: per sided keypoint: the core words that name it, in priority order
_SIDED_WORDS = {
    "hip": ("upleg", "upperleg", "thigh", "femur", "hip", "leg1"),
    "knee": ("leg", "calf", "shin", "knee", "lowerleg", "tibia", "shank", "leg2"),
    "ankle": ("ankle", "foot"),
    "toe": ("toebase", "toe", "toes", "ball", "toe0", "toe1", "foot"),
    "toe_end": ("toeend", "toesend", "toetip", "toebaseend", "toe0nub", "toenub", "toeend1", "toe1end"),
    "shoulder": ("upperarm", "humerus", "arm", "shoulder"),
    "elbow": ("forearm", "lowerarm", "elbow", "radius", "arm2"),
    "wrist": ("wrist", "hand"),
}
_PELVIS_WORDS = ("hips", "hip", "pelvis")
_HEAD_WORDS = ("head", "skull")
_NECK_WORDS = ("neck", "neck1", "neck01", "necktwist01", "lowerneck", "neck0")
_HEADTOP_WORDS = ("headtopend", "headend", "headtop", "headnub", "headtip")


def _by_names(sk: Skeleton) -> dict[str, int]:
    """Keypoint -> joint index for the sided limb joints, the pelvis, neck and head, found by names."""
    side_core = [_side_and_core(n) for n in sk.joint_names]
    found: dict[str, int] = {}
    for s in "lr":
        cores = {c: j for j, (sd, c) in reversed(list(enumerate(side_core))) if sd == s}
        used: set[int] = set()
        for kp in ("hip", "knee", "ankle", "toe", "toe_end", "shoulder", "elbow", "wrist"):
            for w in _SIDED_WORDS[kp]:
                j = cores.get(w)
                if j is None or j in used:
                    continue
                if kp == "knee" and w == "leg" and "upleg" not in cores and "upperleg" not in cores:
                    continue  # "leg" is the shin only beside an "upleg"
                if kp == "shoulder" and w == "shoulder" and any(x in cores for x in ("upperarm", "humerus", "arm")):
                    continue
                if kp == "toe" and w == "foot" and "ankle" not in cores:
                    continue  # SMPL: the foot below an ankle is the toe
                if kp == "ankle" and w == "foot" and "ankle" in cores:
                    continue
                if kp == "wrist" and w == "hand" and "wrist" in cores and "radius" not in cores:
                    continue
                if kp == "wrist" and w == "wrist" and "radius" in cores and "hand" in cores:
                    continue  # Acclaim: lradius, lwrist (a short bone), lhand: the hand joint is the table's wrist
                if kp == "shoulder" and w == "arm" and cores.get("shoulder") is None and "upperarm" in cores:
                    continue
                found[f"{kp}_{s}"] = j
                used.add(j)
                break
    central = [(j, c) for j, (sd, c) in enumerate(side_core) if sd is None]
    for kp, words in (("head", _HEAD_WORDS), ("neck", _NECK_WORDS), ("head_top", _HEADTOP_WORDS)):
        for w in words:
            js = [j for j, c in central if c == w]
            if js:
                found[kp] = js[0]
                break
    if "hip_l" in found and "hip_r" in found:
        lca = _lca(sk, found["hip_l"], found["hip_r"])
        anc = _ancestors(sk, lca)
        named = [j for j in anc if side_core[j][0] is None and side_core[j][1] in _PELVIS_WORDS]
        found["pelvis"] = named[-1] if named else lca
    return found


# ---------------------------------------------------------------- tree helpers
def _ancestors(sk: Skeleton, j: int) -> list[int]:
    """``j`` and its ancestors, ``j`` first."""
    out = [j]
    while sk.parents[out[-1]] != -1:
        out.append(sk.parents[out[-1]])
    return out


def _lca(sk: Skeleton, a: int, b: int) -> int:
    sa = set(_ancestors(sk, a))
    for j in _ancestors(sk, b):
        if j in sa:
            return j
    return 0


def _path(sk: Skeleton, a: int, b: int) -> list[int]:
    """Joints from ancestor ``a`` down to ``b`` (inclusive)."""
    up = _ancestors(sk, b)
    if a not in up:
        return []
    return up[:up.index(a) + 1][::-1]


def _descendants(sk: Skeleton, j: int) -> list[int]:
    out, stack = [], [j]
    kids = _children(sk)
    while stack:
        k = stack.pop()
        out.append(k)
        stack.extend(kids[k])
    return out


def _children(sk: Skeleton) -> list[list[int]]:
    kids: list[list[int]] = [[] for _ in range(sk.n_joints)]
    for c, p in enumerate(sk.parents):
        if p >= 0:
            kids[p].append(c)
    return kids


def _farthest(sk: Skeleton, p: np.ndarray, j: int, exclude: set[int] = frozenset()) -> int:
    """The descendant of ``j`` farthest from it in the pose ``p`` (``j`` itself if it has none)."""
    d = [k for k in _descendants(sk, j) if k not in exclude]
    return max(d, key=lambda k: (float(np.linalg.norm(p[k] - p[j])), -k)) if d else j


def _farthest_along(sk: Skeleton, p: np.ndarray, j: int, d: np.ndarray) -> int:
    """The descendant of ``j`` reaching farthest along direction ``d`` from it (``j`` if none goes beyond it):
    the middle toe's tip rather than the big toe's off to the side."""
    n = float(np.linalg.norm(d))
    if n < 1e-9:
        return _farthest(sk, p, j)
    u = d / n
    best = max(_descendants(sk, j), key=lambda k: (float(np.dot(p[k] - p[j], u)), -k))
    return best if float(np.dot(p[best] - p[j], u)) > 1e-4 else j


# ---------------------------------------------------------------- topology
def _branch_len(sk: Skeleton, p: np.ndarray, kids: list[list[int]]) -> np.ndarray:
    """``[J]`` the longest path length (m, pose ``p``) from each joint down to a leaf."""
    L = np.zeros(sk.n_joints)
    for j in reversed(range(sk.n_joints)):
        for c in kids[j]:
            L[j] = max(L[j], L[c] + float(np.linalg.norm(p[c] - p[j])))
    return L


def _deepest_chain(sk: Skeleton, p: np.ndarray, start: int, kids, L) -> list[int]:
    chain = [start]
    while kids[chain[-1]]:
        j = chain[-1]
        chain.append(max(kids[j], key=lambda c: L[c] + float(np.linalg.norm(p[c] - p[j]))))
    return chain


def _limb(chain: list[int], p: np.ndarray) -> tuple[int, int, int, list[int]]:
    """``(proximal, middle, distal, rest of the chain)``: the two longest consecutive bones of a limb chain
    (zero-length bones merged into the joint below)."""
    pts = [chain[0]]
    for j in chain[1:]:
        if np.linalg.norm(p[j] - p[pts[-1]]) > 1e-3:
            pts.append(j)
    if len(pts) < 3:
        raise ValueError("short chain")
    seg = [float(np.linalg.norm(p[b] - p[a])) for a, b in zip(pts, pts[1:])]
    k = max(range(len(seg) - 1), key=lambda i: seg[i] + seg[i + 1])
    return pts[k], pts[k + 1], pts[k + 2], pts[k + 3:]


def _by_topology(sk: Skeleton, p: np.ndarray) -> dict[str, int]:
    """Keypoint -> joint by the tree's shape and the pose ``p [J, 3]`` (a standing pose, any heading)."""
    kids = _children(sk)
    L = _branch_len(sk, p, kids)
    size = float(L[0]) if L[0] > 0 else 1.0
    # limbs: branches at least 25 % of the longest root-to-leaf path
    def long_kids(j):
        return [c for c in kids[j] if L[c] + np.linalg.norm(p[c] - p[j]) > 0.25 * size]

    forks = [j for j in range(sk.n_joints) if len(long_kids(j)) >= 2]
    fork_set = set(forks)

    def limb_kids(j):  # long branches with no fork inside: limbs
        return [c for c in long_kids(j) if not (set(_descendants(sk, c)) & fork_set)]

    cands = [j for j in forks if len(limb_kids(j)) >= 2]
    if len(cands) < 2:
        raise ValueError("fewer than two joints where two limbs branch")

    def away(x, y):  # how far x's limbs reach away from y (legs from the chest: about a leg's length)
        d = p[y] - p[x]
        d = d / max(float(np.linalg.norm(d)), 1e-9)
        return -float(np.mean([np.dot(p[_deepest_chain(sk, p, c, kids, L)[-1]] - p[x], d) for c in limb_kids(x)]))

    pairs = [(a, b) for a in cands for b in cands if a != b]
    pel_fork, chest = max(pairs, key=lambda ab: away(*ab) - away(ab[1], ab[0]))
    legs = sorted(limb_kids(pel_fork), key=lambda c: -L[c])[:2]
    arms_all = sorted(limb_kids(chest), key=lambda c: -L[c])
    # the pelvis joint: where the legs branch, or the ancestor at the same place the spine leaves from
    top = _lca(sk, pel_fork, chest)
    pel = top if np.linalg.norm(p[top] - p[pel_fork]) < 0.05 * size else pel_fork
    head_kid = None
    if len(arms_all) > 2:  # the neck among the long branches: the shortest (head and neck against whole arms)
        head_kid = min(arms_all, key=lambda c: L[c] + float(np.linalg.norm(p[c] - p[chest])))
    arms = [c for c in arms_all if c != head_kid][:2]
    if len(legs) < 2 or len(arms) < 2:
        raise ValueError("two legs and two arms not found")
    if head_kid is None:
        rest = [c for c in kids[chest] if c not in arms and c not in _ancestors(sk, pel)]
        if not rest:
            raise ValueError("no neck")
        head_kid = max(rest, key=lambda c: L[c])
    out: dict[str, int] = {"pelvis": pel, "chest": chest, "neck": head_kid}
    out["head_top"] = _deepest_chain(sk, p, head_kid, kids, L)[-1]
    pth = _path(sk, pel, chest)
    if len(pth) > 2:
        out["abdomen"] = pth[1]
    limbs = {}
    for nm, roots in (("leg", legs), ("arm", arms)):
        for r in roots:
            ch = _deepest_chain(sk, p, r, kids, L)
            limbs.setdefault(nm, []).append((r, _limb(ch, p)))
    # chirality: up from pelvis to chest, forward from the ankles to the toes
    up = p[chest] - p[pel]
    fwd = np.zeros(3)
    for _, (h, k, a, rest) in limbs["leg"]:
        if rest:
            fwd += p[rest[0]] - p[a]
    fwd -= np.dot(fwd, up) / max(np.dot(up, up), 1e-12) * up
    left = np.cross(up, fwd)
    if np.linalg.norm(left) < 1e-9:
        raise ValueError("no forward direction (feet without toes)")
    for nm, names in (("leg", ("hip", "knee", "ankle")), ("arm", ("shoulder", "elbow", "wrist"))):
        (r0, l0), (r1, l1) = limbs[nm]
        first_left = np.dot(p[l0[0]] - p[l1[0]], left) > 0
        for side, (a, b, c, rest) in (("l", l0 if first_left else l1), ("r", l1 if first_left else l0)):
            out[f"{names[0]}_{side}"], out[f"{names[1]}_{side}"], out[f"{names[2]}_{side}"] = a, b, c
            if nm == "leg":
                if rest:
                    out[f"toe_{side}"] = rest[0]
                if len(rest) > 1:
                    out[f"toe_end_{side}"] = rest[-1]
            elif rest:
                out[f"hand_end_{side}"] = rest[-1]
    for s in "lr":  # an upright figure: each leg runs against the spine (a quadruped's hang across it)
        leg = p[out[f"ankle_{s}"]] - p[out[f"hip_{s}"]]
        c = float(np.dot(leg, up) / max(np.linalg.norm(leg) * np.linalg.norm(up), 1e-12))
        if c > -0.5:
            raise ValueError("its leg chains do not run opposite its spine (hip to ankle against pelvis to chest)")
    return out


# ---------------------------------------------------------------- assembly
_CORE = ("pelvis", "neck", "hip_l", "knee_l", "ankle_l", "hip_r", "knee_r", "ankle_r", "shoulder_l", "elbow_l",
         "wrist_l", "shoulder_r", "elbow_r", "wrist_r")


def _complete(sk: Skeleton, p: np.ndarray, found: dict[str, int], how: dict[str, str],
              stand: dict[str, str], head: int | None = None) -> None:
    """The spine and the tips from the core keypoints (``head``: the head joint, where names found one);
    stand-ins where the rig has no joint of its own."""
    if "chest" not in found:
        found["chest"] = _lca(sk, found["shoulder_l"], found["shoulder_r"])
        how["chest"] = "topology"
    if "abdomen" not in found:
        pth = _path(sk, found["pelvis"], found["chest"])
        if len(pth) > 2:
            found["abdomen"], how["abdomen"] = pth[1], "topology"
        else:
            found["abdomen"], how["abdomen"] = found["pelvis"], "stand-in"
            stand["abdomen"] = "no spine joint between the pelvis and the chest: the pelvis joint stands in"
    for s in "lr":
        a = found[f"ankle_{s}"]
        if f"toe_{s}" not in found:
            kids = [k for k in _children(sk)[a]]
            if kids:
                t = max(kids, key=lambda k: float(np.linalg.norm(p[_farthest(sk, p, k)] - p[a])))
                found[f"toe_{s}"], how[f"toe_{s}"] = t, "topology"
            else:
                found[f"toe_{s}"], how[f"toe_{s}"] = a, "stand-in"
                stand[f"toe_{s}"] = "no toe joint: the ankle stands in"
        t = found[f"toe_{s}"]
        if f"toe_end_{s}" not in found:
            e = _farthest_along(sk, p, t, p[t] - p[a])
            if e != t:
                found[f"toe_end_{s}"], how[f"toe_end_{s}"] = e, "topology"
                if sk.rot_orders[e] or _children(sk)[e]:
                    how[f"toe_end_{s}"] = "stand-in"
                    stand[f"toe_end_{s}"] = f"no toe tip: the last joint down the toe, {sk.joint_names[e]}, stands in"
            else:
                found[f"toe_end_{s}"], how[f"toe_end_{s}"] = t, "stand-in"
                stand[f"toe_end_{s}"] = f"no toe tip: the toe joint {sk.joint_names[t]} stands in"
        w = found[f"wrist_{s}"]
        if f"hand_end_{s}" not in found:
            e = _farthest(sk, p, w)
            found[f"hand_end_{s}"], how[f"hand_end_{s}"] = e, "topology"
            if e == w:
                how[f"hand_end_{s}"] = "stand-in"
                stand[f"hand_end_{s}"] = f"no hand joints below the wrist: {sk.joint_names[w]} stands in"
    if "head_top" not in found:
        h = head if head is not None else found["neck"]
        e = _farthest(sk, p, h)
        found["head_top"], how["head_top"] = e, "topology"
        if e == h or sk.rot_orders[e] or _children(sk)[e]:
            how["head_top"] = "stand-in"
            stand["head_top"] = f"no head-top end: {sk.joint_names[e]} (farthest below the head) stands in"


def _user_map(sk: Skeleton, jm: Mapping[str, str]) -> dict[str, int]:
    out = {}
    for k, v in jm.items():
        kp = k if k in KEYPOINTS else keypoint_of(k)
        if kp is None:
            raise MappingError(f"joint map: {k!r} is not a humanoid keypoint or body part "
                               f"(keypoints: {', '.join(KEYPOINTS)})")
        if v not in sk.joint_names:
            raise MappingError(f"joint map: {k} = {v!r}: skeleton {sk.name!r} has no joint {v!r}")
        out[kp] = sk.joint_names.index(v)
    return out


def auto_keypoints(skeleton: Skeleton, pose: np.ndarray | None = None) -> AutoMap:
    """The mapping of ``skeleton`` onto the humanoid keypoints (see the module doc).

    ``pose``: ``[J, 3]`` joint positions of a standing pose for the topology fallback (default: the
    skeleton's pose hint, else its rest pose)."""
    sk = skeleton
    p = _reference_pose(sk) if pose is None else np.asarray(pose, dtype=float)
    how: dict[str, str] = {}
    stand: dict[str, str] = {}
    user = _user_map(sk, sk.meta.get("joint_map") or {})
    found = {k: j for k, j in _by_names(sk).items() if k in KEYPOINTS or k == "head"}
    for k in found:
        how[k] = "names"
    method = "names"
    if any(k not in found and k not in user for k in _CORE):
        try:
            topo = _by_topology(sk, p)
        except ValueError as e:
            topo, why = {}, str(e)
        else:
            why = ""
        missing = [k for k in _CORE if k not in found and k not in topo and k not in user]
        if missing:
            raise MappingError(
                f"skeleton {sk.name!r} cannot be mapped onto the humanoid: no {', '.join(missing)} found by joint "
                f"names, nor by its shape ({why or 'the chains found do not give them'}); a humanoid needs a "
                "pelvis with two legs (hip, knee, ankle), a spine to a neck and two arms (shoulder, elbow, wrist). "
                "Give the joints in a joint map (--map FILE.toml)")
        # the topology's answer replaces the names' where the names are incomplete
        found = dict(topo)
        how = {k: "topology" for k in topo}
        method = "topology"
    for k, j in user.items():
        found[k] = j
        how[k] = "user"
    if user:
        method = "user" if len(user) >= len(_CORE) else method
    head = found.pop("head", None)
    how.pop("head", None)
    _complete(sk, p, found, how, stand, head)
    return AutoMap(keypoints={k: sk.joint_names[found[k]] for k in KEYPOINTS},
                   how={k: how.get(k, "names") for k in KEYPOINTS}, stand_ins=dict(stand), method=method)


def _reference_pose(sk: Skeleton) -> np.ndarray:
    """``[J, 3]`` the skeleton's pose hint (a standing frame, where the format reader kept one), else its rest."""
    from physaug import rotations as R
    from physaug.tree_fk import tree_fk

    hint = sk.meta.get("pose_hint")
    if hint is not None:
        q = R.normalize(np.asarray(hint, dtype=float))
        if q.shape == (sk.n_joints, 4):
            return tree_fk(sk.parents, sk.offsets, q[None])[0][0]
    return rest_positions(sk)


def load_joint_map(path: str | Path) -> dict[str, str]:
    """A user joint map (:func:`physaug.io.jointmap.read_joint_map`) whose names are all humanoid keypoints
    or body parts, e.g. ``hip_l = "Thigh_L"`` or ``left_toe_tip = "Toe_L_end"``."""
    from physaug.errors import FormatError
    from physaug.io.jointmap import read_joint_map

    out = read_joint_map(path)
    for k in out:
        if k not in KEYPOINTS and keypoint_of(k) is None:
            raise FormatError(path, f"joint map: {k!r} is not a humanoid keypoint or body part "
                                    f"(keypoints: {', '.join(KEYPOINTS)})")
    return out


# ---------------------------------------------------------------- the mapping of a skeleton
@dataclass(frozen=True)
class Convention:
    name: str
    keypoints: Mapping[str, str]  #: humanoid keypoint -> source joint name
    how: Mapping[str, str] = field(default_factory=dict)  #: keypoint -> "table", "names", "topology", "user", "stand-in"
    stand_ins: Mapping[str, str] = field(default_factory=dict)  #: keypoint -> why a stand-in joint is used


def _sided(table_l: dict[str, str], left: str, right: str) -> dict[str, str]:
    out = {}
    for k, v in table_l.items():
        out[f"{k}_l"] = v.format(s=left)
        out[f"{k}_r"] = v.format(s=right)
    return out


ASF = Convention("asf", {
    "pelvis": "root", "abdomen": "lowerback", "chest": "thorax", "neck": "lowerneck", "head_top": "head_end",
    **_sided({"hip": "{s}femur", "knee": "{s}tibia", "ankle": "{s}foot", "toe": "{s}toes", "toe_end": "{s}toes_end",
              "shoulder": "{s}humerus", "elbow": "{s}radius", "wrist": "{s}hand", "hand_end": "{s}fingers_end"},
             "l", "r"),
})
CGSPEED = Convention("cgspeed_bvh", {
    "pelvis": "Hips", "abdomen": "LowerBack", "chest": "Spine1", "neck": "Neck", "head_top": "Head_end",
    **_sided({"hip": "{s}UpLeg", "knee": "{s}Leg", "ankle": "{s}Foot", "toe": "{s}ToeBase",
              "toe_end": "{s}ToeBase_end", "shoulder": "{s}Arm", "elbow": "{s}ForeArm", "wrist": "{s}Hand",
              "hand_end": "{s}HandIndex1_end"}, "Left", "Right"),
})
CONVENTIONS: tuple[Convention, ...] = (ASF, CGSPEED)


_CACHE: dict[int, tuple[Skeleton, Convention]] = {}


def detect_convention(skeleton: Skeleton) -> Convention:
    """The mapping of a skeleton onto the humanoid: an exact name table (:data:`CONVENTIONS`) where the skeleton
    has all its joints and no user joint map, else the automatic mapping; raises :class:`MappingError` naming
    what is missing."""
    hit = _CACHE.get(id(skeleton))
    if hit is not None and hit[0] is skeleton:
        return hit[1]
    conv = _detect(skeleton)
    if len(_CACHE) > 256:
        _CACHE.clear()
    _CACHE[id(skeleton)] = (skeleton, conv)
    return conv


def _detect(skeleton: Skeleton) -> Convention:
    names = set(skeleton.joint_names)
    best, best_missing = None, None
    for c in CONVENTIONS:
        missing = [v for v in c.keypoints.values() if v not in names]
        if not missing and not skeleton.meta.get("joint_map"):
            return c
        if best_missing is None or len(missing) < len(best_missing):
            best, best_missing = c, missing
    try:
        am = auto_keypoints(skeleton)
    except MappingError as e:
        raise MappingError(f"{e}; the closest name table, {best.name!r}, lacks joints {best_missing} "
                           "(tables: " + ", ".join(c.name for c in CONVENTIONS) + ")") from None
    return Convention(am.method, am.keypoints, am.how, am.stand_ins)


def rest_change(skeleton: Skeleton):
    """The :class:`~physaug.kinematics.rest.RestChange` to a canonical standing rest for a skeleton whose rest
    pose is no standing figure, else ``None`` (the rest pose is used as it is)."""
    hit = _REST.get(id(skeleton))
    if hit is not None and hit[0] is skeleton:
        return hit[1]
    from physaug.kinematics.rest import canonical_rest, is_standing

    c = detect_convention(skeleton)
    p = rest_positions(skeleton)
    kp = {k: p[skeleton.index(v)] for k, v in c.keypoints.items()}
    rc = None
    if not is_standing(kp):
        hint = skeleton.meta.get("pose_hint")
        start = np.asarray(hint, dtype=float) if hint is not None else None
        if start is not None and start.shape != (skeleton.n_joints, 4):
            start = None
        rc = canonical_rest(skeleton, c.keypoints, start)
    if len(_REST) > 256:
        _REST.clear()
    _REST[id(skeleton)] = (skeleton, rc)
    return rc


_REST: dict[int, tuple[Skeleton, object]] = {}
