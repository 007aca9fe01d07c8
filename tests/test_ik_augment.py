"""IK augmentation: regions and sampling, specs, blending, the augmenter, files, the CLI."""
import glob
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from physaug import rotations as R
from physaug.augment.ik import (Box, Cone, Shell, augment, blend_weights, find_keyframe, load_spec, off_dof_angle,
                                project_to_dofs, spec_from_dict)
from physaug.errors import ValidationError
from physaug.io import load_motion, save_motion
from physaug.kinematics.fk import fk

ROOT = Path(__file__).resolve().parents[1]
SPECS = sorted((ROOT / "configs" / "ik").glob("*.toml"))
KICK = ROOT / "configs" / "ik" / "hdm05_kickLFront1Reps.toml"


# ---------------------------------------------------------------- sampling
def test_cone_sampler_uniform_over_volume():
    c = Cone(origin="o", axis_dir=(0.3, -0.2, 1.0), half_angle=math.radians(45), r_min=0.6, r_max=0.8)
    x = c.sample(np.random.default_rng(0), 20000)
    assert c.contains(x).all()
    r = np.linalg.norm(x, axis=-1)
    F = lambda v: (np.clip(v, 0.6, 0.8) ** 3 - 0.6 ** 3) / (0.8 ** 3 - 0.6 ** 3)  # noqa: E731
    assert stats.kstest(r, F).pvalue > 1e-3
    # a uniform-in-radius sampler would fail the same test
    assert stats.kstest(np.random.default_rng(1).uniform(0.6, 0.8, 20000), F).pvalue < 1e-6
    cos_t = x @ c.axis / r
    assert stats.kstest(cos_t, stats.uniform(math.cos(c.half_angle), 1 - math.cos(c.half_angle)).cdf).pvalue > 1e-3
    # the same seed gives the same points
    assert np.array_equal(x, c.sample(np.random.default_rng(0), 20000))


def test_shell_and_box_samplers():
    s = Shell(origin="o", r_min=0.4, r_max=0.5, azimuth=(math.radians(-40), math.radians(40)),
              elevation=(math.radians(25), math.radians(60)))
    x = s.sample(np.random.default_rng(2), 20000)
    assert s.contains(x).all()
    r = np.linalg.norm(x, axis=-1)
    assert stats.kstest(r, lambda v: (np.clip(v, .4, .5) ** 3 - .4 ** 3) / (.5 ** 3 - .4 ** 3)).pvalue > 1e-3
    s0, s1 = math.sin(s.elevation[0]), math.sin(s.elevation[1])
    assert stats.kstest(x[:, 1] / r, stats.uniform(s0, s1 - s0).cdf).pvalue > 1e-3
    b = Box(origin="o", lo=(-0.1, 0.0, 0.2), hi=(0.1, 0.3, 0.4))
    y = b.sample(np.random.default_rng(3), 5000)
    assert b.contains(y).all()
    assert stats.kstest((y[:, 1] - 0.0) / 0.3, "uniform").pvalue > 1e-3


@pytest.mark.parametrize("region", [
    Cone(origin="o", half_angle=math.radians(30), r_min=0.2, r_max=0.9),
    Shell(origin="o", r_min=0.3, r_max=0.6, elevation=(math.radians(-90), math.radians(-50))),
    Box(origin="o", lo=(-.2, -.1, 0), hi=(.1, .3, .2))])
def test_volume_matches_monte_carlo(region):
    rng = np.random.default_rng(4)
    pts = rng.uniform(-1, 1, size=(2000000, 3))
    est = region.contains(pts).mean() * 8.0
    assert est == pytest.approx(region.volume(), rel=0.03)


# ---------------------------------------------------------------- specs
@pytest.mark.parametrize("path", SPECS, ids=[p.stem for p in SPECS])
def test_shipped_specs_load(path):
    s = load_spec(path)
    assert s.region.volume() > 0
    assert s.to_dict()["region"]["type"] in ("cone", "box", "shell")


def test_six_specs_shipped():
    names = {load_spec(p).name for p in SPECS}
    assert {"kickLFront1Reps", "grabHighR", "depositFloorR", "throwBasketball", "kick_11_01", "punch_02_05"} <= names
    k = load_spec(KICK)
    assert k.region.kind == "cone" and k.region.origin == "left_hip" and k.effector == "left_toe_tip"
    assert math.degrees(2 * k.region.half_angle) == pytest.approx(90)
    assert (k.region.r_min, k.region.r_max) == (0.6, 0.8)


@pytest.mark.parametrize("patch,msg", [
    ({"region": {"type": "pyramid", "origin": "lfemur"}}, "unknown region type"),
    ({"region": {"type": "cone", "origin": "lfemur", "apex_angle_deg": 90}}, "missing 'distance_m'"),
    ({"region": {"type": "cone", "origin": "lfemur", "apex_angle_deg": 90, "distance_m": [0.8, 0.6]}}, "low <= high"),
    ({"region": {"type": "box", "origin": "x", "min_m": [0, 0, 0], "max_m": [1, -1, 1]}}, "below max_m"),
    ({"keyframe": {"rule": "sometimes"}}, "rule must be"),
    ({"colour": "red"}, "unknown keys"),
])
def test_bad_specs_say_what_is_wrong(patch, msg):
    d = {"name": "k", "effector": "ltoes_end", "chain_root": "lfemur",
         "region": {"type": "cone", "origin": "lfemur", "apex_angle_deg": 90, "distance_m": [0.6, 0.8]}}
    d.update(patch)
    with pytest.raises(ValidationError, match=msg):
        spec_from_dict(d, where="bad.toml")


def test_bad_toml_names_file(tmp_path):
    p = tmp_path / "x.toml"
    p.write_text("name = \n")
    with pytest.raises(ValidationError, match="x.toml"):
        load_spec(p)


# ---------------------------------------------------------------- blending and keyframes
def test_blend_weights():
    w = blend_weights(11, 4)
    assert w[0] == 0 and w[-1] == 0 and w[4] == 1
    assert np.allclose(w[:5], np.arange(5) / 4) and np.allclose(w[4:], (10 - np.arange(4, 11)) / 6)
    with pytest.raises(ValidationError):
        blend_weights(11, 0)


def test_keyframe_auto_and_explicit(hdm_kick):
    s = load_spec(KICK)
    k = find_keyframe(s, hdm_kick)
    pos, glob_ = fk(hdm_kick.skeleton, hdm_kick.rotations, hdm_kick.root_pos)
    from physaug.augment.ik import reach_along_axis

    a = reach_along_axis(s, hdm_kick, pos, glob_)
    assert a[k] == a[1:-1].max()
    stem = Path(hdm_kick.source).stem
    import dataclasses
    from physaug.augment.ik import KeyframeRule

    s2 = dataclasses.replace(s, keyframe=KeyframeRule("explicit", {stem: 50}, "error"))
    assert find_keyframe(s2, hdm_kick) == 50
    s3 = dataclasses.replace(s, keyframe=KeyframeRule("explicit", {"other": 50}, "error"))
    with pytest.raises(ValidationError, match="no explicit keyframe"):
        find_keyframe(s3, hdm_kick)


# ---------------------------------------------------------------- the augmenter
def _bone_err(m):
    p = m.positions()
    sk = m.skeleton
    par = list(sk.parents[1:])
    return np.abs(np.linalg.norm(p[:, 1:] - p[:, par], axis=-1) - np.linalg.norm(sk.offsets[1:], axis=-1)).max()


def test_kick_augment_properties(hdm_kick):
    s = load_spec(KICK)
    res = augment(hdm_kick, s, 6, seed=3)
    sk = hdm_kick.skeleton
    src = hdm_kick.positions()
    eff = sk.index(s.resolve(sk).effector)
    chain, piv = s.chain(sk)
    below = {j for j in range(sk.n_joints) if chain[0] in sk.chain(j)}  # the chain root and its descendants
    for r in res:
        m = r.motion
        p = m.positions()
        assert not r.clamped
        assert np.linalg.norm(p[r.keyframe, eff] - r.p_key) < 1e-3  # within 1 mm (measured by FK)
        assert r.key_error_m < 1e-4
        assert s.region.contains(r.p_key_local[None])[0]
        assert _bone_err(m) < 1e-9
        assert np.array_equal(m.rotations[[0, -1]], hdm_kick.rotations[[0, -1]])
        assert np.abs(p[[0, -1]] - src[[0, -1]]).max() < 1e-12
        # joints away from the chain do not move; locals off the pivots are unchanged
        away = [j for j in range(sk.n_joints) if j not in below]
        assert np.abs(p[:, away] - src[:, away]).max() < 1e-12
        for j in range(sk.n_joints):
            if j not in piv[:-1]:
                assert np.array_equal(m.rotations[:, j], hdm_kick.rotations[:, j])
        # the effector moved where f > 0
        assert np.linalg.norm(p[r.keyframe, eff] - src[r.keyframe, eff]) == pytest.approx(r.effector_shift_m, abs=1e-3)


def test_same_seed_same_motion_independent_of_batch(hdm_kick):
    s = load_spec(KICK)
    a = augment(hdm_kick, s, 4, seed=7)
    b = augment(hdm_kick, s, seed=7, indices=[2])
    assert np.array_equal(a[2].p_key, b[0].p_key)
    assert np.allclose(a[2].motion.rotations, b[0].motion.rotations, atol=1e-12)
    c = augment(hdm_kick, s, 4, seed=8)
    assert not np.allclose(a[0].p_key, c[0].p_key)


def test_unreachable_target_is_clamped_and_flagged(hdm_kick):
    s = load_spec(KICK)
    r = augment(hdm_kick, s, 1, targets_local=np.array([[0.0, 0.3, 2.5]]))[0]
    assert r.clamped
    sk = hdm_kick.skeleton
    _, piv = s.chain(sk)
    pos = hdm_kick.positions()
    reach = np.linalg.norm(np.diff(pos[r.keyframe, piv], axis=0), axis=-1).sum()
    assert np.linalg.norm(r.p_key - pos[r.keyframe, piv[0]]) == pytest.approx(s.reach_margin * reach, rel=1e-9)
    assert np.linalg.norm(r.motion.positions()[r.keyframe, piv[-1]] - r.p_key) < 1e-3
    assert r.row()["clamped"] is True


def test_amc_round_trip_keeps_the_target(hdm_kick, tmp_path):
    s = load_spec(KICK)
    r = augment(hdm_kick, s, 1, seed=5)[0]
    eff = hdm_kick.skeleton.index(s.resolve(hdm_kick.skeleton).effector)
    out = tmp_path / "kick_ik.amc"
    save_motion(r.motion, out)
    back = load_motion(out, skeleton=out.with_suffix(".asf"))
    assert back.skeleton.rot_orders[back.skeleton.index("ltibia")] == "zyx"  # the knee written with 3 dofs
    assert np.linalg.norm(back.positions()[r.keyframe, eff] - r.p_key) < 1e-3
    # npz too
    save_motion(r.motion, tmp_path / "k.npz")
    assert np.linalg.norm(load_motion(tmp_path / "k.npz").positions()[r.keyframe, eff] - r.p_key) < 1e-3
    # --keep-dofs: projected back onto the hinge knee; exactly what the AMC then holds
    pj = project_to_dofs(r.motion, hdm_kick.skeleton)
    save_motion(pj, tmp_path / "kp.amc")
    back2 = load_motion(tmp_path / "kp.amc", skeleton=tmp_path / "kp.asf")
    assert np.abs(back2.positions() - pj.positions()).max() < 1e-6
    assert off_dof_angle(r.motion, hdm_kick.skeleton)["ltibia"] >= 0


def test_cli_writes_manifest_and_resumes(tmp_path, sample_dir):
    from physaug.cli import main

    src = str(sample_dir / "hdm05" / "HDM_bd_kickLFront1Reps_001_120.amc")
    def argv(n):
        return ["augment-ik", "--spec", str(KICK), src, "--n", str(n), "--seed", "1", "--out", str(tmp_path),
                "--no-progress"]

    assert main(argv(2)) == 0
    rows = [json.loads(x) for x in (tmp_path / "manifest.jsonl").read_text().splitlines()]
    assert len(rows) == 2
    for row in rows:
        assert {"source", "spec", "p_key", "keyframe", "seed", "clamped"} <= set(row)
        assert row["key_error_written_mm"] < 1.0
        assert (tmp_path / row["output"]).exists()
    assert (tmp_path / "run.json").exists()
    before = (tmp_path / rows[0]["output"]).stat().st_mtime_ns
    assert main(argv(3)) == 0
    rows = [json.loads(x) for x in (tmp_path / "manifest.jsonl").read_text().splitlines()]
    assert len(rows) == 3 and (tmp_path / rows[0]["output"]).stat().st_mtime_ns == before


# ---------------------------------------------------------------- the shipped specs on real data
CASES = [("hdm05_kickLFront1Reps", "hdm05/cut/kickLFront1Reps/HDM_mm_kickLFront1Reps_*_120.amc"),
         ("hdm05_grabHighR", "hdm05/cut/grabHighR/*.amc"),
         ("hdm05_depositFloorR", "hdm05/cut/depositFloorR/*.amc"),
         ("hdm05_throwBasketball", "hdm05/cut/throwBasketball/*.amc"),
         ("cmu_11_01_kick", "cmu/amc/11_01.amc"),
         ("cmu_02_05_punch", "cmu/bvh_cgspeed/02_05.bvh")]


@pytest.mark.shared
@pytest.mark.parametrize("spec,pattern", CASES, ids=[c[0] for c in CASES])
def test_specs_on_real_data(shared_data, spec, pattern):
    files = sorted(glob.glob(str(shared_data / pattern)))
    assert files, pattern
    s = load_spec(ROOT / "configs" / "ik" / f"{spec}.toml")
    m = load_motion(files[0])
    res = augment(m, s, 4, seed=0)
    for r in res:
        assert r.key_error_m < 1e-3
        assert _bone_err(r.motion) < 1e-9


# ---------------------------------------------------------------- body-part names
def _joint_spec(path, names):
    import tomllib

    d = tomllib.loads(Path(path).read_text())
    for k in ("effector", "chain_root"):
        d[k] = names[d[k]]
    d["pivots"] = [names[p] for p in d["pivots"]]
    d["region"]["origin"] = names[d["region"]["origin"]]
    return spec_from_dict(d, path=str(path))


def test_body_part_spec_is_the_joint_spec(hdm_kick):
    """The shipped kick spec names body parts; on HDM05 they are the ASF joints, and it makes the same motions
    as the same spec by joint names."""
    parts = load_spec(KICK)
    assert parts.resolve(hdm_kick.skeleton).effector == "ltoes_end"
    joints = _joint_spec(KICK, {"left_toe_tip": "ltoes_end", "left_hip": "lfemur", "left_knee": "ltibia"})
    a = augment(hdm_kick, parts, n=2, seed=3)
    b = augment(hdm_kick, joints, n=2, seed=3)
    for ra, rb in zip(a, b):
        assert ra.motion.allclose(rb.motion, atol=1e-12) and ra.p_key == pytest.approx(rb.p_key)


@pytest.mark.parametrize("family,bone_local", [("mixamo", False), ("iclone", True), ("opaque", True)])
def test_body_part_spec_on_other_rigs(tmp_path, family, bone_local):
    """A body-part spec on rigs of other families (one found by its shape only, one whose zero pose is no
    figure): the toe tip reaches its targets, the rest of the body is untouched, the motion keeps its skeleton."""
    from rigs import write_rig

    from physaug.io import load_bvh

    rig = write_rig(tmp_path / "r.bvh", family, "root6", "ZYX", "cm", "y", bone_local, frames=40)
    m = load_bvh(rig.path)
    spec = load_spec(KICK)
    res = augment(m, spec, n=3, seed=1)
    sp = spec.resolve(m.skeleton)
    eff = m.skeleton.index(sp.effector)
    assert sp.effector == rig.parts["toe_end_l"] and sp.chain_root == rig.parts["upleg_l"]
    keep = [j for j in range(m.skeleton.n_joints) if j not in m.skeleton.chain(eff, sp.chain_root)
            and sp.chain_root not in [m.skeleton.joint_names[a] for a in m.skeleton.chain(j)]]
    for r in res:
        assert r.motion.skeleton.joint_names == m.skeleton.joint_names
        p = r.motion.positions()
        assert np.linalg.norm(p[r.keyframe, eff] - r.p_key) < 1e-3
        np.testing.assert_allclose(p[:, keep], m.positions()[:, keep], atol=1e-9)


def test_body_part_stand_in_and_bad_part(tmp_path):
    from rigs import write_rig

    from physaug.io import load_bvh

    rig = write_rig(tmp_path / "r.bvh", "cgspeed", "root6")
    text = rig.path.read_text()
    import re

    text = re.sub(r"(JOINT LeftToeBase\n\t*\{\n\t*OFFSET[^\n]*\n\t*CHANNELS[^\n]*\n)\t*End Site\n\t*\{\n\t*OFFSET[^\n]*\n\t*\}\n",
                  r"\1", text)
    (tmp_path / "cut.bvh").write_text(text)
    m = load_bvh(tmp_path / "cut.bvh")
    sp = load_spec(KICK).resolve(m.skeleton)
    assert sp.effector == "LeftToeBase"  # no toe tip: the toe joint stands in
    import dataclasses

    bad = dataclasses.replace(load_spec(KICK), effector="left_tail_tip")
    with pytest.raises(ValidationError, match="left_tail_tip.*body part"):
        bad.resolve(m.skeleton)
