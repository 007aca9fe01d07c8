"""The automatic mapping onto the humanoid: every naming family by names, unnamed rigs by their shape, a user
joint map over both, one clear error for a skeleton that is no humanoid; rigs whose zero pose is no standing
figure measured in a canonical rest with every position unchanged."""
import numpy as np
import pytest

from physaug.humanoid import MAPPED_KEYPOINTS, Retargeter, build_humanoid, detect_convention
from physaug.kinematics.bodymap import MappingError, auto_keypoints, keypoint_of, load_joint_map
from physaug.humanoid.keypoints import ASF, CGSPEED, rest_change, skeleton_keypoints
from physaug.kinematics.rest import is_standing
from physaug.io import load_bvh, load_motion
from physaug.types import Skeleton, make_skeleton
from rigs import FAMILIES, PART_KEYPOINT, write_rig


def _expected(rig):
    return {PART_KEYPOINT[p]: n for p, n in rig.parts.items() if p in PART_KEYPOINT}


@pytest.mark.parametrize("family", sorted(FAMILIES))
@pytest.mark.parametrize("variant", [("root6", "ZYX", "y", False, 0.0), ("top", "mixed", "z", True, 120.0)])
def test_every_family_maps_to_the_right_joints(tmp_path, family, variant):
    layout, order, up, bone_local, facing = variant
    rig = write_rig(tmp_path / "r.bvh", family, layout, order, "cm", up, bone_local, facing_deg=facing)
    conv = detect_convention(load_bvh(rig.path).skeleton)
    assert conv.name == ("topology" if family == "opaque" else "names")
    want = _expected(rig)
    got = {k: conv.keypoints[k] for k in want}
    assert got == want
    assert not conv.stand_ins  # every part has its own joint or End Site in these rigs


def test_tables_unchanged_and_names_agree_with_them(cmu_walk, shared_data):
    """The exact tables still win for CMU ASF and cgspeed; the name matcher finds the same joints."""
    bvh = load_bvh(shared_data / "cmu/bvh_cgspeed/02_05.bvh")
    for m, table in ((cmu_walk, ASF), (bvh, CGSPEED)):
        assert detect_convention(m.skeleton) is table
        assert rest_change(m.skeleton) is None  # their rest poses stand: nothing re-expressed
        auto = auto_keypoints(m.skeleton)
        diff = {k: (auto.keypoints[k], v) for k, v in table.keypoints.items() if auto.keypoints[k] != v}
        assert not diff or set(diff) <= {"hand_end_l", "hand_end_r"}, diff


def test_stand_ins_are_reported(tmp_path):
    rig = write_rig(tmp_path / "r.bvh", "lafan", "root6")
    text = rig.path.read_text()
    # cut the toe End Sites and the hand End Sites: the toe and wrist joints stand in for the tips
    import re

    for j in ("LeftToe", "RightToe", "LeftHand", "RightHand"):
        text = re.sub(rf"(JOINT {j}\n(\t*)\{{\n\t*OFFSET[^\n]*\n\t*CHANNELS[^\n]*\n)\t*End Site\n\t*\{{\n\t*OFFSET[^\n]*\n\t*\}}\n",
                      r"\1", text)
    p = tmp_path / "cut.bvh"
    p.write_text(text)
    conv = detect_convention(load_bvh(p).skeleton)
    assert conv.keypoints["toe_end_l"] == "LeftToe" and conv.how["toe_end_l"] == "stand-in"
    assert conv.keypoints["hand_end_r"] == "RightHand" and "stands in" in conv.stand_ins["hand_end_r"]


def test_user_joint_map_overrides(tmp_path):
    rig = write_rig(tmp_path / "r.bvh", "cgspeed", "root6")
    m = load_bvh(rig.path)
    (tmp_path / "map.toml").write_text('[joints]\nleft_toe_tip = "LeftToeBase"\nneck = "Spine1"\n')
    jm = load_joint_map(tmp_path / "map.toml")
    sk = m.skeleton.replace(meta={**m.skeleton.meta, "joint_map": jm})
    conv = detect_convention(sk)
    assert conv.keypoints["toe_end_l"] == "LeftToeBase" and conv.how["toe_end_l"] == "user"
    assert conv.keypoints["neck"] == "Spine1" and conv.how["neck"] == "user"
    assert conv.keypoints["hip_l"] == "LeftUpLeg" and conv.how["hip_l"] == "names"
    bad = m.skeleton.replace(meta={**m.skeleton.meta, "joint_map": {"hip_l": "NoSuchJoint"}})
    with pytest.raises(MappingError, match="NoSuchJoint"):
        detect_convention(bad)
    (tmp_path / "bad.toml").write_text('[joints]\nelbow_x = "LeftArm"\n')
    with pytest.raises(Exception, match="bad.toml.*elbow_x"):
        load_joint_map(tmp_path / "bad.toml")


def test_body_part_names():
    assert keypoint_of("left_toe_tip") == "toe_end_l"
    assert keypoint_of("right_hip") == "hip_r"
    assert keypoint_of("Pelvis") == "pelvis"
    assert keypoint_of("hand_r") == "wrist_r"
    assert keypoint_of("LeftUpLeg") is None


def _hand() -> Skeleton:
    names, par, off = ["wrist"], [-1], [[0, 1, 0]]
    for f, x in enumerate((-0.04, -0.02, 0.0, 0.02, 0.04)):
        base = len(names)
        names += [f"f{f}a", f"f{f}b", f"f{f}c"]
        par += [0, base, base + 1]
        off += [[x, 0.08, 0], [0, 0.04, 0], [0, 0.03, 0]]
    return make_skeleton(names, par, off, name="hand")


def _quadruped() -> Skeleton:
    names = ["hips", "spine", "chest", "neck", "head", "tail"]
    par = [-1, 0, 1, 2, 3, 0]
    off = [[0, 0.6, 0], [0, 0, 0.3], [0, 0, 0.3], [0, 0.1, 0.15], [0, 0.05, 0.15], [0, 0, -0.3]]
    for leg, at, x in (("hl", 0, 0.1), ("hr", 0, -0.1), ("fl", 2, 0.1), ("fr", 2, -0.1)):
        b = len(names)
        names += [f"{leg}1", f"{leg}2", f"{leg}3", f"{leg}4"]
        par += [at, b, b + 1, b + 2]
        off += [[x, -0.05, 0], [0, -0.25, 0], [0, -0.25, 0], [0, -0.05, 0.05]]
    return make_skeleton(names, par, off, name="dog")


@pytest.mark.parametrize("make", [_hand, _quadruped])
def test_non_humanoid_gets_one_error_naming_what_is_missing(make):
    with pytest.raises(MappingError) as e:
        detect_convention(make())
    msg = str(e.value)
    assert "cannot be mapped onto the humanoid" in msg and "wrist_l" in msg and "--map" in msg


def test_rest_change_keeps_positions_and_stands(tmp_path):
    rig = write_rig(tmp_path / "r.bvh", "iclone", "root6", "mixed", "cm", "y", True)
    m = load_bvh(rig.path)
    rc = rest_change(m.skeleton)
    assert rc is not None  # bones in their own frames: the zero pose is no figure
    fwd = rc.forward(m)
    np.testing.assert_allclose(fwd.positions(), m.positions(), atol=1e-9)
    back = rc.backward(fwd)
    assert back.skeleton is m.skeleton
    np.testing.assert_allclose(back.positions(), m.positions(), atol=1e-9)
    assert is_standing(skeleton_keypoints(m.skeleton))


@pytest.mark.parametrize("family,bone_local", [("iclone", True), ("smpl", False), ("opaque", True)])
def test_retarget_round_trip_on_new_rigs(tmp_path, family, bone_local):
    """Through the humanoid and back, given the source: every joint returns; without it, the mapped joints
    within a few cm (the clavicles, moved by the synthetic motion, are not humanoid bodies)."""
    rig = write_rig(tmp_path / "r.bvh", family, "top", "ZXY", "cm", "z", bone_local, frames=30)
    m = load_bvh(rig.path)
    hum = build_humanoid(m.skeleton)
    rt = Retargeter(hum, m.skeleton)
    assert rt.same_proportions
    ref = rt.to_reference(m)
    back = rt.to_motion(ref.qpos, m.fps, offset=ref.offset, like=m)
    assert back.skeleton is m.skeleton
    np.testing.assert_allclose(back.positions(), m.positions(), atol=1e-6)
    plain = rt.to_motion(ref.qpos, m.fps, offset=ref.offset)
    err = np.linalg.norm(rt.mapped_positions(plain) - rt.mapped_positions(m), axis=-1)
    legs = [MAPPED_KEYPOINTS.index(k) for k in MAPPED_KEYPOINTS if k[:3] in ("hip", "kne", "ank", "pel")]
    assert err[:, legs].max() < 1e-3
    assert err.max() < 0.10  # the synthetic clavicles and spine bones swing by 18 degrees


@pytest.mark.shared
def test_iclone_clip_maps_and_round_trips(shared_data):
    from physaug.evaluate.plausibility import foot_joints

    m = load_motion(shared_data / "cmu/bvh_iclone_ccbase/002/002_05.bvh").slice(0, 90)
    conv = detect_convention(m.skeleton)
    assert conv.keypoints["pelvis"] == "CC_Base_Hip" and conv.keypoints["knee_l"] == "CC_Base_L_Calf"
    assert conv.keypoints["wrist_r"] == "CC_Base_R_Hand" and conv.keypoints["toe_l"] == "CC_Base_L_ToeBase"
    assert "head_top" in conv.stand_ins
    names = [m.skeleton.joint_names[j] for j in foot_joints(m.skeleton)]
    assert names[:2] == ["CC_Base_L_Foot", "CC_Base_L_ToeBase"]
    hum = build_humanoid(m.skeleton, height=None)
    assert 1.6 < hum.height < 1.9
    rt = Retargeter(hum, m.skeleton)
    ref = rt.to_reference(m)
    back = rt.to_motion(ref.qpos, m.fps, offset=ref.offset, like=m)
    np.testing.assert_allclose(back.positions(), m.positions(), atol=1e-6)


def test_map_command_prints_the_mapping(tmp_path, capsys, caplog, monkeypatch):
    from physaug.cli import main

    monkeypatch.setenv("PHYSAUG_JOINT_MAP", "")
    rig = write_rig(tmp_path / "r.bvh", "unreal", "all6", "ZXY", "cm", "z")
    assert main(["map", str(rig.path)]) == 0
    out = capsys.readouterr().out
    assert "mapped by names" in out and "Z up" in out
    assert [ln for ln in out.splitlines() if ln.split()[:1] == ["knee_l"]][0].split()[2] == "calf_l"
    (tmp_path / "m.toml").write_text('[joints]\nleft_knee = "thigh_l"\n')
    assert main(["map", str(rig.path), "--map", str(tmp_path / "m.toml"), "--json"]) == 0
    import json

    d = json.loads(capsys.readouterr().out)
    row = [r for r in d["rows"] if r["keypoint"] == "knee_l"][0]
    assert row["joint"] == "thigh_l" and row["how"] == "user" and d["joint_map_file"].endswith("m.toml")
    # a map file beside the motion applies without --map
    (tmp_path / "r.bvh.map.toml").write_text('[joints]\nright_knee = "thigh_r"\n')
    assert main(["map", str(rig.path), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert [r for r in d["rows"] if r["keypoint"] == "knee_r"][0]["how"] == "user"
    # a hand: one error naming what is missing, exit status 1
    from physaug.io import save_motion
    from physaug.types import Motion
    from physaug import rotations as R

    sk = _hand()
    save_motion(Motion(sk, 30.0, np.zeros((2, 3)) + [0, 1, 0], R.identity((2, sk.n_joints))), tmp_path / "hand.bvh")
    assert main(["map", str(tmp_path / "hand.bvh")]) == 1
    assert "cannot be mapped onto the humanoid" in caplog.text


def test_keypoint_list_and_directions_are_the_humanoids():
    from physaug.humanoid import mjcf
    from physaug.humanoid.anthropometry import default_keypoints
    from physaug.kinematics import bodymap, rest

    assert bodymap.KEYPOINTS == mjcf.KEYPOINTS
    ref = default_keypoints()
    for a, b, d in rest._SEGMENTS:
        v = ref[b] - ref[a]
        np.testing.assert_allclose(v / np.linalg.norm(v), d, atol=1e-6)
