"""The MuJoCo humanoid: sizes, mass, height, PD standing, MJCF file."""
from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from physaug import rotations as R
from physaug.humanoid import build_humanoid
from physaug.humanoid.mjcf import BODY_NAMES, JOINT_BODIES


def _geom_height(m, d):
    top, bot = -np.inf, np.inf
    for g in range(m.ngeom):
        if m.geom_bodyid[g] == 0:
            continue
        c, Rm, size = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3), m.geom_size[g]
        t = m.geom_type[g]
        if t == mujoco.mjtGeom.mjGEOM_SPHERE:
            top, bot = max(top, c[2] + size[0]), min(bot, c[2] - size[0])
        elif t == mujoco.mjtGeom.mjGEOM_CAPSULE:
            ends = c + np.outer([-1, 1], Rm[:, 2] * size[1])
            top, bot = max(top, ends[:, 2].max() + size[0]), min(bot, ends[:, 2].min() - size[0])
        elif t == mujoco.mjtGeom.mjGEOM_BOX:
            s = np.array([[a, b, e] for a in (-1, 1) for b in (-1, 1) for e in (-1, 1)]) * size
            z = (c + s @ Rm.T)[:, 2]
            top, bot = max(top, z.max()), min(bot, z.min())
    return top - bot


@pytest.fixture(scope="module", params=["default", "hdm05", "cgspeed_bvh"])
def humanoid(request, hdm_kick):
    if request.param == "cgspeed_bvh":  # its chest joint (Spine1) sits on the neck base: a zero-length chest
        from physaug.io import load_motion

        shared = request.getfixturevalue("shared_data")
        return build_humanoid(load_motion(shared / "cmu" / "bvh_cgspeed" / "49_06.bvh").skeleton)
    return build_humanoid() if request.param == "default" else build_humanoid(hdm_kick.skeleton, mass=62.0)


def test_sizes_mass_height(humanoid):
    m = humanoid.compile()
    assert (m.nq, m.nv, m.nu) == (67, 51, 45)
    assert m.nbody == 17 and m.njnt == 16
    assert sum(m.jnt_type == mujoco.mjtJoint.mjJNT_BALL) == 15 and m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert [m.body(i + 1).name for i in range(16)] == list(BODY_NAMES)
    assert abs(m.body_mass.sum() - humanoid.mass) / humanoid.mass < 0.01
    d = mujoco.MjData(m)
    d.qpos[:] = humanoid.standing_qpos()
    mujoco.mj_forward(m, d)
    assert abs(_geom_height(m, d) - 1.70) < 0.01
    assert abs(humanoid.height - 1.70) < 1e-9


def test_numpy_kinematics_match_mujoco(humanoid):
    m = humanoid.compile()
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    q = humanoid.standing_qpos()
    q[3:] = R.normalize(q[3:].reshape(16, 4) + 0.3 * rng.normal(size=(16, 4))).reshape(-1)
    q[:3] += rng.normal(size=3)
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    xpos, xquat = humanoid.fk(q)
    assert np.abs(xpos - d.xpos[1:]).max() < 1e-6
    assert np.all(R.angle_between(xquat, d.xquat[1:]) < 1e-6)
    assert np.abs(humanoid.com(q) - d.subtree_com[1]).max() < 1e-6


def test_actuators_are_rotvec_servos(humanoid):
    m = humanoid.compile()
    assert [m.actuator(i).name for i in range(3)] == [f"{JOINT_BODIES[0]}_{a}" for a in "xyz"]
    d = mujoco.MjData(m)
    rng = np.random.default_rng(1)
    q = humanoid.standing_qpos()
    q[7:] = R.normalize(q[7:].reshape(15, 4) + 0.2 * rng.normal(size=(15, 4))).reshape(-1)
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    # actuator length = rotation vector of the joint quaternion
    assert np.allclose(d.actuator_length.reshape(15, 3), R.to_rotvec(q[7:].reshape(15, 4)), atol=1e-9)
    assert np.allclose(m.actuator_gainprm[:, 0].reshape(15, 3), humanoid.kp[:, None])
    assert np.allclose(m.actuator_forcerange[:, 1].reshape(15, 3), humanoid.torque_limit[:, None])


def test_pd_standing_5s(humanoid):
    m = humanoid.compile()
    d = mujoco.MjData(m)
    q0 = humanoid.standing_qpos()
    d.qpos[:] = q0
    d.ctrl[:] = R.to_rotvec(q0[7:].reshape(15, 4)).reshape(-1)
    head = m.body("head").id
    h0 = None
    for _ in range(5):
        mujoco.mj_step(m, d, int(round(1.0 / m.opt.timestep)))
        if h0 is None:
            h0 = d.xpos[head, 2]
        assert d.xpos[head, 2] > 0.95 * h0
    assert abs(d.qpos[2] - q0[2]) < 0.05
    assert np.linalg.norm(d.qpos[:2] - q0[:2]) < 0.1


def test_save_and_reload(tmp_path, humanoid):
    p = humanoid.save(tmp_path / "h.xml")
    m = mujoco.MjModel.from_xml_path(str(p))
    assert m.nv == 51


def test_bad_arguments():
    from physaug.errors import PhysaugError

    with pytest.raises(PhysaugError):
        build_humanoid(mass=-1)
    with pytest.raises(PhysaugError):
        build_humanoid(height=12.0)


def test_unmappable_skeleton():
    from physaug.errors import PhysaugError
    from physaug.types import make_skeleton

    sk = make_skeleton(["root", "lfemur", "ltibia"], [-1, 0, 1], [[0, 1, 0], [0.1, -0.1, 0], [0, -0.4, 0]], name="tiny")
    with pytest.raises(PhysaugError, match="lacks joints.*lhumerus"):
        build_humanoid(sk)


def test_cli_writes_model(tmp_path, sample_dir):
    from physaug.cli import main

    out = tmp_path / "model.xml"
    assert main(["humanoid", "--out", str(out), "--skeleton", str(sample_dir / "cmu" / "07-walk.asf")]) == 0
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.nv == 51 and abs(m.body_mass.sum() - 70.0) < 1e-6
    assert main(["humanoid", "--out", str(tmp_path / "d.xml"), "--mass", "55"]) == 0
    assert abs(mujoco.MjModel.from_xml_path(str(tmp_path / "d.xml")).body_mass.sum() - 55.0) < 1e-6


@pytest.mark.parametrize("which", ["default", "cmu_asf", "hdm05"])
def test_only_the_feet_touch_a_floor_they_stand_on(which, request):
    """The shins end a radius short of the ankle: on CMU skeletons the ankle sits ~5 cm above the sole, and a
    shin capsule to the ankle reached to 4 mm above the floor, so it landed before the foot box did."""
    if which == "default":
        hm = build_humanoid()
    else:
        mo = request.getfixturevalue("cmu_walk" if which == "cmu_asf" else "hdm_kick")
        hm = build_humanoid(mo.skeleton)
    m = hm.compile()
    d = mujoco.MjData(m)
    q = hm.rest_qpos()
    assert abs(hm.foot_corners(q)[..., 2].min()) < 1e-6  # the soles on z = 0
    q[2] -= 0.02  # deeper than a loaded foot sinks into the soft floor (and than the rest pose's uneven feet)
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    touching = {m.geom(int(g)).name for c in d.contact[:d.ncon] for g in (c.geom1, c.geom2) if g != floor}
    assert touching == {"l_foot", "r_foot"}
    for s in "lr":
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{s}_shin")
        ends = d.geom_xpos[g] + np.outer([-1, 1], d.geom_xmat[g].reshape(3, 3)[:, 2] * m.geom_size[g][1])
        lowest = ends[:, 2].min() - m.geom_size[g][0]
        assert lowest + 0.02 > 0.03  # 3 cm of clearance under the shins at rest (CMU, before: 4 mm)


def test_zero_length_bone_is_one_error_naming_the_segment(hdm_kick):
    """A skeleton whose ankle sits on its knee (a zero-length shin) is refused before MuJoCo sees a capsule of no
    length, with the segment named; the unchanged skeleton builds."""
    import numpy as np

    from physaug.errors import ValidationError
    from physaug.humanoid import build_humanoid

    sk = hdm_kick.skeleton
    off = np.array(sk.offsets)
    off[sk.index("lfoot")] = 0.0
    with pytest.raises(ValidationError, match="knee_l-ankle_l"):
        build_humanoid(sk.replace(offsets=off))
    build_humanoid(sk)
