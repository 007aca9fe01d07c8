"""Readers and writers: round trips through every format, and the file quirks."""
import numpy as np
import pytest

from physaug import rotations as R
from physaug.io import load_amc, load_asf, load_bvh, load_motion, load_npz, save_motion
from physaug.io.asfamc import find_asf


def by_name(m):
    p = m.positions()
    return {n: p[:, j] for j, n in enumerate(m.skeleton.joint_names)}


def assert_same_positions(a, b, atol=1e-6):
    pa, pb = by_name(a), by_name(b)
    common = set(pa) & set(pb)
    assert len(common) >= 0.9 * len(pa), f"too few common joints: {sorted(set(pa) - common)}"
    err = max(np.abs(pa[n] - pb[n]).max() for n in common)
    assert err < atol, err
    return err


def test_amc_asf_units_and_tree(cmu_kick):
    sk = cmu_kick.skeleton
    assert sk.n_joints == 31 + 7  # root + 30 bones + 7 end sites
    assert sk.rot_orders[sk.index("lfemur")] == "zyx"  # dof rx ry rz, static axes -> Rz Ry Rx
    assert sk.rot_orders[sk.index("ltibia")] == "x"
    lim = sk.limits[sk.index("ltibia")]
    np.testing.assert_allclose(np.rad2deg(lim), [[-10, 170]])
    # tibia length 7.53 (file) * 0.0254 / 0.45 (m)
    assert 1.5 < sk.rest_height() < 1.9
    assert cmu_kick.fps == 120 and cmu_kick.n_frames == 597


@pytest.mark.parametrize("fixture", ["cmu_kick", "hdm_kick"])
def test_amc_write_read_exact(tmp_path, request, fixture):
    m = request.getfixturevalue(fixture)
    out = tmp_path / "k.amc"
    save_motion(m, out)
    back = load_motion(out)
    assert back.skeleton.allclose(m.skeleton, atol=1e-9)
    np.testing.assert_allclose(back.root_pos, m.root_pos, atol=1e-9)
    np.testing.assert_allclose(R.angle_between(back.rotations, m.rotations), 0, atol=1e-6)
    assert np.abs(back.positions() - m.positions()).max() < 1e-6


def test_two_dof_joint_beyond_90_degrees():
    """A 2-dof joint whose second angle is past 90 degrees (HDM05 ankles reach -200) writes exactly."""
    from physaug.io.asfamc import local_to_dofs
    from physaug.types import Skeleton

    sk = Skeleton(("root", "foot"), (-1, 0), np.zeros((2, 3)), ("zyx", "zx"),
                  axes=np.array([[1.0, 0, 0, 0], R.from_euler([0.3, -0.2, 0.1], "zyx")]))
    ang = np.deg2rad(np.array([[10.0, -200.0], [-170.0, 95.0], [30.0, 20.0], [179.0, -91.0]]))
    local = R.mul(R.mul(sk.axes[1], R.from_euler(ang, "zx")), R.conj(sk.axes[1]))
    rot = np.stack([R.identity((4,)), local], axis=1)
    got = local_to_dofs(sk, rot)[1]
    back = R.mul(R.mul(sk.axes[1], R.from_euler(got, "zx")), R.conj(sk.axes[1]))
    np.testing.assert_allclose(R.angle_between(back, local), 0, atol=1e-7)


@pytest.mark.parametrize("fixture", ["cmu_kick", "hdm_kick"])
def test_amc_bvh_amc(tmp_path, request, fixture):
    m = request.getfixturevalue(fixture)
    save_motion(m, tmp_path / "a.bvh")
    b = load_motion(tmp_path / "a.bvh")
    assert_same_positions(m, b)
    save_motion(b, tmp_path / "b.amc")
    c = load_motion(tmp_path / "b.amc")
    assert_same_positions(m, c)


def test_bvh_amc_bvh(tmp_path, shared_data):
    m = load_bvh(shared_data / "cmu/bvh_cgspeed/02_05.bvh")
    save_motion(m, tmp_path / "a.amc")
    a = load_motion(tmp_path / "a.amc")
    assert_same_positions(m, a)
    save_motion(a, tmp_path / "b.bvh")
    b = load_motion(tmp_path / "b.bvh")
    assert_same_positions(m, b)
    # BVH -> BVH keeps the channel layout exactly
    save_motion(m, tmp_path / "c.bvh")
    c = load_bvh(tmp_path / "c.bvh")
    assert c.skeleton.joint_names == m.skeleton.joint_names and c.skeleton.rot_orders == m.skeleton.rot_orders
    np.testing.assert_allclose(R.angle_between(c.rotations, m.rotations), 0, atol=1e-6)
    assert c.skeleton.meta["bvh_scale"] == m.skeleton.meta["bvh_scale"]


def test_npz_round_trip_exact(tmp_path, hdm_kick):
    save_motion(hdm_kick, tmp_path / "m.npz")
    b = load_npz(tmp_path / "m.npz")
    assert b.allclose(hdm_kick, atol=0) and b.label == hdm_kick.label and b.actor == hdm_kick.actor
    np.testing.assert_array_equal(b.rotations, hdm_kick.rotations)
    assert b.skeleton.limits[3] is not None or hdm_kick.skeleton.limits[3] is None


def test_bvh_plain_structure(tmp_path, cmu_walk):
    """What Blender's importer expects: HIERARCHY, ROOT, MOTION, Frames, Frame Time, one line per frame."""
    save_motion(cmu_walk, tmp_path / "w.bvh")
    lines = (tmp_path / "w.bvh").read_text().splitlines()
    assert lines[0] == "HIERARCHY" and lines[1].startswith("ROOT ")
    k = lines.index("MOTION")
    assert lines[k + 1] == f"Frames: {cmu_walk.n_frames}" and lines[k + 2].startswith("Frame Time: ")
    n_ch = sum(int(l.split()[1]) for l in lines[:k] if l.strip().startswith("CHANNELS"))
    data = lines[k + 3:]
    assert len(data) == cmu_walk.n_frames and all(len(l.split()) == n_ch for l in data)
    assert lines[:k].count("{") if False else sum(l.count("{") for l in lines[:k]) == sum(l.count("}") for l in lines[:k])


def test_cgspeed_tpose_and_scale(shared_data):
    m = load_bvh(shared_data / "cmu/bvh_cgspeed/49_06.bvh")
    assert m.skeleton.meta["bvh_scale"] == pytest.approx(0.0254 / 0.45)
    assert m.fps == 120.0
    # frame 1 is the converter's T-pose: kept as data
    assert m.n_frames == 482
    np.testing.assert_allclose(R.angle_between(m.rotations[0, 1:], R.identity()).max(), np.deg2rad(21), atol=1e-6)


def test_iclone_rig(shared_data):
    m = load_bvh(shared_data / "cmu/bvh_iclone_ccbase/002/002_05.bvh")
    assert m.skeleton.meta["bvh_scale"] == 0.01 and m.fps == 60.0 and m.n_frames == 927
    assert m.skeleton.joint_names[0] == "CC_Base_Hip"
    p = m.positions()
    assert -0.05 < p[..., 1].min() < 0.2 and 1.6 < p[..., 1].max() < 2.1  # root OFFSET + channels


def test_excerpt_frame_numbers(shared_data):
    m = load_amc(shared_data / "cmu/amc/35_01.amc")
    assert m.meta["first_frame"] == 135 and m.n_frames == 358 - 135 + 1


def test_latin1_header(shared_data):
    raw = (shared_data / "hdm05/full/HDM_dg_06-03_03_120.amc").read_bytes()
    assert any(b > 127 for b in raw[:200])
    m = load_motion(shared_data / "hdm05/full/HDM_dg_06-03_03_120.amc")
    assert m.n_frames == 202 and m.actor == "dg"


def test_find_asf(shared_data, sample_dir):
    assert find_asf(shared_data / "hdm05/cut/kickLFront1Reps/HDM_bd_kickLFront1Reps_001_120.amc").name == "HDM_bd.asf"
    assert find_asf(shared_data / "cmu/amc/07_05-walk.amc").name == "07-walk.asf"
    assert find_asf(sample_dir / "cmu/11_01-kick.amc").name == "11.asf"
    assert load_asf(find_asf(shared_data / "cmu/amc/35_01.amc")).name == "VICON"
