"""Retargeting both ways: round trips, floor placement, velocities, name tables."""
from __future__ import annotations

import numpy as np
import pytest

from physaug.humanoid import END_KEYPOINTS, MAPPED_KEYPOINTS, Retargeter, build_humanoid, detect_convention


def _round_trip_error(motion, humanoid):
    rt = Retargeter(humanoid, motion.skeleton)
    ref = rt.to_reference(motion)
    back = rt.to_motion(ref.qpos, motion.fps, offset=ref.offset)
    err = np.linalg.norm(rt.mapped_positions(back) - rt.mapped_positions(motion), axis=-1)
    # the head top folds three neck bones into one segment: within 2 cm
    tip = np.linalg.norm(rt.mapped_positions(back, END_KEYPOINTS) - rt.mapped_positions(motion, END_KEYPOINTS), axis=-1)
    assert tip.max() < 0.02
    return err, rt, ref


@pytest.mark.parametrize("clip", ["hdm_kick", "cmu_walk", "cmu_kick"])
@pytest.mark.parametrize("height", [1.70, None])
def test_round_trip_within_1cm(clip, height, request):
    motion = request.getfixturevalue(clip)
    hum = build_humanoid(motion.skeleton, height=height)
    err, rt, _ = _round_trip_error(motion, hum)
    assert rt.same_proportions
    assert err.max() < 0.01, {k: float(err[:, i].max()) for i, k in enumerate(MAPPED_KEYPOINTS)}
    # documented scaling: leg-length ratio, = height ratio for a model built from the skeleton
    if height is None:
        assert rt.scale == pytest.approx(1.0)


def test_round_trip_default_body(hdm_kick):
    err, rt, _ = _round_trip_error(hdm_kick, build_humanoid())
    assert not rt.same_proportions
    assert err.max() < 0.01


def test_feet_on_floor_and_reference_fields(hdm_kick):
    mujoco = pytest.importorskip("mujoco")
    hum = build_humanoid(hdm_kick.skeleton)
    rt = Retargeter(hum, hdm_kick.skeleton)
    ref = rt.to_reference(hdm_kick, fps=30.0)
    assert ref.fps == 30.0 and ref.qpos.shape == (hdm_kick.slice(0, None, 4).n_frames, 67)
    low = hum.foot_corners(ref.qpos)[..., 2].min(axis=-1)
    assert abs(np.percentile(low, 1.0)) < 1e-9
    assert low.min() > -0.01  # the stance foot is on the floor, not deep in it
    # CoM and body poses agree with MuJoCo
    m = hum.compile()
    d = mujoco.MjData(m)
    for t in (0, ref.n_frames // 2):
        d.qpos[:] = ref.qpos[t]
        mujoco.mj_forward(m, d)
        assert np.abs(d.subtree_com[1] - ref.com[t]).max() < 1e-6
        assert np.abs(d.xpos[1:] - ref.xpos[t]).max() < 1e-6
    # velocities: integrating qvel over half a frame from both sides meets in the middle
    dt = 1.0 / ref.fps
    t = ref.n_frames // 2
    a = ref.qpos[t - 1].copy()
    mujoco.mj_integratePos(m, a, ref.qvel[t], dt)
    b = ref.qpos[t + 1].copy()
    mujoco.mj_integratePos(m, b, ref.qvel[t], -dt)
    v = np.zeros(51)
    mujoco.mj_differentiatePos(m, v, dt, b, a)
    assert np.abs(v).max() < 0.5 * np.abs(ref.qvel[t]).max() + 1e-6


@pytest.mark.shared
def test_conventions(hdm_kick, shared_data):
    from physaug.io import load_motion

    assert detect_convention(hdm_kick.skeleton).name == "asf"
    bvh = load_motion(shared_data / "cmu" / "bvh_cgspeed" / "02_05.bvh").slice(0, 240)
    assert detect_convention(bvh.skeleton).name == "cgspeed_bvh"
    err, rt, _ = _round_trip_error(bvh, build_humanoid(bvh.skeleton))
    # chest = Spine1 (ASF thorax): on all 17 cgspeed clips the mapped joints come back within 2.8 mm
    # (with chest = Spine, the upper-back bone, they were off by up to 23 mm)
    assert err.max() < 0.01
    legs = [MAPPED_KEYPOINTS.index(k) for k in ("ankle_l", "ankle_r", "knee_l", "knee_r", "toe_l", "toe_r")]
    assert err[:, legs].max() < 1e-3


@pytest.mark.shared
def test_round_trip_shared_clips(shared_data):
    from physaug.io import load_motion

    clips = [("hdm05/cut/kickLFront1Reps/HDM_mm_kickLFront1Reps_019_120.amc", "hdm05/asf/HDM_mm.asf"),
             ("hdm05/cut/squat1Reps/" + sorted((shared_data / "hdm05/cut/squat1Reps").iterdir())[0].name,
              None),
             ("cmu/amc/09_06-run.amc", "cmu/asf/09-run.asf")]
    for path, asf in clips:
        p = shared_data / path
        if asf is None:
            actor = p.name.split("_")[1]
            asf = f"hdm05/asf/HDM_{actor}.asf"
        m = load_motion(p, skeleton=shared_data / asf).slice(0, 480)
        err, rt, ref = _round_trip_error(m, build_humanoid(m.skeleton))
        # given the source, every joint comes back
        back = rt.to_motion(ref.qpos, m.fps, offset=ref.offset, like=m)
        assert np.abs(back.positions() - m.positions()).max() < 1e-6, path
        legs = [MAPPED_KEYPOINTS.index(k) for k in MAPPED_KEYPOINTS if k[:3] in ("hip", "kne", "ank", "toe", "pel")]
        assert err[:, legs].max() < 1e-3, path
        # torso joints: the folded spine bones (lowerback+upperback) and clavicles move them up to ~1.3 cm
        assert err.max() < 0.015, (path, float(err.max()))
        assert np.median(err.max(axis=0)) < 0.01, path


@pytest.mark.parametrize("clip", ["hdm_kick", "cmu_walk", "cmu_kick"])
def test_round_trip_with_source_is_exact(clip, request):
    """Given the source (``like``), every joint comes back, the ones the humanoid lacks included."""
    motion = request.getfixturevalue(clip)
    for hum in (build_humanoid(motion.skeleton), build_humanoid()):
        rt = Retargeter(hum, motion.skeleton)
        ref = rt.to_reference(motion)
        back = rt.to_motion(ref.qpos, motion.fps, offset=ref.offset, like=motion)
        assert np.abs(back.positions() - motion.positions()).max() < 1e-6
        # without it the clavicles, second spine bone and toes are lost: not exact
        plain = rt.to_motion(ref.qpos, motion.fps, offset=ref.offset)
        assert np.abs(plain.positions() - motion.positions()).max() > 1e-3


def test_back_map_with_source_follows_the_humanoid(hdm_kick):
    """A trajectory that is not the reference (joint rotations perturbed): the source joints at the
    humanoid's joints land where MuJoCo puts the bodies, and the legs agree with the plain map."""
    from physaug.humanoid.mjcf import BODY_NAMES, from_mj_vec

    m = hdm_kick.slice(0, 120)
    hum = build_humanoid(m.skeleton)
    rt = Retargeter(hum, m.skeleton)
    ref = rt.to_reference(m)
    rng = np.random.default_rng(0)
    q = ref.qpos.copy()
    q[:, 7:] += rng.normal(0.0, 0.05, q[:, 7:].shape)
    for k in range(16):
        sl = slice(3 + 4 * k, 7 + 4 * k)
        q[:, sl] /= np.linalg.norm(q[:, sl], axis=1, keepdims=True)
    back = rt.to_motion(q, m.fps, offset=ref.offset, like=m)
    xpos, _ = hum.fk(q)
    pos = back.positions()
    # legs hang from the pelvis exactly; the elbows hang from the source's clavicles (kept from the
    # source) rather than from the humanoid's rigid chest, so they are off by a few mm
    for body, joint, tol in (("l_shin", "ltibia", 1e-3), ("r_shin", "rtibia", 1e-3), ("l_foot", "lfoot", 1e-3),
                             ("r_foot", "rfoot", 1e-3), ("l_forearm", "lradius", 5e-3),
                             ("r_forearm", "rradius", 5e-3)):
        sim = from_mj_vec(xpos[:, BODY_NAMES.index(body)] - ref.offset) / rt.scale
        assert np.abs(pos[:, m.skeleton.index(joint)] - sim).max() < tol, body
    plain = rt.to_motion(q, m.fps, offset=ref.offset)
    legs = [m.skeleton.index(n) for n in ("lfemur", "ltibia", "lfoot", "rfemur", "rtibia", "rfoot")]
    assert np.abs(plain.positions()[:, legs] - pos[:, legs]).max() < 1e-3
    with pytest.raises(Exception, match="frames"):
        rt.to_motion(np.concatenate([q, q]), m.fps, offset=ref.offset, like=m)


def test_reference_save_load(tmp_path, cmu_walk):
    hum = build_humanoid(cmu_walk.skeleton)
    ref = Retargeter(hum, cmu_walk.skeleton).to_reference(cmu_walk, fps=30.0)
    ref.save(tmp_path / "ref.npz")
    from physaug.humanoid import ReferenceTrajectory

    back = ReferenceTrajectory.load(tmp_path / "ref.npz")
    assert np.array_equal(back.qpos, ref.qpos) and np.array_equal(back.qvel, ref.qvel) and back.fps == 30.0
    assert np.array_equal(back.offset, ref.offset) and back.scale == ref.scale


def test_simulated_trajectory_maps_back_to_source_format(tmp_path, hdm_kick):
    """A (here: reference) humanoid trajectory comes back as an AMC on the HDM05 skeleton."""
    from physaug.io import load_motion, save_motion

    hum = build_humanoid(hdm_kick.skeleton)
    rt = Retargeter(hum, hdm_kick.skeleton)
    ref = rt.to_reference(hdm_kick, fps=30.0)
    back = rt.to_motion(ref.qpos, ref.fps, offset=ref.offset, label=hdm_kick.label)
    assert back.skeleton is hdm_kick.skeleton and back.fps == 30.0
    files = save_motion(back, tmp_path / "corrected.amc")
    again = load_motion(files[0], skeleton=files[1], fps=30.0)
    assert again.n_frames == back.n_frames
    # legs survive the AMC's dof restrictions (knee x only, ankle zx) to within a few mm
    legs = [again.skeleton.index(n) for n in ("lfemur", "ltibia", "lfoot", "rtibia", "rfoot")]
    assert np.abs(again.positions()[:, legs] - back.positions()[:, legs]).max() < 0.02


@pytest.mark.shared
def test_round_trip_every_cgspeed_clip(shared_data):
    """Every cgspeed BVH clip (CMU on its BVH rig): the mapped joints come back within 1 cm."""
    from physaug.io import load_motion

    files = sorted((shared_data / "cmu" / "bvh_cgspeed").glob("*.bvh"))
    assert len(files) == 17
    worst = 0.0
    for f in files:
        m = load_motion(f).slice(1, 361)  # drop the converter's T-pose frame
        err, _, _ = _round_trip_error(m, build_humanoid(m.skeleton))
        worst = max(worst, float(err.max()))
    assert worst < 0.01, worst


@pytest.mark.parametrize("clip", ["hdm_kick", "cmu_walk"])
def test_floor_toes_puts_the_tips_on_the_floor_by_the_smallest_bend(clip, request):
    """Oracle: a brute-force scan of the flexion angle. Below a floor raised into the toes' range, every toe tip
    ends on the floor, by the smallest turn (within 0.2 deg of the scan), about the toe's own dof axis (the
    rotation stays in its dof subspace), and nothing but the tips moves."""
    from physaug import rotations as R
    from physaug.conventions import UP_AXIS
    from physaug.humanoid.mapping import TOE_FLEX_MAX_DEG, floor_toes
    from physaug.io.asfamc import local_to_dofs
    from physaug.kinematics.fk import fk

    m = request.getfixturevalue(clip)
    sk = m.skeleton
    conv = detect_convention(sk)
    toes = [sk.index(conv.keypoints[f"toe_{s}"]) for s in "lr"]
    tips = [sk.index(conv.keypoints[f"toe_end_{s}"]) for s in "lr"]
    p0 = m.positions()
    floor = float(np.percentile(p0[:, tips, UP_AXIS], 40))  # 40 % of the tips below it
    out, n = floor_toes(m, floor)
    p1 = out.positions()
    below = p0[:, tips, UP_AXIS] < floor
    assert n == int(below.sum()) > 0
    keep = [k for k in range(sk.n_joints) if k not in tips]
    np.testing.assert_allclose(p1[:, keep], p0[:, keep], atol=1e-12)  # only the tips move
    np.testing.assert_array_equal(out.rotations[~below.any(axis=1)], m.rotations[~below.any(axis=1)])
    turn = np.degrees(np.stack([R.angle_between(out.rotations[:, j], m.rotations[:, j]) for j in toes], axis=1))
    reached = np.abs(p1[:, tips, UP_AXIS] - floor) < 1e-9
    assert np.all(reached[below] | (np.abs(turn[below] - TOE_FLEX_MAX_DEG) < 1e-6))
    assert reached[below].mean() > 0.75  # the rest need more than the largest bend
    # the rotation stays in the toe's dof subspace: its Euler projection rebuilds it
    dofs = local_to_dofs(sk, out.rotations)
    for j in toes:
        c = sk.axes[j]
        back = R.mul(R.mul(c, R.from_euler(dofs[j], sk.rot_orders[j])), R.conj(c))
        assert np.all(R.angle_between(back, out.rotations[:, j]) < 1e-7)
    # brute force: the smallest turn about the dof axis that lifts the tip to the floor
    _, glob = fk(sk, m.rotations, m.root_pos)
    scan = np.radians(np.arange(-TOE_FLEX_MAX_DEG, TOE_FLEX_MAX_DEG + 1e-9, 0.05))
    for side, (j, e) in enumerate(zip(toes, tips)):
        a_loc = R.apply(sk.axes[j], np.eye(3)["xyz".index(sk.rot_orders[j])])
        for t in np.nonzero(below[:, side] & reached[:, side])[0][:20]:
            d = p0[t, e] - p0[t, j]
            h = p0[t, j, UP_AXIS] + R.apply(R.from_rotvec(scan[:, None] * R.apply(glob[t, j], a_loc)), d)[:, UP_AXIS]
            best = np.degrees(np.min(np.abs(scan[h >= floor])))
            assert abs(turn[t, side] - best) < 0.2
    # a floor below every tip changes nothing
    same, n0 = floor_toes(m, float(p0[..., UP_AXIS].min()) - 0.01)
    assert n0 == 0 and same is m


def test_large_limb_twists_are_shared_between_the_limbs_two_joints():
    """Closed form: a forearm twisted 160° about its bone against the upper arm leaves the elbow with 80° and puts
    the other 80° on the wrist (the hand's world rotation unchanged); a 30° twist is left exactly as it is."""
    import numpy as np

    from physaug import rotations as R
    from physaug.humanoid import build_humanoid
    from physaug.humanoid.mapping import split_limb_twists
    from physaug.humanoid.mjcf import BODIES, BODY_NAMES

    hm = build_humanoid()
    kp = hm.keypoints
    ua, fa, hd = (BODY_NAMES.index(b) for b in ("l_upper_arm", "l_forearm", "l_hand"))
    axis = kp[BODIES[hd][2]] - kp[BODIES[fa][2]]
    axis = axis / np.linalg.norm(axis)
    G = np.broadcast_to(R.identity(), (2, 16, 4)).copy()
    twist = np.deg2rad([160.0, 30.0])
    G[:, fa] = R.from_axis_angle(np.broadcast_to(axis, (2, 3)), twist)
    G[:, hd] = G[:, fa]  # the hand follows the forearm: no rotation at the wrist
    out = split_limb_twists(G, kp)
    elbow = R.angle_between(R.mul(R.conj(out[:, ua]), out[:, fa]), R.identity((2,)))
    wrist = R.angle_between(R.mul(R.conj(out[:, fa]), out[:, hd]), R.identity((2,)))
    np.testing.assert_allclose(np.rad2deg(elbow), [80.0, 30.0], atol=1e-6)
    np.testing.assert_allclose(np.rad2deg(wrist), [80.0, 0.0], atol=1e-6)
    np.testing.assert_array_equal(out[:, hd], G[:, hd])  # only the limb itself turns
    np.testing.assert_array_equal(out[1], G[1])  # below the threshold: bit for bit unchanged
    # the limb turns about its own bone: where it puts its child is unchanged
    np.testing.assert_allclose(R.apply(out[:, fa], np.broadcast_to(axis, (2, 3))),
                               R.apply(G[:, fa], np.broadcast_to(axis, (2, 3))), atol=1e-12)
