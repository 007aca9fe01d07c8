"""Physics correction (sampling MPC): success + determinism on a short clip, no penetration, resumable batches,
atomic outputs under a kill, rejected inputs, and Ray == local bit for bit."""
from __future__ import annotations

import dataclasses

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

from physaug.errors import ValidationError  # noqa: E402
from physaug.io import load_motion, save_motion  # noqa: E402
from physaug.io.manifest import read_manifest  # noqa: E402
from physaug.correction import MPCConfig, correct_files, correct_motion  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "data/sample/hdm05/HDM_bd_kickLFront1Reps_001_120.amc"
FAST = MPCConfig(samples=8, horizon=4, knots=2)


def _short(frames: int = 49):
    m = load_motion(SAMPLE)
    return m.replace(root_pos=m.root_pos[:frames], rotations=m.rotations[:frames])


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    d = tmp_path_factory.mktemp("clips")
    m = load_motion(SAMPLE)
    paths = []
    for k, (a, b) in enumerate([(0, 49), (8, 57), (16, 65)]):
        p = d / f"clip{k}.npz"
        save_motion(m.replace(root_pos=m.root_pos[a:b], rotations=m.rotations[a:b]), p)
        paths.append(p)
    bad = d / "broken.amc"
    bad.write_text("this is not an AMC file\n")
    return paths, bad


def test_short_clip_succeeds_and_is_deterministic():
    m = _short()
    a = correct_motion(m, config=FAST, seed=3)
    b = correct_motion(m, config=FAST, seed=3)
    c = correct_motion(m, config=MPCConfig(samples=8, horizon=4, knots=2, nthread=1), seed=3)
    assert a.row["success"] and not a.row["fell"]
    assert a.track.qpos.shape == (13, 67)
    np.testing.assert_array_equal(a.track.qpos, b.track.qpos)  # same seed, same result
    np.testing.assert_array_equal(a.track.qpos, c.track.qpos)  # thread count does not matter
    d = correct_motion(m, config=FAST, seed=4)
    assert not np.array_equal(a.track.qpos[1:], d.track.qpos[1:])  # the seed does
    # the corrected motion is on the source skeleton, at the source's frame rate (120 Hz: 12 control
    # steps of 1/30 s = 49 frames, as the input), and its errors are finite
    assert a.motion.skeleton.joint_names == m.skeleton.joint_names
    assert a.motion.fps == m.fps == 120.0 and a.motion.n_frames == m.n_frames == 49
    assert a.row["output_fps"] == 120.0 and a.row["output_frames"] == 49
    # every frame is the simulated (back-mapped) pose at its time: the physics state of its step (240 Hz physics)
    from physaug.humanoid import Retargeter, build_humanoid
    from physaug.physics.tracking import states_at

    rt = Retargeter(build_humanoid(m.skeleton), m.skeleton)
    q = states_at(a.track.qpos_sim, a.track.sim_hz, m.fps)
    assert len(q) == 49 and a.row["output_simulated"]
    np.testing.assert_array_equal(q, a.track.qpos_sim[::2])
    np.testing.assert_array_equal(q[::4], a.track.qpos)  # the control steps are physics steps too
    sim = rt.to_motion(q, m.fps, offset=a.reference.offset, like=m)
    # ... except the toe tips, which the toe floor (on by default) lifts onto the simulated floor
    from physaug.conventions import UP_AXIS
    from physaug.humanoid import detect_convention

    conv = detect_convention(m.skeleton)
    tips = [m.skeleton.index(conv.keypoints[f"toe_end_{s}"]) for s in "lr"]
    rest = [j for j in range(m.skeleton.n_joints) if j not in tips]
    got, want = a.motion.positions(), sim.positions()
    np.testing.assert_allclose(got[:, rest], want[:, rest], atol=1e-9)
    lifted = ~np.isclose(got[:, tips], want[:, tips], atol=1e-9).all(axis=-1)
    assert a.row["toe_floor_frames"] >= lifted.sum()
    assert np.all(got[:, tips, UP_AXIS][lifted] >= a.floor_sim - 1e-9)  # lifted tips: on or above the floor
    assert np.all(want[:, tips, UP_AXIS][lifted] < a.floor_sim)  # and only tips that were below it
    off = correct_motion(m, config=dataclasses.replace(FAST, toe_floor=False), seed=3)
    np.testing.assert_array_equal(off.track.qpos, a.track.qpos)  # the toe floor does not touch the physics
    np.testing.assert_allclose(off.motion.positions(), want, atol=1e-9)
    assert off.row["toe_floor_frames"] == 0
    assert (a.motion.positions()[:, tips, UP_AXIS] - a.floor_sim).min() > -1e-9
    assert (off.motion.positions()[:, tips, UP_AXIS] - a.floor_sim).min() < -1e-3
    assert a.after["penetration_mm"] < off.after["penetration_mm"]
    assert np.all(a.track.body_error < 0.5) and np.isfinite(a.row["mpjpe_m"])
    assert set(a.before) == set(a.after) and "skate_mm_per_frame" in a.after
    # skating on the reference's contact labels: the input's and the output's on the same frames and joints
    from physaug.evaluate.plausibility import contact_skating, foot_joints

    from physaug.evaluate.correction import contact_at

    lab = contact_at(np.asarray(a.reference.meta["contact"]), 30.0, m.fps, m.n_frames)  # at the 120 Hz frames
    fj = foot_joints(m.skeleton)
    assert a.before["skate_contact_mm_per_frame"] == pytest.approx(
        contact_skating(m.positions()[:, fj], lab, [0, 0, 0, 1, 1, 1]))
    assert a.after["skate_contact_mm_per_frame"] == pytest.approx(
        contact_skating(got[:, fj], lab[:len(got)], [0, 0, 0, 1, 1, 1]))
    assert a.row["residual_forces"] is False
    for k in ("residual_force_bw_mean", "residual_force_bw_max", "residual_torque_bwh_mean",
              "residual_torque_bwh_max"):  # the sampling corrector has no root assist: exactly 0
        assert a.row[k] == 0.0, k
    # the reward with DeepMimic's normalised joint weights: each joint's squared errors averaged over the 16
    # joints (root and 15 ball joints), from the tracked states joint by joint
    from physaug.physics.rewards import quat_angle_sq

    from physaug.humanoid import build_humanoid

    tr, ref, hum = a.track, a.reference, build_humanoid(m.skeleton)  # the humanoid the corrector builds
    xq, xm = hum.fk_mat(tr.qpos)
    rq, rm = hum.fk_mat(ref.qpos[:len(tr.qpos)])
    dc = hum.com(tr.qpos, xq, xm) - hum.com(ref.qpos[:len(tr.qpos)], rq, rm)
    want = []
    for t in range(1, len(tr.qpos)):
        ep = sum(quat_angle_sq(tr.qpos[t, 3 + 4 * j:7 + 4 * j], ref.qpos[t, 3 + 4 * j:7 + 4 * j]) for j in range(16))
        ev = float(np.sum((tr.qvel[t, 3:] - ref.qvel[t, 3:]) ** 2))
        want.append(0.6 * np.exp(-2 * ep / 16) + 0.2 * np.exp(-0.1 * ev / 16) + 0.2 * np.exp(-10 * dc[t] @ dc[t]))
    assert a.row["reward_mean_mean_reading"] == pytest.approx(np.mean(want), rel=1e-9)
    assert a.row["reward_mean"] < a.row["reward_mean_mean_reading"] <= 1.0


def test_no_ground_penetration_beyond_tolerance():
    """Independent oracle: numpy FK of the simulated states -> foot-box corners stay above the floor plane."""
    m = _short(97)
    c = correct_motion(m, config=FAST, seed=0)
    from physaug.humanoid import build_humanoid

    hum = build_humanoid(m.skeleton)
    low = hum.foot_corners(c.track.qpos)[..., 2].min(axis=-1)
    # soft contacts: most frames within 1 cm; hard landings of this (weak) controller reach a few cm
    assert np.median(low) > -0.01
    assert low.min() > -0.08
    # the back-mapped motion agrees: with the humanoid's contact level as the floor, little penetration
    assert c.after["penetration_mm"] <= c.before["penetration_mm"] + 20.0


def test_failure_is_flagged_honestly():
    """A horizon-1, 1-sample controller (pure PD on the reference) cannot hold a 1.3 s kick."""
    m = load_motion(SAMPLE)
    c = correct_motion(m, config=MPCConfig(samples=1, horizon=1, knots=1, replan_every=1, root_feedback=0.0,
                                           retries=0), seed=0)
    bad = (c.track.body_error > 0.5)
    assert not c.row["success"]
    assert c.row["failed_frame"] is not None
    assert bad.any() or c.row["fell"]


def test_retries_back_up_and_replan_only_after_the_failure():
    """retries: after a failure the tracker goes back backtrack_s and replans with fresh noise. The
    frames before the back-up point are the no-retry run's, bit for bit; what is reported is one
    continuous trajectory; the same seed gives the same result; a clip that does not fail is the
    same with or without retries."""
    m = load_motion(SAMPLE)
    base = dict(samples=1, horizon=1, knots=1, replan_every=1, root_feedback=0.0)
    a = correct_motion(m, config=MPCConfig(**base, retries=0), seed=0)
    cfg = MPCConfig(**base, retries=1, retry_samples=16, backtrack_s=0.5)
    b = correct_motion(m, config=cfg, seed=0)
    b2 = correct_motion(m, config=cfg, seed=0)
    f0 = a.row["failed_frame"]
    assert f0 is not None and f0 > 15 and a.track.info["retries"] == 0
    assert b.track.info["retries"] == 1
    tb = f0 - 15  # 0.5 s at 30 Hz before the first failure
    np.testing.assert_array_equal(a.track.qpos[:tb + 1], b.track.qpos[:tb + 1])
    assert not np.array_equal(a.track.qpos[tb + 1:tb + 5], b.track.qpos[tb + 1:tb + 5])
    np.testing.assert_array_equal(b.track.qpos, b2.track.qpos)
    # the retry log names the no-retry run's failure and the frame planned again from (also in the row)
    log = b.track.info["retry_log"]
    assert [(e["failed"], e["from"]) for e in log] == [(f0, tb)]
    assert log[0]["why"] in (("height", "tilt", "nan") if a.row["failure"] == "fall" else ("error",))
    assert b.row["retry_log"] == b.track.info["retry_log"] and a.row["retry_log"] == []
    # the reported errors are those of the kept trajectory
    assert b.row["failed_frame"] == int(np.argmax(b.track.body_error > 0.5)) or b.row["fell"]
    short = _short()
    c0 = correct_motion(short, config=MPCConfig(samples=8, horizon=4, knots=2, retries=0), seed=3)
    c3 = correct_motion(short, config=MPCConfig(samples=8, horizon=4, knots=2, retries=3), seed=3)
    assert c0.row["success"] and c3.track.info["retries"] == 0
    np.testing.assert_array_equal(c0.track.qpos, c3.track.qpos)
    from physaug.errors import ValidationError

    with pytest.raises(ValidationError):
        MPCConfig(retries=-1).validate()
    with pytest.raises(ValidationError):
        MPCConfig(retry_samples=0).validate()


def test_batch_resume_and_rejection(tmp_path, clips):
    paths, bad = clips
    out = tmp_path / "out"
    files = [paths[0], bad, paths[1]]
    r1 = correct_files(files, out, config=FAST, progress=False)
    assert r1["written"] == 2 and r1["rejected"] == 1 and r1["skipped"] == 0
    rows = read_manifest(out / "manifest.jsonl")
    assert [r["status"] for r in rows].count("rejected") == 1
    rej = next(r for r in rows if r["status"] == "rejected")
    assert rej["source"] == str(bad) and "broken.amc" in rej["error"]
    for r in rows:
        if r["status"] == "ok":
            back = load_motion(out / r["output"])
            assert back.n_frames == r["output_frames"] == (r["simulated_frames"] - 1) * 4 + 1  # at 120 Hz, as read
            assert back.fps == 120.0
            assert (out / r["curves"]).exists()
    assert (out / "report.md").exists() and (out / "run.json").exists()
    text = (out / "report.md").read_text()  # the sampling corrector's assist: none, 0 in every clip's row
    assert "residual root forces: none" in text and "| assist F/mg mean / max | assist tau/mgh mean / max |" in text
    assert text.count("| 0.000 / 0.000 | 0.000 / 0.000 |") == 2
    assert (out / "curves" / "clip0.png").exists()
    before = (out / "clip0.npz").read_bytes()
    r2 = correct_files(files + [paths[2]], out, config=FAST, progress=False)
    assert r2["skipped"] == 3 and r2["written"] == 1
    assert (out / "clip0.npz").read_bytes() == before
    assert len(read_manifest(out / "manifest.jsonl")) == 4
    # a rerun with other physics is refused, naming the knob, and nothing written is touched; the thread count
    # (which does not change a clip) may differ
    info = (out / "run.json").read_text()
    with pytest.raises(ValidationError, match=r"ctrl_ramp: True -> False"):
        correct_files(files, out, config=FAST.replace(ctrl_ramp=False), progress=False)
    with pytest.raises(ValidationError, match=r"seed: 0 -> 1"):
        correct_files(files, out, config=FAST, seed=1, progress=False)
    assert (out / "run.json").read_text() == info and (out / "clip0.npz").read_bytes() == before
    assert len(read_manifest(out / "manifest.jsonl")) == 4
    r3 = correct_files(files, out, config=dataclasses.replace(FAST, nthread=1), progress=False)
    assert r3["skipped"] == 3 and r3["written"] == 0
    # a run.json from before a knob existed: a knob whose default does what the older version did (ff_support)
    # resumes, one whose default changed what a run does (ctrl_ramp: older versions held their goals) is refused
    rec = json.loads(info)
    for knob, resumes in (("ff_support", True), ("ctrl_ramp", False)):
        old = json.loads(info)
        del old["config"]["config"][knob]
        (out / "run.json").write_text(json.dumps(old))
        if resumes:
            assert correct_files(files, out, config=FAST, progress=False, report=False)["skipped"] == 3
        else:
            with pytest.raises(ValidationError, match=r"ctrl_ramp: False -> True"):
                correct_files(files, out, config=FAST, progress=False, report=False)
    assert rec["config"]["config"]["ff_support"] == "off"


def test_input_floor_scores_each_motion_on_the_floor_it_stands_on():
    """``input_floor``: the input against the floor it was captured on, the output against the simulated plane.
    Oracles: plausibility called directly on the input; lifting the input and its floor together changes neither
    score; the plane lies the lowest joint's height below the raised floor the row's ``after`` uses, so the
    output's penetration on it is no more than on that floor, and its mean signed height more by exactly that."""
    from physaug.evaluate.plausibility import plausibility

    m = _short()
    a = correct_motion(m, config=FAST, seed=3, input_floor=0.0)
    assert a.row["success"] and a.row["input_floor_m"] == 0.0
    want = plausibility(m, 0.0)  # the input at its own rate against the lab floor
    for k in ("penetration_mm", "penetration_max_mm", "floating_mm"):
        assert a.row["before_real_floor"][k] == pytest.approx(want[k], abs=1e-9)
    # HDM05 actor bd's toe tips reach below the lab floor (the input's own floor estimate hides that)
    assert a.row["before_real_floor"]["penetration_max_mm"] > 5.0 > a.row["before"]["penetration_max_mm"]
    plane, raised = a.row["floor_plane_m"], a.row["floor_sim_m"]
    assert 0.005 < raised - plane < 0.05  # the toe tip above the sole, standing
    ar = a.row["after_real_floor"]
    assert ar == {k: float(v) for k, v in plausibility(a.motion, plane).items()}
    assert ar["penetration_mm"] < 1.0  # the written feet do not pass through the simulated plane
    # the same clip 0.3 m up, on a floor 0.3 m up: the same scores, and the same physics (the reference is placed on
    # the floor frame by frame)
    from physaug.conventions import UP_AXIS

    lift = np.zeros(3)
    lift[UP_AXIS] = 0.3
    b = correct_motion(m.replace(root_pos=m.root_pos + lift), config=FAST, seed=3, input_floor=0.3)
    np.testing.assert_allclose(b.track.qpos, a.track.qpos, atol=1e-6)
    for side in ("before_real_floor", "after_real_floor"):
        for k in ("penetration_mm", "floating_mm"):
            assert b.row[side][k] == pytest.approx(a.row[side][k], abs=1e-3), (side, k)
    # without it, the rows are as before
    assert "before_real_floor" not in correct_motion(m, config=FAST, seed=3).row
    for bad in (float("nan"), float("inf"), "floor"):
        with pytest.raises(ValidationError, match="input floor"):
            correct_motion(m, config=FAST, input_floor=bad)


def test_input_floor_reaches_the_manifest_report_and_run_record(tmp_path, clips):
    paths, _ = clips
    out = tmp_path / "out"
    res = correct_files([paths[0]], out, config=FAST, progress=False, input_floor=0.0)
    row = res["rows"][0]
    assert row["input_floor_m"] == 0.0 and "penetration_mm" in row["after_real_floor"]
    assert json.loads((out / "run.json").read_text())["config"]["input_floor"] == 0.0
    assert "real floors" in (out / "report.md").read_text()
    with pytest.raises(ValidationError, match="--input-floor"):  # refused before anything is written
        correct_files([paths[0]], tmp_path / "nan", config=FAST, progress=False, input_floor=float("nan"))
    assert not (tmp_path / "nan").exists()
    # its scores are part of the run's settings: another floor does not resume the folder
    with pytest.raises(ValidationError, match=r"input_floor: 0.0 -> None"):
        correct_files([paths[0]], out, config=FAST, progress=False)


def test_worker_processes_match_one_process(tmp_path, clips):
    """--workers 2 (a process pool: motions and skeletons are pickled) gives the same files as one process."""
    paths, bad = clips
    files = [paths[0], bad, paths[1]]
    one = correct_files(files, tmp_path / "one", config=FAST, progress=False, report=False)
    two = correct_files(files, tmp_path / "two", config=FAST, workers=2, progress=False, report=False)
    assert (one["written"], one["rejected"]) == (two["written"], two["rejected"]) == (2, 1)
    for name in ("clip0.npz", "clip1.npz"):
        a, b = load_motion(tmp_path / "one" / name), load_motion(tmp_path / "two" / name)
        assert a.allclose(b, atol=0)
    ra = {r["source"]: r for r in read_manifest(tmp_path / "one" / "manifest.jsonl")}
    rb = {r["source"]: r for r in read_manifest(tmp_path / "two" / "manifest.jsonl")}
    assert all(ra[k].get("reward_mean") == rb[k].get("reward_mean") for k in ra)


def test_killed_run_leaves_only_complete_files(tmp_path, clips):
    paths, _ = clips
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "physaug.cli", "correct", *map(str, paths), "--out", str(out), "--samples", "8",
           "--horizon", "4", "--retries", "1", "--no-progress"]
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    man = out / "manifest.jsonl"
    t0 = time.time()
    while time.time() - t0 < 120:  # kill right after the first clip is listed
        if man.exists() and man.read_text().count("\n") >= 1:
            break
        time.sleep(0.01)
    p.send_signal(signal.SIGKILL)
    p.wait()
    listed = {r["output"] for r in read_manifest(man)}
    assert listed and len(listed) < 3
    for f in out.glob("*.npz"):
        assert f.name in listed  # nothing unlisted, no partial file
        load_motion(f)
    assert not list(out.glob("*.tmp*")) and not list(out.glob(".*"))
    r = subprocess.run(cmd, env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    rows = read_manifest(man)
    assert sorted(x["output"] for x in rows) == ["clip0.npz", "clip1.npz", "clip2.npz"]
    assert json.loads((out / "run.json").read_text())["config"]["config"]["retries"] == 1  # the CLI flag
    assert all("retries" in x for x in rows)


@pytest.mark.slow
def test_ray_matches_local_bit_for_bit(tmp_path, clips):
    ray = pytest.importorskip("ray")
    paths, _ = clips
    loc = correct_files(paths[:2], tmp_path / "local", config=FAST, seed=5, progress=False, report=False)
    try:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        rr = correct_files(paths[:2], tmp_path / "ray", config=FAST, seed=5, ray_address="local", workers=2,
                           progress=False, report=False)
    finally:
        ray.shutdown()
    assert loc["written"] == rr["written"] == 2
    for name in ("clip0.npz", "clip1.npz", "curves/clip0.npz", "curves/clip1.npz"):
        a = np.load(tmp_path / "local" / name)
        b = np.load(tmp_path / "ray" / name)
        for k in a.files:
            np.testing.assert_array_equal(a[k], b[k], err_msg=f"{name}:{k}")


def test_contact_reference_puts_flat_stance_feet_on_the_floor():
    """Oracle: numpy FK of the contact-aware reference. Stance foot boxes touch z = 0 and are flat
    (corner heights span exactly the box height), no foot is below the floor, and every body but the
    feet keeps the source rotation (the default map's)."""
    from physaug import rotations as R
    from physaug.humanoid import Retargeter, build_humanoid

    m = load_motion(SAMPLE)
    hum = build_humanoid(m.skeleton)
    rt = Retargeter(hum, m.skeleton)
    ref = rt.to_reference(m, fps=30.0, feet="contact")
    src = rt.to_reference(m, fps=30.0)
    w = ref.meta["contact"]
    assert w.shape == (ref.n_frames, 2) and (w.max(axis=1) > 0.5).mean() > 0.9  # a kick: one foot always down
    corners = hum.foot_corners(ref.qpos)
    assert corners[..., 2].min() > -5e-4  # the smoothed swing clearance leaves at most a fraction of a mm
    for k, sl in enumerate((slice(0, 8), slice(8, 16))):
        st = w[:, k] > 0.99
        assert st.sum() >= 5
        z = corners[st][:, sl, 2]
        box_h = 2 * hum.foot_boxes[("l_foot", "r_foot")[k]][1][2]
        np.testing.assert_allclose(z.max(axis=1) - z.min(axis=1), box_h, atol=1e-6)  # flat
        assert np.median(z.min(axis=1)) < 0.005  # on the floor
    _, xq = hum.fk(ref.qpos)
    _, xq0 = hum.fk(src.qpos)
    from physaug.humanoid.mjcf import BODY_NAMES

    keep = [i for i, b in enumerate(BODY_NAMES) if not b.endswith("_foot")]
    ang = R.angle_between(xq[:, keep], xq0[:, keep])
    assert ang.max() < 1e-6


def test_contact_reference_swing_foot_points_along_the_source_toe():
    """Oracle: the source's own ankle -> toe direction. In swing (contact weight 0) the reference sole
    points along it (the humanoid's rest ankle -> toe vector turned by the foot's world rotation), also
    where the toe points nearly straight up (the bundled kick's peak, a 5 mm horizontal length, where a
    heading-and-pitch foot flipped by up to 180 degrees); in swing the foot turns smoothly from frame
    to frame, and it stays within its joint's range."""
    from physaug import rotations as R
    from physaug.humanoid import Retargeter, build_humanoid
    from physaug.humanoid.mjcf import BODY_NAMES, JOINT_BODIES, to_mj_vec
    from physaug.kinematics.fk import resample

    m = load_motion(SAMPLE)
    hum = build_humanoid(m.skeleton)
    rt = Retargeter(hum, m.skeleton)
    ref = rt.to_reference(m, fps=30.0, feet="contact")
    pos = resample(m, 30.0).positions()
    w = ref.meta["contact"]
    _, xq = hum.fk(ref.qpos)
    kp = hum.keypoints
    steep = n_swing = 0
    for k, s in enumerate("lr"):
        swing = w[:, k] < 1e-9
        u = to_mj_vec(pos[:, rt.kp_index[f"toe_{s}"]] - pos[:, rt.kp_index[f"ankle_{s}"]])
        u /= np.linalg.norm(u, axis=-1, keepdims=True)
        v = to_mj_vec(kp[f"toe_{s}"] - kp[f"ankle_{s}"])
        sole = R.apply(xq[:, BODY_NAMES.index(f"{s}_foot")], np.broadcast_to(v / np.linalg.norm(v), u.shape))
        cosang = np.sum(sole * u, axis=-1)[swing]
        n_swing += int(swing.sum())
        if swing.any():
            assert cosang.min() > np.cos(np.deg2rad(1.0)), np.degrees(np.arccos(cosang.min()))
        steep += int((np.abs(u[swing, 2]) > 0.95).sum())
        jq = ref.qpos[:, 7:].reshape(-1, 15, 4)[:, JOINT_BODIES.index(f"{s}_foot")]
        step = np.degrees(R.angle_between(jq[1:], jq[:-1]))
        both = swing[1:] & swing[:-1]
        turn = np.degrees(np.arccos(np.clip(np.sum(u[1:] * u[:-1], axis=-1), -1.0, 1.0)))  # the source toe's turn
        if both.any():  # in swing the foot turns about as much as the source's toe (the flip: ~170 degrees a frame)
            assert (step - turn)[both].max() < 20.0, (step - turn)[both].max()
        assert step.max() < 90.0, step.max()  # lift-off and touch-down blend flat <-> source foot over ~2 frames
        assert np.degrees(np.linalg.norm(R.to_rotvec(jq), axis=-1)).max() < np.degrees(hum.joint_range[JOINT_BODIES.index(f"{s}_foot")])
    assert n_swing >= 10 and steep >= 1  # the bundled kick does point its toe up: the case the test is about


def test_cli_defaults_are_the_config_defaults():
    """Oracle: MPCConfig's own defaults. `physaug correct` with no tuning flags builds exactly MPCConfig()
    (the help shows the CLI's defaults, so they must not drift from the config's)."""
    import argparse

    from physaug.commands import correct as cmd

    p = argparse.ArgumentParser()
    cmd.add_arguments(p)
    a = p.parse_args(["x.amc", "--out", "o"])
    d = MPCConfig()
    assert (a.samples, a.horizon, a.replan_every, a.sigma, a.retries, a.threads) == (
        d.samples, d.horizon, d.replan_every, d.sigma, d.retries, d.nthread)
    assert (a.fps, a.sim_hz, a.reference_feet) == (d.actuation.control_hz, d.actuation.sim_hz, d.actuation.reference_feet)


def test_cli_set_reaches_any_knob_and_rejects_unknown_ones(tmp_path):
    """`--set KNOB=VALUE` ends up in the resolved config the run saves (run.json); unknown knobs and
    bad values are refused before anything is written."""
    import argparse

    from physaug.commands import correct as cmd
    from physaug.errors import ValidationError

    assert cmd.parse_knobs(["w_body=100", "sigma=0.12", "ff_support=full", 'reference_feet="source"']) == {
        "w_body": 100, "sigma": 0.12, "ff_support": "full", "reference_feet": "source"}
    with pytest.raises(ValidationError):
        cmd.parse_knobs(["w_body"])
    from physaug.commands import parse_key_values

    assert parse_key_values(["seed=1", 'name="a"', "on=false"], "x", bare_words=False) == {
        "seed": 1, "name": "a", "on": False}
    with pytest.raises(ValidationError, match="x: value of 'name' is not JSON"):
        parse_key_values(["name=a"], "x", bare_words=False)  # strings need quotes
    with pytest.raises(ValidationError, match="not KEY=VALUE"):
        parse_key_values(["=1"], "x")
    f = tmp_path / "in" / "short.npz"
    save_motion(_short(13), f)
    p = argparse.ArgumentParser()
    cmd.add_arguments(p)
    out = tmp_path / "out"
    assert cmd.run(p.parse_args([str(f), "--out", str(out), "--samples", "4", "--horizon", "2", "--no-progress",
                                 "--set", "w_body=100", "--set", "w_com=20", "--set", "knots=2"])) == 0
    cfg = json.loads((out / "run.json").read_text())["config"]["config"]
    assert (cfg["w_body"], cfg["w_com"], cfg["samples"], cfg["sigma"]) == (100, 20, 4, MPCConfig().sigma)
    for bad, msg in (("w_bdy=1", "unknown knobs"), ("ff_support=round", "ff_support"),
                     ("cone=elliptic", "cone is no longer a knob"), ("samples=abc", "samples must be int"),
                     ("sigma=true", "sigma must be float"), ("ctrl_ramp=no", "ctrl_ramp must be bool"),
                     ("prune_steps=[3,\"x\"]", "prune_steps must be a list of numbers or str"),
                     ("knots=2.5", "knots must be int")):
        with pytest.raises(ValidationError, match=msg):
            cmd.run(p.parse_args([str(f), "--out", str(tmp_path / "bad"), "--set", bad]))
    assert not (tmp_path / "bad").exists()



@pytest.mark.parametrize("bad", [{"w_local": -1.0}, {"ff_support": "round"}, {"toe_floor": "yes"}, {"toe_floor": 1},
                                 {"kv_cap": -1.0}, {"kv_cap": float("inf")}])
def test_mpc_config_rejects_bad_knobs(bad):
    from physaug.errors import ValidationError

    with pytest.raises(ValidationError, match="MPCConfig"):
        MPCConfig.from_dict(bad).validate()


def test_removed_knobs_are_refused_by_name():
    from physaug.errors import ValidationError

    with pytest.raises(ValidationError, match="MPCConfig: ankle_support, cone are no longer knobs"):
        MPCConfig.from_dict({"samples": 4, "cone": "elliptic", "ankle_support": 0.5})
    # at the values where they did nothing (an older run's record) they are dropped
    assert MPCConfig.from_dict({"samples": 4, "cone": "pyramidal", "ankle_support": None}) == MPCConfig(samples=4)


def test_pruning_survivors_by_hand():
    """Oracle: the survivors of a pruning step picked by hand (lowest costs, the nominal kept, NaN last)."""
    from physaug.humanoid import build_humanoid
    from physaug.physics.mpc import MPCTracker

    tk = MPCTracker(build_humanoid(None), MPCConfig(samples=8, horizon=4, prune_steps=(2,), prune_keep=0.4))
    try:
        alive = np.array([0, 2, 3, 5, 7])
        j = np.array([9.0, 1.0, np.nan, 0.5, 3.0])  # the nominal (sample 0) is the worst
        # ceil(0.4 * 5) = 2 kept: the nominal and sample 5 (cost 0.5)
        np.testing.assert_array_equal(tk._survivors(alive, j), [0, 5])
        np.testing.assert_array_equal(tk._survivors(np.array([3, 4]), np.array([np.inf, 2.0])), [4])
    finally:
        tk.close()


def _stand_rollout_inputs(tk, K, H, seed=0):
    """A standing start state, random joint targets around the rest pose and the feedback's reference arrays."""
    from physaug import rotations as Rot

    q0 = tk.m.qpos0.copy()
    q0[2] = 1.0
    state = tk._state(q0, np.zeros(tk.m.nv))
    rng = np.random.default_rng(seed)
    base_q = Rot.from_rotvec(0.2 * rng.standard_normal((K, H, 15, 3)))
    fb = {"root": np.tile(q0[3:7], (H, 1)), "contact": np.ones((H, 2)), "com": np.zeros((H, 3)),
          "vel": np.zeros((H, 3))}
    return state, base_q, np.zeros((H, 45)), fb


def test_pruned_rollout_matches_the_full_rollout_of_its_survivors():
    """Oracle: each sample's physics does not depend on the batch, so the survivors of a pruned rollout have
    exactly the states of the unpruned rollout; the pruning callback sees the states so far; steps counted."""
    from physaug.humanoid import build_humanoid
    from physaug.physics.mpc import NU, MPCTracker

    K, H = 8, 5
    tk = MPCTracker(build_humanoid(None), MPCConfig(samples=K, horizon=H, prune_steps=(2, 4), prune_keep=0.5))
    try:
        state, base_q, ff, fb = _stand_rollout_inputs(tk, K, H)
        full = np.empty((K, H, tk.nstate))
        cfull = np.empty((K, H, NU))
        alive, steps = tk._rollout(state, base_q, ff, fb, full, cfull)
        assert steps == K * H * tk.nsub
        np.testing.assert_array_equal(alive, np.arange(K))
        seen = []

        def prune(al, h, S):
            # the rows so far equal the full rollout's; keep the samples whose pelvis is highest at step h-1
            np.testing.assert_array_equal(S[al, :h], full[al, :h])
            seen.append(h)
            z = S[al, h - 1, 3]
            return tk._survivors(al, -z)

        S = np.empty((K, H, tk.nstate))
        C = np.empty((K, H, NU))
        alive, steps = tk._rollout(state, base_q, ff, fb, S, C, lambda al, h: prune(al, h, S))
        assert seen == [2, 4] and len(alive) == 2 and 0 in alive
        np.testing.assert_array_equal(S[alive], full[alive])
        np.testing.assert_array_equal(C[alive], cfull[alive])
        assert steps == (K * 2 + 4 * 2 + 2 * 1) * tk.nsub
    finally:
        tk.close()


def test_pruned_tracking_counts_its_steps_and_is_deterministic():
    m = _short()
    cfg = MPCConfig(samples=8, horizon=4, knots=2, prune_steps=(1, 3), prune_keep=0.5)
    a = correct_motion(m, config=cfg, seed=3)
    b = correct_motion(m, config=MPCConfig.from_dict({**cfg.to_dict(), "prune_steps": [1, 3]}), seed=3)
    np.testing.assert_array_equal(a.track.qpos, b.track.qpos)
    assert a.row["success"] and a.track.info["retries"] == 0
    # 8 samples for step 0, 4 for steps 1-2, 2 for step 3; 8 substeps (240 / 30) each
    assert a.track.physics_steps == (8 + 4 * 2 + 2) * 8 * a.track.info["replannings"]
    plain = correct_motion(m, config=dataclasses.replace(FAST, prune_steps=()), seed=3)  # unpruned
    assert plain.track.physics_steps == 8 * 4 * 8 * plain.track.info["replannings"]
    # (the two may track alike: pruning only skips samples that rank low early, and the winner can survive every
    # replanning)


@pytest.mark.parametrize("bad", [{"prune_steps": (0,)}, {"prune_steps": (4,)}, {"prune_steps": (3, 2)},
                                 {"prune_steps": (2, 2)}, {"prune_steps": (2.5,)}, {"prune_steps": 3}, {"prune_keep": 0.0},
                                 {"prune_keep": 1.5}])
def test_pruning_knobs_are_validated(bad):
    with pytest.raises(Exception, match="prune"):
        MPCConfig(**{"horizon": 4, **bad}).validate()


# -- pruning by default, and the unpruned fallback ---------------------------------------------------
def test_auto_pruning_steps_and_their_physics_cost():
    assert MPCConfig().prune_plan() == (3, 6)
    assert MPCConfig(horizon=4).prune_plan() == (1, 2) and MPCConfig(horizon=1).prune_plan() == ()
    assert MPCConfig(horizon=20).prune_plan() == (6, 12) and MPCConfig(prune_steps=[2]).prune_plan() == (2,)
    with pytest.raises(ValidationError, match="auto"):
        MPCConfig(prune_steps="half").validate()
    # the default at K = 8, H = 4 prunes before steps 1 and 2: 8 + 4 + 2 x 2 = 16 sample-steps a replanning
    c = correct_motion(_short(), config=FAST, seed=3)
    assert c.track.physics_steps == 16 * 8 * c.track.info["replannings"]
    assert c.row["fallback"] is None  # it succeeded: no second attempt


def test_a_failed_clip_is_corrected_once_more_with_the_fallback_knobs():
    m = _short()
    strict = dict(samples=8, horizon=4, knots=2, retries=0, error_limit=0.01)
    first = correct_motion(m, config=MPCConfig(**strict, fallback=None), seed=3)
    assert not first.track.success
    # oracle: the fallback attempt is the clip corrected from the start with the fallback's knobs
    knobs = {"error_limit": 0.5, "prune_steps": []}
    want = correct_motion(m, config=MPCConfig(**{**strict, **knobs}, fallback=None), seed=3)
    assert want.track.success
    got = correct_motion(m, config=MPCConfig(**strict, fallback=knobs), seed=3)
    np.testing.assert_array_equal(got.track.qpos, want.track.qpos)
    assert got.track.success and got.row["success"]
    assert got.track.physics_steps == first.track.physics_steps + want.track.physics_steps  # both attempts paid
    fb = got.row["fallback"]
    assert fb["used"] and fb["knobs"] == knobs and fb["other_failed_frame"] == first.track.failed_frame
    assert fb["other_physics_steps"] == first.track.physics_steps
    # both fail: the attempt that got further is kept (here the first: the fallback's error limit is tighter)
    tighter = correct_motion(m, config=MPCConfig(**{**strict, "error_limit": 0.001}, fallback=None), seed=3)
    assert not tighter.track.success and len(tighter.track.qpos) < len(first.track.qpos)
    both = correct_motion(m, config=MPCConfig(**strict, fallback={"error_limit": 0.001}), seed=3)
    np.testing.assert_array_equal(both.track.qpos, first.track.qpos)
    assert not both.row["success"] and both.row["fallback"]["used"] is False
    assert both.row["fallback"]["other_failed_frame"] == tighter.track.failed_frame
    assert both.track.physics_steps == first.track.physics_steps + tighter.track.physics_steps


def test_the_first_attempt_gives_up_for_the_fallback_after_fallback_after_retries():
    m = _short()
    strict = dict(samples=8, horizon=4, knots=2, error_limit=0.01)
    one = correct_motion(m, config=MPCConfig(**strict, retries=1, fallback=None), seed=3)
    assert not one.track.success and one.row["retries"] == 1
    got = correct_motion(m, config=MPCConfig(**strict, retries=3, fallback={"error_limit": 0.5}, fallback_after=1),
                         seed=3)
    want = correct_motion(m, config=MPCConfig(**{**strict, "error_limit": 0.5}, retries=3, fallback=None), seed=3)
    fb = got.row["fallback"]
    assert fb["used"] and fb["other_retries"] == 1 and fb["other_physics_steps"] == one.track.physics_steps
    np.testing.assert_array_equal(got.track.qpos, want.track.qpos)  # the fallback keeps all its retries
    assert got.row["retries"] == want.row["retries"]
    for bad in (-1, 1.5, True):
        with pytest.raises(ValidationError, match="fallback_after"):
            MPCConfig(fallback_after=bad).validate()


def test_the_run_report_shows_retries_and_the_fallback(tmp_path):
    f = tmp_path / "clip.npz"
    save_motion(_short(), f)
    strict = dict(samples=8, horizon=4, knots=2, retries=0, error_limit=0.01)
    correct_files([f], tmp_path / "out", config=MPCConfig(**strict, fallback={"error_limit": 0.5}), seed=3,
                  progress=False)
    row = next(r for r in read_manifest(tmp_path / "out" / "manifest.jsonl") if r.get("status") == "ok")
    assert row["success"] and row["fallback"]["used"]
    text = (tmp_path / "out" / "report.md").read_text()
    assert "| retries |" in text and f"| {row['output']} | yes | - | 0, fallback kept |" in text


@pytest.mark.parametrize("bad", [{"fallback": {"nope": 1}}, {"fallback": {"fallback": {}}}, {"fallback": [1]},
                                 {"fallback": {"horizon": 0}}, {"fallback": {"prune_steps": [12]}},
                                 {"fallback": {"control_hz": 60.0}}, {"fallback": {"reference_feet": "source"}}])
def test_bad_fallback_knobs_are_refused(bad):
    with pytest.raises(ValidationError, match="fallback|unknown"):
        MPCConfig(**bad).validate()


def test_no_fallback_when_it_would_change_nothing():
    assert MPCConfig(prune_steps=()).fallback_config() is None
    assert MPCConfig(fallback=None).fallback_config() is None and MPCConfig(fallback={}).fallback_config() is None
    assert MPCConfig(prune_steps=[3, 6], fallback={"prune_steps": "auto"}).fallback_config() is None
    assert MPCConfig().fallback_config().prune_plan() == ()


def test_correct_motion_refuses_a_bad_fallback_before_tracking():
    with pytest.raises(ValidationError, match="fallback"):
        correct_motion(_short(), config=MPCConfig(samples=8, horizon=4, knots=2, fallback=[1]), seed=3)


def test_swing_clearance_lifts_a_dipping_foot_smoothly():
    """Closed form: a swing foot dipping 3 cm below the floor in one frame. The per-frame lift (the old rule) is a
    3 cm spike, a 6 cm second difference (54 m/s^2 at 30 Hz); the smoothed clearance lifts that frame by at least
    95 % of it (a Gaussian of sigma r/2 over a plateau of 2r + 1 frames: erf(sqrt 2) = 0.954), changes nothing more
    than r + 3 sigma frames away, and its second difference is a fifth of the spike's or less."""
    from physaug.humanoid import mapping as MP

    T = 41
    low = np.full((T, 2), 0.05)
    low[20, 1] = -0.03
    dz = np.zeros(T)
    out = MP.swing_clearance(dz, low, 30.0)
    assert out[20] >= 0.95 * 0.03 and out.max() <= 0.03 + 1e-12
    np.testing.assert_array_equal(out[:15], 0.0)
    np.testing.assert_array_equal(out[26:], 0.0)
    spike = dz + np.maximum(0.0, -low.min(axis=-1) - dz)
    assert np.abs(np.diff(out, 2)).max() <= 0.2 * np.abs(np.diff(spike, 2)).max()
    # nothing to clear: unchanged
    np.testing.assert_array_equal(MP.swing_clearance(dz + 0.01, np.full((T, 2), 0.02), 30.0), dz + 0.01)


@pytest.mark.parametrize("clip", ["hdm05/HDM_bd_kickLFront1Reps_002_120.amc", "cmu/11_01-kick.amc",
                                  "cmu/07_05-walk.amc"])
def test_contact_reference_feet_turn_no_faster_than_the_sources(clip, sample_dir):
    """Oracle: the source-feet reference of the same clip (each foot turned by the source's own foot joint).
    From one 30 Hz frame to the next, the contact reference's feet may turn faster than the source's only
    where they are flattened onto the floor or lifted off it, by at most 40 degrees. The clips hold the hard cases:
    a toe pointing steeply down, whose heading swings (HDM_bd_..._002 and the walk), and a toe turned past 90
    degrees from the pelvis's heading (11_01)."""
    from physaug.humanoid import Retargeter, build_humanoid
    from physaug.humanoid.mjcf import BODY_NAMES
    from physaug import rotations as R

    m = load_motion(sample_dir / clip)
    hum = build_humanoid(m.skeleton)
    rt = Retargeter(hum, m.skeleton)
    feet = [BODY_NAMES.index("l_foot"), BODY_NAMES.index("r_foot")]

    def turns(feet_mode):
        _, xq = hum.fk(rt.to_reference(m, fps=30.0, feet=feet_mode).qpos)
        return np.degrees(R.angle_between(xq[1:, feet], xq[:-1, feet]))

    excess = turns("contact") - turns("source")
    assert excess.max() < 40.0, (clip, excess.max(), np.unravel_index(excess.argmax(), excess.shape))


def test_lateral_axes_never_flip_between_frames():
    """Closed-form case: a level axis turning smoothly through 360 degrees, given with a random sign each frame,
    comes back with one sign throughout (consecutive frames at most the true turn apart); with no trust it is
    the pelvis's axis, with full trust the level axis itself, up to its sign."""
    from physaug.humanoid.mapping import _lateral_axes

    T = 400
    ang = np.linspace(0.0, 2 * np.pi, T)
    true = np.stack([np.cos(ang), np.zeros(T), np.sin(ang)], axis=-1)
    sign = np.where(np.random.default_rng(0).random(T) < 0.5, -1.0, 1.0)[:, None]
    body = np.tile([1.0, 0.0, 0.0], (T, 1))
    out = _lateral_axes(true * sign, body, np.ones(T))
    step = np.sum(out[1:] * out[:-1], axis=-1)
    assert step.min() > np.cos(2 * np.pi / (T - 1)) - 1e-9
    np.testing.assert_allclose(np.abs(np.sum(out * true, axis=-1)), 1.0, atol=1e-12)
    np.testing.assert_array_equal(_lateral_axes(true * sign, body, np.zeros(T)), body)


@pytest.mark.parametrize("which", ["kick", "walk"])
def test_contact_reference_keeps_the_sources_vertical_accelerations(which, cmu_walk):
    """Oracle: the source-feet reference of the same clip (one global placement, the mocap's own vertical
    motion). Placing the stance feet on the floor frame by frame must not add vertical jerks the body cannot
    make: the CoM's vertical acceleration (interior frames, 30 Hz) stays within 1.5x the source's at the 95th
    percentile, and below -g (faster than a free fall) in no more than 2 % of the frames."""
    from physaug.humanoid import Retargeter, build_humanoid

    m = load_motion(SAMPLE) if which == "kick" else cmu_walk
    hum = build_humanoid(m.skeleton)
    rt = Retargeter(hum, m.skeleton)

    def acc(feet):
        ref = rt.to_reference(m, fps=30.0, feet=feet)
        return (np.diff(ref.com[:, 2], 2) * 900.0)[5:-5]

    a, a0 = acc("contact"), acc("source")
    assert np.percentile(np.abs(a), 95) <= 1.5 * np.percentile(np.abs(a0), 95) + 1.0
    assert np.mean(a < -9.81) <= 0.02


def test_a_rollout_that_blows_up_stays_non_finite():
    """MuJoCo resets a diverged simulation to the rest pose by default, a finite state that could score well;
    the tracker turns that off, so a diverged sample's states stay non-finite: its cost becomes inf and an executed
    step that diverged is a "nan" failure."""
    from physaug.humanoid import build_humanoid
    from physaug.physics.mpc import NQ, NV, MPCTracker

    K, H = 2, 3
    tk = MPCTracker(build_humanoid(None), MPCConfig(samples=K, horizon=H))
    try:
        state, base_q, ff, fb = _stand_rollout_inputs(tk, K, H)
        bad = state.copy()
        bad[1 + NQ:1 + NQ + NV] = 1e30  # qvel
        good = np.empty((K, H, tk.nstate))
        tk._rollout(state, base_q, ff, fb, good, None)
        S = np.empty((K, H, tk.nstate))
        tk._rollout(bad, base_q, ff, fb, S, None)
        assert not np.isfinite(S[:, -1, 1:1 + NQ]).all()
        assert tk._failed(S[0, -1, 1:1 + NQ], None, H - 1, 0.5) == "nan"
        # the diverged rollout leaves nothing behind in the rollout threads' data (warm start included)
        again = np.empty((K, H, tk.nstate))
        tk._rollout(state, base_q, ff, fb, again, None)
        np.testing.assert_array_equal(again, good)
    finally:
        tk.close()


def test_feedforward_with_per_frame_gains_matches_each_frames_own_gains():
    """Oracle: the offsets of frame t with per-frame gains are those computed with frame t's gains for the whole
    clip (gains that change with the contact phase)."""
    from physaug.humanoid import Retargeter, build_humanoid
    from physaug.physics.actuation import feedforward_targets
    from physaug.physics.mpc import MPCTracker

    m = _short()
    hum = build_humanoid(m.skeleton)
    ref = Retargeter(hum, m.skeleton).to_reference(m, fps=30.0, feet="contact")
    tk = MPCTracker(hum, MPCConfig(samples=2))
    try:
        soft_kp, soft_kd = tk.kp * 0.3, tk.kd * 0.3
        T = ref.n_frames
        pick = np.arange(T) % 2 == 1
        kp_t = np.where(pick[:, None], soft_kp, tk.kp)
        kd_t = np.where(pick[:, None], soft_kd, tk.kd)
        got = feedforward_targets(tk.m, ref, kp_t, kd_t, 0.5)
        stiff = feedforward_targets(tk.m, ref, tk.kp, tk.kd, 0.5)
        soft = feedforward_targets(tk.m, ref, soft_kp, soft_kd, 0.5)
        np.testing.assert_array_equal(got[~pick], stiff[~pick])
        np.testing.assert_array_equal(got[pick], soft[pick])
        assert not np.array_equal(stiff, soft)
    finally:
        tk.close()


def test_kv_cap_bounds_each_servos_damping_and_nothing_else():
    """Oracle: MuJoCo's own actuator forces. With zero position error the servo force is ``-kv qdot``: capped, each
    joint's is ``min(kv, kv_cap 2 I / dt) / kv`` times the plain model's (``I`` the smallest diagonal inertia of
    its three dofs at the rest pose); with a position error and no velocity the forces are the plain model's (kp
    unchanged). ``kv_cap`` 0 leaves the model as built."""
    import mujoco

    from physaug.humanoid import build_humanoid
    from physaug.physics.mpc import MPCTracker

    hum = build_humanoid(None)
    plain = MPCTracker(hum, MPCConfig.from_dict({"samples": 2, "kv_cap": 0.0}))
    capped = MPCTracker(hum, MPCConfig.from_dict({"samples": 2, "kv_cap": 1.0}))
    assert MPCConfig().actuation.kv_cap == 1.0  # the default
    try:
        dt = plain.m.opt.timestep
        inertia = plain.m.dof_M0[6:].reshape(15, 3).min(axis=1)
        expect = np.minimum(1.0, 2.0 * inertia / dt / plain.kd)
        assert (expect < 1.0).any() and (expect == 1.0).any()  # the light joints are capped, the heavy ones not
        qvel = np.random.default_rng(0).standard_normal(plain.m.nv)

        def force(tk, ctrl_offset, v):
            d = mujoco.MjData(tk.m)
            d.qpos[:] = hum.rest_qpos()
            d.qvel[:] = v
            mujoco.mj_kinematics(tk.m, d)
            mujoco.mj_forward(tk.m, d)
            d.ctrl[:] = d.actuator_length + ctrl_offset
            mujoco.mj_forward(tk.m, d)
            return d.actuator_force.copy()

        damp = [force(tk, 0.0, 0.01 * qvel) for tk in (plain, capped)]
        np.testing.assert_allclose(damp[1], damp[0] * np.repeat(expect, 3), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(capped.kd, plain.kd * expect, rtol=1e-12)
        np.testing.assert_array_equal(capped.kp, plain.kp)
        spring = [force(tk, 0.01, 0.0) for tk in (plain, capped)]
        np.testing.assert_array_equal(spring[1], spring[0])
        np.testing.assert_array_equal(plain.m.actuator_biasprm, hum.compile().actuator_biasprm)  # 0: as built
        np.testing.assert_array_equal(plain.kd, hum.kd)
    finally:
        for tk in (plain, capped):
            tk.close()


def test_a_capped_servo_does_not_chatter_at_its_torque_limit():
    """A free foot (the humanoid in the air) whose ankle target jumps 1 rad: the plain servo's torque flips between
    its limits from one physics step to the next many times (MuJoCo's implicit step drops a clamped actuator's
    damping), the capped one's at most twice, and it settles on the target."""
    import mujoco

    from physaug.humanoid import build_humanoid
    from physaug.humanoid.mjcf import JOINT_BODIES
    from physaug.physics.mpc import MPCTracker

    hum = build_humanoid(None)
    flips, err = {}, {}
    for cap in (0.0, 1.0):
        tk = MPCTracker(hum, MPCConfig.from_dict({"samples": 2, "kv_cap": cap}))
        try:
            d = mujoco.MjData(tk.m)
            d.qpos[:] = hum.rest_qpos()
            d.qpos[2] += 5.0  # no contact within the 0.4 s
            mujoco.mj_forward(tk.m, d)
            a = 3 * JOINT_BODIES.index("l_foot") + 1
            d.ctrl[:] = d.actuator_length
            d.ctrl[a] += 1.0
            lim = tk.m.actuator_forcerange[a, 1]
            f = []
            for _ in range(96):
                mujoco.mj_step(tk.m, d)
                f.append(d.actuator_force[a])
            f = np.array(f)
            at = np.abs(f) >= lim * (1 - 1e-9)
            flips[cap] = int(np.sum(at[1:] & at[:-1] & (np.sign(f[1:]) != np.sign(f[:-1]))))
            err[cap] = abs(d.ctrl[a] - d.actuator_length[a])
        finally:
            tk.close()
    assert flips[0.0] >= 8, flips
    assert flips[1.0] <= 2, flips
    assert err[1.0] < 1e-3, err


def _replay(tk, tr, ramp: bool) -> np.ndarray:
    """The tracker's executed servo goals ``tr.ctrl`` simulated again with ``mj_step``, one substep at a time:
    held over each control step, or (``ramp``) moved linearly from the previous step's goal. States ``[T, 67]``."""
    import mujoco

    d = mujoco.MjData(tk.m)
    d.qpos[:], d.qvel[:] = tr.qpos[0], tr.qvel[0]
    out = [d.qpos.copy()]
    for t, goal in enumerate(tr.ctrl):
        start = tr.ctrl[t - 1] if ramp and t > 0 else goal
        for s in range(tk.nsub):
            d.ctrl[:] = start + (s + 1) / tk.nsub * (goal - start)
            mujoco.mj_step(tk.m, d)
        out.append(d.qpos.copy())
    return np.asarray(out)


def test_ctrl_ramp_moves_each_servo_goal_linearly_over_its_control_step():
    """Oracle: MuJoCo stepped by hand with the servo goal moved linearly over the substeps from the previous control
    step's goal (the first step held) gives the tracker's states, through a retry that backs up (the ramp starts
    from the goal executed before the back-up point); the hold does not give them."""
    from physaug.humanoid import Retargeter, build_humanoid
    from physaug.kinematics.fk import resample
    from physaug.physics.mpc import MPCTracker

    m = load_motion(SAMPLE)
    hum = build_humanoid(m.skeleton)
    base = dict(samples=1, horizon=1, knots=1, replan_every=1, root_feedback=0.0, retries=1, retry_samples=4,
                backtrack_s=0.5, fallback=None)
    cfg = MPCConfig.from_dict({**base, "ctrl_ramp": True})
    ref = Retargeter(hum, m.skeleton).to_reference(resample(m, cfg.actuation.control_hz), feet=cfg.actuation.reference_feet)
    tk = MPCTracker(hum, cfg)
    hold = MPCTracker(hum, MPCConfig.from_dict({**base, "ctrl_ramp": False}))
    try:
        tr = tk.track(ref, seed=0)
        assert tr.info["retries"] == 1 and len(tr.ctrl) > 20
        assert np.abs(_replay(tk, tr, ramp=True) - tr.qpos).max() < 1e-6
        assert np.abs(_replay(tk, tr, ramp=False) - tr.qpos).max() > 1e-3
        # substep_goals (what benchmarks replay) gives the same goals as the hand-made ramp and hold
        g, n = tk.substep_goals(tr.ctrl), tk.nsub
        np.testing.assert_allclose(g[0], np.tile(tr.ctrl[0], (n, 1)))
        np.testing.assert_allclose(g[5, 3], tr.ctrl[4] + 4 / n * (tr.ctrl[5] - tr.ctrl[4]))
        np.testing.assert_array_equal(hold.substep_goals(tr.ctrl)[5], np.tile(tr.ctrl[5], (n, 1)))
        th = hold.track(ref, seed=0)  # the hold's own states are its replay's, and not the ramp's
        assert np.abs(_replay(hold, th, ramp=False) - th.qpos).max() < 1e-6
        assert not np.allclose(th.qpos[2:], tr.qpos[2:len(th.qpos)])
    finally:
        tk.close()
        hold.close()


def _kick_reference(frames: int = 40):
    from physaug.humanoid import Retargeter, build_humanoid
    from physaug.kinematics.fk import resample

    m = load_motion(SAMPLE)
    hum = build_humanoid(m.skeleton)
    ref = Retargeter(hum, m.skeleton).to_reference(resample(m, 30.0), feet="contact")
    return hum, ref


def test_support_wrenches_carry_the_body_as_statics_and_forward_dynamics_say():
    """Oracles: (1) statics in closed form: a body at rest on one foot is held by a force equal to its weight and a
    moment equal to its weight's moment about the foot; (2) MuJoCo's forward dynamics: the reference's frames
    (lifted 2 cm off the floor, so no contact acts), with the feet's support wrenches as applied forces and the
    feed-forward's joint torques as applied joint forces, reproduce the reference's accelerations, root included,
    with one foot or two in contact; the plain feed-forward's torques leave the body falling."""
    import mujoco

    from physaug.humanoid.mjcf import NV
    from physaug.physics.actuation import feedforward_targets, support_wrenches

    hum, ref = _kick_reference()
    m = hum.compile()
    weight = float(m.body_subtreemass[0] * np.linalg.norm(m.opt.gravity))
    feet = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f) for f in ("l_foot", "r_foot")]
    d = mujoco.MjData(m)
    # (1) at rest on the right foot
    d.qpos[:] = hum.rest_qpos()
    mujoco.mj_inverse(m, d)
    jacs = [np.zeros((6, NV)) for _ in feet]
    for b, J in zip(feet, jacs):
        mujoco.mj_jacBody(m, d, J[:3], J[3:], b)
    W = support_wrenches(jacs, [0.0, 1.0], d.qfrc_inverse[:6].copy())
    np.testing.assert_array_equal(W[0], 0.0)
    np.testing.assert_allclose(W[1][:3], [0.0, 0.0, weight], rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(W[1][3:], np.cross(d.subtree_com[0] - d.xpos[feet[1]], [0.0, 0.0, weight]),
                               rtol=1e-9, atol=1e-6)
    W = support_wrenches(jacs, [0.3, 0.7], d.qfrc_inverse[:6].copy())  # two feet: the heavier share carries more
    assert W[0][2] + W[1][2] == pytest.approx(weight, rel=1e-9) and 0.0 < W[0][2] < W[1][2]
    # (2) forward dynamics round trip on the lifted reference
    ref.qpos[:, 2] += 0.02
    T = ref.n_frames
    qacc = np.zeros((T, NV))
    qacc[1:-1] = (ref.qvel[2:] - ref.qvel[:-2]) * (ref.fps / 2.0)
    qacc[0], qacc[-1] = qacc[1], qacc[-2]
    kp3 = np.repeat(np.asarray(hum.kp, dtype=float), 3)
    contact = np.asarray(ref.meta["contact"], dtype=float)
    two = np.tile([0.3, 0.7], (T, 1))  # both feet share the support, unevenly
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
    checked = 0
    for weights, stance in ((contact, None), (two, None), (None, None)):
        tau = feedforward_targets(m, ref, np.asarray(hum.kp, float), np.asarray(hum.kd, float), clip=1e9, lead=0.0,
                                  contact=weights, support="off" if weights is None else "full") * kp3
        errs, falls = [], []
        for t in range(T):
            if weights is not None and not np.any(weights[t] > 0):
                continue
            d.qpos[:], d.qvel[:] = ref.qpos[t], ref.qvel[t]
            mujoco.mj_forward(m, d)
            assert d.ncon == 0
            d.qfrc_applied[:] = 0.0
            d.qfrc_applied[6:] = tau[t]
            d.xfrc_applied[:] = 0.0
            if weights is not None:
                d.qacc[:] = qacc[t]
                mujoco.mj_inverse(m, d)
                for b, J in zip(feet, jacs):
                    mujoco.mj_jacBody(m, d, J[:3], J[3:], b)
                for b, Wf in zip(feet, support_wrenches(jacs, weights[t], d.qfrc_inverse[:6].copy())):
                    # xfrc_applied acts at the body's centre of mass: move the moment there from the body's origin
                    d.xfrc_applied[b, :3] = Wf[:3]
                    d.xfrc_applied[b, 3:] = Wf[3:] + np.cross(d.xpos[b] - d.xipos[b], Wf[:3])
            mujoco.mj_forward(m, d)
            errs.append(np.abs(d.qacc - qacc[t]).max() / max(1.0, np.abs(qacc[t]).max()))
            falls.append(d.qacc[2] - qacc[t, 2])
            checked += 1
        if weights is None:
            assert np.median(falls) < -5.0  # no support: the body falls (-9.8 m/s^2 against the reference's own)
        else:
            assert max(errs) < 1e-6, max(errs)
    assert checked > 2 * T - 10


def test_feasible_wrench_keeps_what_a_floor_can_push_and_cuts_the_rest():
    """Closed forms on a flat and on a turned foot: a wrench whose centre of pressure lies inside the sole and whose
    force lies inside the friction cone comes back unchanged; one whose centre of pressure lies past the toe or the
    side gets it on that edge, with the force and the moment about the foot's vertical axis through the ankle kept;
    too much horizontal force is cut to the cone; a floor that would have to pull gives nothing."""
    from physaug import rotations as R
    from physaug.physics.actuation import feasible_wrench

    sole = (-0.06, 0.22, -0.04, 0.05, -0.07)  # x0, x1, y0, y1, z
    for Rm in (np.eye(3), R.to_matrix(R.from_rotvec(np.array([0.05, -0.1, 0.8])))):
        def wrench(r, F, mz):  # foot frame: a force F at the centre of pressure r on the sole, a yaw moment mz
            Ff = np.asarray(F, dtype=float)
            return np.r_[Rm @ Ff, Rm @ (np.cross([r[0], r[1], sole[4]], Ff) + [0.0, 0.0, mz])]

        def local(W):
            return np.r_[Rm.T @ W[:3], Rm.T @ W[3:]]

        W = wrench((0.1, 0.02), (30.0, -20.0, 700.0), 3.0)
        np.testing.assert_allclose(feasible_wrench(W, Rm, sole, 1.0), W, atol=1e-9)
        for r, edge in (((0.5, 0.02), (0.22, 0.02)), ((0.0, -0.3), (0.0, -0.04)), ((-0.2, 0.09), (-0.06, 0.05))):
            W = wrench(r, (30.0, -20.0, 700.0), 3.0)
            out, want = local(feasible_wrench(W, Rm, sole, 1.0)), local(wrench(edge, (30.0, -20.0, 700.0), 3.0))
            np.testing.assert_allclose(out[:5], want[:5], atol=1e-9)
            assert out[5] == pytest.approx(local(W)[5], abs=1e-9)
        W = wrench((0.1, 0.0), (600.0, 800.0, 500.0), 0.0)
        out, want = local(feasible_wrench(W, Rm, sole, 0.8)), local(wrench((0.1, 0.0), (240.0, 320.0, 500.0), 0.0))
        np.testing.assert_allclose(out[:5], want[:5], atol=1e-9)
        assert out[5] == pytest.approx(local(W)[5], abs=1e-9)
        np.testing.assert_array_equal(feasible_wrench(wrench((0.1, 0.0), (10.0, 0.0, -50.0), 0.0), Rm, sole, 1.0), 0.0)


def test_ff_support_needs_contact_labels_and_changes_the_feed_forward_only():
    """A reference without contact labels is refused by name. With them, one nominal sample (no noise, the same
    start and feedback), the first executed goals of the supported and the plain tracker differ by the difference
    of ``feedforward_targets`` with and without the labels (the oracle) at the step's frame, and by nothing else."""
    from physaug.humanoid import Retargeter
    from physaug.kinematics.fk import resample
    from physaug.physics.actuation import feedforward_targets
    from physaug.physics.mpc import MPCTracker

    hum, ref = _kick_reference()
    m = load_motion(SAMPLE)
    plain_ref = Retargeter(hum, m.skeleton).to_reference(resample(m, 30.0), feet="source")
    base = dict(samples=1, horizon=2, knots=1, retries=0, fallback=None)
    tk = MPCTracker(hum, MPCConfig.from_dict({**base, "ff_support": "feasible"}))
    off = MPCTracker(hum, MPCConfig(**base))
    try:
        with pytest.raises(ValidationError, match="ff_support 'feasible' needs the reference's contact labels"):
            tk.track(plain_ref, max_steps=1)
        a, b = tk.track(ref, max_steps=1), off.track(ref, max_steps=1)
        contact = np.asarray(ref.meta["contact"], dtype=float)
        sup = feedforward_targets(tk.m, ref, tk.kp, tk.kd, 0.5, 1.0, contact=contact, support="feasible")
        plain = feedforward_targets(off.m, ref, off.kp, off.kd, 0.5, 1.0)
        assert np.abs(sup[1] - plain[1]).max() > 0.01  # the support moves the goals
        np.testing.assert_allclose(a.ctrl[0] - b.ctrl[0], sup[1] - plain[1], atol=1e-12)
    finally:
        tk.close()
        off.close()
    with pytest.raises(ValidationError, match="ff_support"):
        MPCConfig.from_dict({"ff_support": "yes"}).validate()


def test_the_run_reports_assist_line():
    """The report's summary of a run's root assist: "none" when every clip's is 0, else the means and maxima."""
    from physaug.correction.report import assist_line

    zero = {"residual_force_bw_mean": 0.0, "residual_force_bw_max": 0.0, "residual_torque_bwh_mean": 0.0,
            "residual_torque_bwh_max": 0.0}
    assert assist_line([zero, {}]) == "none"
    some = {"residual_force_bw_mean": 0.1, "residual_force_bw_max": 0.4, "residual_torque_bwh_mean": 0.02,
            "residual_torque_bwh_max": 0.05}
    assert assist_line([zero, some]) == ("|F| 0.050 body weights mean (max 0.400), |tau| 0.010 body weight x pelvis "
                                         "height mean (max 0.050)")
