"""The Python API (physaug.load, ...): the README's quickstart runs as written, each function gives what the module
behind it gives, the lazy top-level names and their stub agree; ``render-sim`` draws the simulated humanoid from
a correction's states; the gymnasium env passes gymnasium's own checker."""
from __future__ import annotations

import ast
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import physaug
from physaug.errors import FormatError, ValidationError

ROOT = Path(__file__).resolve().parents[1]
KICK = ROOT / "data/sample/hdm05/HDM_bd_kickLFront1Reps_001_120.amc"
QUICK = {"samples": 8, "horizon": 4, "knots": 2, "retries": 0}


def test_the_readme_quickstart_runs_as_written(tmp_path):
    code = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(encoding="utf-8"), re.S)[0]
    (tmp_path / "data").symlink_to(ROOT / "data")  # its relative paths, from a stand-in for the repository root
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[0] == "kickLFront1Reps 161 frames at 120.0 Hz"
    out = physaug.load(tmp_path / "out/quickstart/kick_ik_corrected.bvh")
    assert out.n_frames == 161 and abs(out.fps - 120.0) < 1e-6
    assert (tmp_path / "out/quickstart/kicks.png").stat().st_size > 10_000


def test_top_level_names_are_the_api_and_the_stub_types_them():
    import physaug.api as api

    assert set(physaug._API) == set(api.__all__)
    for name in api.__all__:
        assert getattr(physaug, name) is getattr(api, name)
    stub = ast.parse((ROOT / "src/physaug/__init__.pyi").read_text(encoding="utf-8"))
    typed = {a.asname for n in stub.body if isinstance(n, ast.ImportFrom) for a in n.names}
    assert typed == set(api.__all__) | {"Motion", "Skeleton", "FormatError", "PhysaugError", "ValidationError"}
    with pytest.raises(AttributeError, match="no attribute 'nosuch'"):
        physaug.nosuch  # noqa: B018


def test_load_save_and_augment_ik_are_their_modules(tmp_path):
    from physaug.augment.ik import augment, load_spec
    from physaug.io import load_motion

    m = physaug.load(KICK)
    ref = load_motion(KICK)
    assert np.array_equal(m.rotations, ref.rotations) and m.label == "kickLFront1Reps"
    written = physaug.save(m, tmp_path / "k.bvh")
    back = physaug.load(written[0])
    assert np.allclose(back.root_pos, m.root_pos, atol=1e-5)
    new = physaug.augment_ik(m, "hdm05_kickLFront1Reps", n=2, seed=3)
    direct = augment(m, load_spec(ROOT / "configs/ik/hdm05_kickLFront1Reps.toml"), n=2, seed=3)
    assert len(new) == 2 and all(np.array_equal(a.rotations, b.motion.rotations) for a, b in zip(new, direct))
    with pytest.raises(ValidationError, match="shipped: .*hdm05_kickLFront1Reps"):
        physaug.augment_ik(m, "no_such_spec")
    assert physaug.sample_path("hdm05/HDM_bd_kickLFront1Reps_001_120.amc") == KICK
    sheet = physaug.show(m, n_frames=2)
    assert sheet.ndim == 3 and sheet.shape[2] == 3 and sheet.dtype == np.uint8


@pytest.fixture(scope="module")
def corrected(tmp_path_factory):
    """A corrected clip written as `physaug correct` lays it out: DIR/NAME.amc and DIR/sim/NAME.npz."""
    from physaug.humanoid import build_humanoid
    from physaug.correction.runner import correct_motion
    from physaug.physics.mpc import MPCConfig
    from physaug.viz.sim import sim_record_of

    d = tmp_path_factory.mktemp("corrected")
    m = physaug.load(KICK)
    c = correct_motion(m, config=MPCConfig.from_dict(QUICK), seed=0)
    api = physaug.correct(m, seed=0, **QUICK)
    assert np.array_equal(api.track.qpos, c.track.qpos)  # the API is the runner
    physaug.save(c.motion, d / "sub" / KICK.name)
    rec = sim_record_of(c, build_humanoid(m.skeleton).xml, m.fps, source=str(KICK))
    rec.save(d / "sim" / "sub" / (KICK.stem + ".npz"))
    return d, c, rec


def test_the_sim_record_holds_the_simulation_at_the_source_rate(corrected):
    from physaug.viz.sim import load_sim_record, sim_record_path

    d, c, rec = corrected
    p = sim_record_path(d / "sub" / KICK.name)
    assert p == d / "sim" / "sub" / (KICK.stem + ".npz")
    back = load_sim_record(p)
    assert back.qpos.shape[1] == 67 and back.fps == 120.0 and back.source == str(KICK)
    # every 4th frame at 120 Hz is a 30-Hz control frame, exactly
    n = len(c.track.qpos)
    assert np.allclose(back.qpos[::4][:n], c.track.qpos[:len(back.qpos[::4])], atol=1e-12)
    assert np.allclose(back.offset, c.reference.offset) and back.scale == pytest.approx(c.reference.scale)
    # the input mapped by scale and offset lands on the reference the humanoid tracked (its pelvis): exactly in
    # the horizontal; in height within the per-frame stance placement the contact reference adds to the mean offset
    from physaug.viz.sim import input_segments

    segs = input_segments(back, physaug.load(KICK))
    root = segs[::4, 0, 0][: c.reference.n_frames]  # the first bone starts at the root
    err = np.abs(root - c.reference.qpos[:len(root), :3])
    assert np.max(err[:, :2]) < 1e-9 and np.max(err[:, 2]) < 0.1
    np.savez(d / "bad.npz", qpos=np.zeros((3, 5)))
    with pytest.raises(FormatError, match=r"bad.npz.*no fps, model_xml"):
        load_sim_record(d / "bad.npz")


def test_render_sim_draws_the_humanoid_where_it_stands(corrected, tmp_path):
    """Frames of the video show the humanoid: they differ from the floor alone, and the humanoid's pixels move
    when it does (a kick)."""
    import imageio.v3 as iio

    from physaug.cli import main
    from physaug.humanoid.render import SimRenderer

    d, c, rec = corrected
    assert main(["render-sim", str(d / "sub" / KICK.name), "--out", str(tmp_path / "k.gif"), "--fps", "10",
                 "--size", "160x120", "--beside-input", "--quiet"]) == 0
    frames = iio.imread(tmp_path / "k.gif", index=None)
    assert frames.shape[1:3] == (120, 160) and len(frames) == int((rec.n_frames - 1) / rec.fps * 10) + 1
    assert main(["render-sim", str(d / "sim" / "sub" / (KICK.stem + ".npz")), "--out", str(tmp_path / "k.mp4"),
                 "--fps", "10", "--size", "160x120", "--quiet"]) == 0
    assert (tmp_path / "k.mp4").stat().st_size > 1000
    with SimRenderer(rec.model_xml, 160, 120) as r:
        far = rec.qpos[0].copy()
        far[:3] += (50.0, 0.0, 0.0)  # the humanoid out of view, the camera where it stood
        empty = r.frame(far, lookat=(rec.qpos[0, 0], rec.qpos[0, 1], 0.9)).astype(int)
        first = r.frame(rec.qpos[0]).astype(int)
        mid = r.frame(rec.qpos[rec.n_frames // 2]).astype(int)
    body = np.abs(first - empty).sum(-1) > 30
    assert 0.02 < body.mean() < 0.5  # a figure, not an empty floor nor a screen filled
    assert (np.abs(mid - first).sum(-1) > 30).mean() > 0.01
    with pytest.raises(FormatError, match="no simulation record"):
        physaug.render_sim(KICK, tmp_path / "x.gif")


def test_the_report_embeds_the_simulated_humanoid_of_a_clip_with_a_record(corrected, tmp_path):
    import shutil

    import imageio.v3 as iio

    from physaug.viz.sim import report_figures

    d, _, rec = corrected
    run = tmp_path / "run"
    (run / "corrected" / "ik" / "sim").mkdir(parents=True)
    rows = [{"method": "ik", "output": "kickLFront1Reps/none.amc", "label": "kickLFront1Reps"},
            {"method": "ik", "output": "kickLFront1Reps/" + KICK.name, "label": "kickLFront1Reps"}]
    assert report_figures(run, rows, tmp_path / "report") == []  # no corrected clip there yet
    for suf in (".amc", ".asf"):
        shutil.copy(d / "sub" / (KICK.stem + suf), run / "corrected" / "ik" / (KICK.stem + suf))
    assert report_figures(run, rows, tmp_path / "report") == []  # a clip without its simulation
    rec.save(run / "corrected" / "ik" / "sim" / (KICK.stem + ".npz"))
    figs = report_figures(run, rows, tmp_path / "report", size=(96, 72), fps=5)
    assert figs == [("simulated.gif", f"kickLFront1Reps: {KICK.name} as simulated (MuJoCo), beside its input "
                                      "(green)")]
    assert iio.imread(tmp_path / "report" / "simulated.gif", index=None).shape[1:3] == (72, 96)


def test_the_env_is_registered_and_passes_the_gymnasium_checker():
    import gymnasium
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make("physaug/Imitation-v0", motion=str(KICK), render_mode="rgb_array")
    assert env.spec.id == "physaug/Imitation-v0" and env.metadata["render_fps"] == 30
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # advice about unbounded boxes and unnormalised actions
        check_env(env.unwrapped)
    obs, _ = env.reset(seed=0)
    img = env.render()
    assert img.shape == (360, 480, 3) and img.dtype == np.uint8 and img.std() > 5
    obs2, _ = env.reset(seed=0)
    assert np.array_equal(obs, obs2)
    env.close()
    with pytest.raises(ValidationError, match="render_mode 'human'"):
        physaug.make_env(KICK, render_mode="human")
    r = subprocess.run([sys.executable, "-c", "import gymnasium as g; e = g.make('physaug:physaug/Imitation-v0', "
                        f"motion={str(KICK)!r}); print(e.observation_space.shape)"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and r.stdout.strip() == "(237,)", r.stderr
