"""The corrected motion that is written is the simulation: every frame a physics state, at the source's rate."""
from __future__ import annotations

import numpy as np
import pytest

from physaug import rotations as R


def test_states_at_picks_physics_steps_and_interpolates_between_adjacent_ones():
    from physaug.physics.tracking import states_at

    rng = np.random.default_rng(0)
    S = 9
    q = np.zeros((S, 67))
    q[:, :3] = np.cumsum(rng.normal(size=(S, 3)), axis=0)
    q[:, 3:] = R.normalize(rng.normal(size=(S, 16, 4))).reshape(S, 64)
    # 240 Hz physics, 120 Hz frames: every other step, exactly
    out = states_at(q, 240.0, 120.0)
    assert out.shape == (5, 67) and np.array_equal(out, q[::2])
    # 240 Hz physics, 160 Hz frames: frame 1 at step 1.5, between steps 1 and 2 (closed form)
    out = states_at(q, 240.0, 160.0)
    assert out.shape == (6, 67)
    assert np.allclose(out[1, :3], 0.5 * (q[1, :3] + q[2, :3]))
    want = R.slerp(q[1, 3:].reshape(16, 4), q[2, 3:].reshape(16, 4), np.full(16, 0.5))
    assert np.allclose(out[1, 3:].reshape(16, 4), want)
    assert np.array_equal(out[2], q[3]) and np.array_equal(out[0], q[0])


@pytest.fixture(scope="module")
def corrected(hdm_kick, tmp_path_factory):
    from physaug.io import load_motion, save_motion
    from physaug.physics.mpc import MPCConfig
    from physaug.correction.runner import correct_motion

    m = hdm_kick.slice(0, 121)  # 1 s at 120 Hz
    c = correct_motion(m, config=MPCConfig(samples=8, horizon=4, retries=0, fallback=None), seed=0)
    path = tmp_path_factory.mktemp("out") / "kick.amc"
    save_motion(c.motion, path)
    return m, c, load_motion(path)


def test_written_frames_are_the_simulated_states_mapped_back(corrected):
    """Oracle: the simulator's own body positions at each frame's physics step, mapped back through the retarget
    (its scale and offset), against the FK of the written file, within 1 mm, for every source joint that is a
    humanoid body's origin with no unsimulated joint above it (pelvis, spine base, legs)."""
    from physaug.humanoid import Retargeter, build_humanoid
    from physaug.humanoid.mjcf import BODY_NAMES, from_mj_vec

    src, c, written = corrected
    tr = c.track
    assert written.fps == src.fps and written.n_frames == src.n_frames
    step = tr.sim_hz / src.fps
    q = tr.qpos_sim[np.rint(np.arange(written.n_frames) * step).astype(int)]
    hum = build_humanoid(src.skeleton)
    rt = Retargeter(hum, src.skeleton)
    xpos, _ = hum.fk_mat(q)
    back = from_mj_vec(xpos - c.reference.offset) / rt.scale  # [T, 16, 3] source frame
    pos = written.positions()
    bodies = [BODY_NAMES.index(b) for b in ("pelvis", "abdomen", "l_thigh", "l_shin", "l_foot", "r_thigh", "r_shin",
                                             "r_foot")]
    joints = {b: j for j, b in rt.primary.items() if b in bodies}
    assert len(joints) == len(bodies)
    for b, j in joints.items():
        err = np.linalg.norm(pos[:, j] - back[:, b], axis=-1)
        assert err.max() < 1e-3, (BODY_NAMES[b], err.max())


def test_written_motion_is_not_interpolated_between_control_samples(corrected):
    """Three of every four frames at 120 Hz lie between 30-Hz control samples: they differ from the linear
    interpolation of those samples (the simulation moves between them), by more than the file's rounding."""
    src, c, written = corrected
    r = written.root_pos
    mid = 0.5 * (r[0:-4:4] + r[4::4])
    assert np.max(np.linalg.norm(r[2:-2:4] - mid, axis=-1)) > 1e-4


def test_batch_saves_the_simulated_humanoid_beside_each_clip(tmp_path, hdm_kick):
    """``correct_files`` writes ``sim/NAME.npz``: the states at the written frames, the model and the retarget;
    mapping those states back with the saved offset and scale gives the written file's pelvis (within 1 mm)."""
    from physaug.humanoid.mjcf import from_mj_vec
    from physaug.io import load_motion, save_motion
    from physaug.io.manifest import read_manifest
    from physaug.correction.runner import correct_files
    from physaug.physics.mpc import MPCConfig

    src = tmp_path / "in" / "kick.amc"
    src.parent.mkdir()
    save_motion(hdm_kick.slice(0, 61), src)
    out = tmp_path / "out"
    correct_files([src], out, config=MPCConfig(samples=8, horizon=4, retries=0, fallback=None), progress=False)
    row = [r for r in read_manifest(out / "manifest.jsonl") if r.get("status") == "ok"][-1]
    assert row["sim"] == "sim/kick.npz" and row["output_simulated"]
    z = np.load(out / row["sim"])
    written = load_motion(out / row["output"])
    assert z["qpos"].shape == (written.n_frames, 67) and float(z["fps"]) == written.fps
    assert str(z["model_xml"]).startswith("<mujoco")
    root = from_mj_vec(z["qpos"][:, :3] - z["offset"]) / float(z["scale"])
    assert np.abs(root - written.root_pos).max() < 1e-3


def test_a_blown_up_simulation_is_a_failure_that_says_unstable(hdm_kick):
    """A start state moving at 1e6 m/s makes MuJoCo's solver diverge: the warnings are counted (not printed), and
    the clip is a failure whose reason is ``unstable: N MuJoCo warnings``, not a success or a plain fall."""
    import dataclasses

    from physaug.humanoid import Retargeter, build_humanoid
    from physaug.kinematics.fk import resample
    from physaug.physics.mpc import MPCConfig, MPCTracker

    m = resample(hdm_kick.slice(0, 61), 30.0)
    hum = build_humanoid(m.skeleton)
    ref = Retargeter(hum, m.skeleton).to_reference(m, feet="contact")
    qvel = ref.qvel.copy()
    qvel[0, :3] = [1e6, 0.0, 0.0]
    bad = dataclasses.replace(ref, qvel=qvel)
    tracker = MPCTracker(hum, MPCConfig(samples=4, horizon=3, retries=0, fallback=None))
    try:
        tr = tracker.track(bad, seed=0)
        ok = tracker.track(ref, seed=0)
    finally:
        tracker.close()
    assert not tr.success and tr.info["mujoco_warnings"] > 0
    assert tr.info["failure"] == f"unstable: {tr.info['mujoco_warnings']} MuJoCo warnings"
    assert not ok.info["failure"] or not ok.info["failure"].startswith("unstable")
