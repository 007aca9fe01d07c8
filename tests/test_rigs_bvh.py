"""BVH rigs of every naming family, channel layout, unit and up axis: read as the independent writer posed them,
written back as they were read, and read by the reference judge as physaug reads them."""
import sys
from pathlib import Path

import numpy as np
import pytest

from physaug.io import load_bvh, save_bvh
from rigs import FAMILIES, UNITS, W_ZUP, write_rig

CASES = ([(fam, "root6", "ZYX", "cm", "y", False) for fam in FAMILIES]
         + [(fam, lay, "ZXY", "cm", "y", False) for fam in ("cgspeed", "mixamo") for lay in ("all6", "top", "rotfirst")]
         + [("lafan", "root6", "mixed", u, "y", False) for u in ("m", "mm", "inch", "cm2x")]
         + [(fam, lay, "XYZ", "cm", "z", False) for fam in ("unreal", "blender") for lay in ("root6", "top")]
         + [("iclone", "root6", "ZYX", "cm", "y", True), ("smpl", "all6", "YXZ", "m", "z", True),
            ("opaque", "top", "mixed", "inch", "z", True)])


def _ids(c):
    return "-".join(str(x) for x in c[:5]) + ("-bonelocal" if c[5] else "")


def _judge():
    from physaug.io.datasets import shared_data_dir

    tools = shared_data_dir().parent / "tools"
    if not (tools / "judge.py").is_file():
        pytest.skip("the reference judge (../shared/tools) is not present")
    sys.path.insert(0, str(tools))
    import judge

    return judge


def _by_name(m):
    p = m.positions()
    return p[:, [m.skeleton.joint_names.index(n) for n in m.skeleton.joint_names]], list(m.skeleton.joint_names)


@pytest.mark.parametrize("case", CASES, ids=_ids)
def test_rig_reads_as_posed_and_round_trips(tmp_path, case):
    fam, layout, order, unit, up, bone_local = case
    rig = write_rig(tmp_path / "r.bvh", fam, layout, order, unit, up, bone_local)
    m = load_bvh(rig.path)
    sk = m.skeleton
    # the unit a person's height picks (a 2x figure in cm reads as cm: twice a person)
    expect_unit = 0.01 if unit == "cm2x" else UNITS[unit]
    assert sk.meta["bvh_scale"] == pytest.approx(expect_unit)
    assert sk.meta["bvh_up"] == up
    assert bool(sk.meta.get("bvh_top")) == (layout == "top")
    k = expect_unit / UNITS[unit]
    p = m.positions()[:, [sk.joint_names.index(n) for n in rig.names]]
    np.testing.assert_allclose(p, rig.positions * k, atol=1e-6)
    # load -> save -> load: same positions, same channel layout
    save_bvh(m, tmp_path / "back.bvh")
    back = load_bvh(tmp_path / "back.bvh")
    assert back.skeleton.joint_names == sk.joint_names
    assert back.skeleton.meta["bvh_channels"] == sk.meta["bvh_channels"]
    np.testing.assert_allclose(back.positions(), m.positions(), atol=1e-6)


@pytest.mark.parametrize("case", [c for c in CASES if c[1] != "root6" or c[4] == "z"], ids=_ids)
def test_written_rig_agrees_with_the_judge(tmp_path, case):
    """The judge reads the source and the written file to the same positions (in the file's frame)."""
    judge = _judge()
    fam, layout, order, unit, up, bone_local = case
    rig = write_rig(tmp_path / "r.bvh", fam, layout, order, unit, up, bone_local)
    save_bvh(load_bvh(rig.path), tmp_path / "back.bvh")
    a, b = judge.read_bvh(str(rig.path)), judge.read_bvh(str(tmp_path / "back.bvh"))
    assert a["names"] == b["names"]
    np.testing.assert_allclose(b["pos"], a["pos"], atol=1e-4)
    # and physaug's positions are the judge's, in metres and Y up
    m = load_bvh(rig.path)
    pj = a["pos"] * m.skeleton.meta["bvh_scale"]
    if up == "z":
        pj = pj @ W_ZUP.T
    names = m.skeleton.joint_names
    idx = [a["names"].index(n) for n in names if n in a["names"]]
    mine = m.positions()[:, [names.index(n) for n in names if n in a["names"]]]
    np.testing.assert_allclose(mine, pj[:, idx], atol=1e-6)


def test_moving_position_channels_below_the_root_take_their_mean(tmp_path):
    rig = write_rig(tmp_path / "r.bvh", "cgspeed", "all6", "ZYX", "cm", "y", False)
    lines = rig.path.read_text().splitlines()
    i = lines.index("MOTION") + 3
    # the LeftLeg's Yposition channel: find its column
    from physaug.io.bvh import load_bvh as lb

    m = lb(rig.path)
    chs = m.skeleton.meta["bvh_channels"]
    j = m.skeleton.index("LeftLeg")
    col = sum(len(c) for c in chs[:j]) + chs[j].index("yposition")
    for t in range(i, len(lines)):
        v = lines[t].split()
        v[col] = f"{float(v[col]) + (0.5 if t % 2 else -0.5):.6f}"
        lines[t] = " ".join(v)
    rig.path.write_text("\n".join(lines) + "\n")
    m2 = lb(rig.path)
    assert "LeftLeg" in m2.skeleton.meta["bvh_moving_joints"]
    assert np.abs(m2.positions() - m.positions()).max() < 0.006  # within the channel's +-5 mm wobble


def test_shared_rigs_round_trip(shared_data, tmp_path):
    """The iClone CC_Base rig (Z-up root node, bones along their own +Y) and a cgspeed file: read as the judge
    reads them, written back to the same positions."""
    judge = _judge()
    for rel in ("cmu/bvh_iclone_ccbase/002/002_01.bvh", "cmu/bvh_cgspeed/02_05.bvh"):
        src = shared_data / rel
        m = load_bvh(src)
        assert 1.3 < float(np.percentile(np.ptp(m.positions()[..., 1], axis=1), 95)) < 2.0
        save_bvh(m.slice(0, 60), tmp_path / "back.bvh")
        a = judge.read_bvh(str(src))
        b = judge.read_bvh(str(tmp_path / "back.bvh"))
        assert a["names"] == b["names"]
        np.testing.assert_allclose(b["pos"], a["pos"][:60], atol=1e-3)  # file units; 10 significant digits
