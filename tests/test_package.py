"""The package as a user gets it: a wheel installed into a fresh environment runs from any folder, a missing
extra is one line naming the ``pip install`` that brings it, shipped configs are found by name, and
``import physaug`` stays light."""
from __future__ import annotations

import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

import physaug
from physaug.errors import ValidationError
from physaug.resources import config_dir, data_dir, find_config, shipped_configs

ROOT = Path(__file__).resolve().parents[1]
KICK = "HDM_bd_kickLFront1Reps_001_120.amc"


def _run(args: list[str], cwd: Path | None = None, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=600, **kw)


def test_shipped_configs_are_found_by_name():
    assert config_dir() == ROOT / "configs" and data_dir() == ROOT / "data"
    assert find_config("demo") == ROOT / "configs" / "demo.toml"
    assert find_config("hdm05_kickLFront1Reps", "ik") == ROOT / "configs" / "ik" / "hdm05_kickLFront1Reps.toml"
    assert set(shipped_configs("cvae")) >= {"tiny", "fast", "paper"}
    given = ROOT / "configs" / "hdm05.toml"
    assert find_config(str(given)) == given  # a path is taken as it is
    with pytest.raises(ValidationError, match=r"'nosuch'.*shipped: demo, hdm05"):
        find_config("nosuch")
    assert find_config("gone/demo.toml") == Path("gone/demo.toml")  # a path: its reader says it is not found


def test_the_demo_uses_the_shipped_models():
    pytest.importorskip("torch")
    from physaug.augment.cvae.sample import load_model
    from physaug.evaluate.recognition import Recogniser
    from physaug.pipeline import load_config
    from physaug.resources import models_dir

    cfg = load_config("demo")
    assert cfg.path(cfg.cvae.model) == models_dir() / "demo_cvae.pt"
    assert cfg.path(cfg.filter.recogniser_model) == models_dir() / "demo_recogniser.pt"
    assert set(load_model(cfg.path(cfg.cvae.model)).classes) == set(cfg.data.classes)
    assert set(Recogniser.load(cfg.path(cfg.filter.recogniser_model)).classes) == set(cfg.data.classes)


def test_a_missing_extra_is_one_line_naming_its_install():
    # torch made unimportable the way a missing package is: `import torch` raises ModuleNotFoundError
    code = ("import sys; sys.modules['torch'] = None\n"
            "from physaug.cli import main\nsys.exit(main(sys.argv[1:]))")
    r = _run([sys.executable, "-c", code, "augment-cvae", "--model", "x.pt", "--class", "kick", "--out", "never"], cwd=ROOT)
    assert r.returncode == 1, r.stderr
    lines = r.stderr.strip().splitlines()
    assert lines == ["physaug augment-cvae: error: this needs torch, which is not installed: "
                     "pip install 'physaug[learn]'"], r.stderr


def test_augment_says_it_needs_the_learn_extra_before_writing_anything(tmp_path):
    code = ("import sys; sys.modules['torch'] = None\n"
            "from physaug.cli import main\nsys.exit(main(sys.argv[1:]))")
    r = _run([sys.executable, "-c", code, "augment", "--config", "demo", "--out", str(tmp_path / "aug")], cwd=ROOT)
    assert r.returncode == 1 and r.stderr.strip().splitlines() == [
        "physaug augment: error: this needs torch, which is not installed: pip install 'physaug[learn]'"], r.stderr
    assert not (tmp_path / "aug").exists()


def test_train_policy_says_it_needs_the_learn_extra_before_writing_anything(tmp_path):
    """stable-baselines3 (train-policy's PPO) is in the learn extra: without it, one line, nothing written."""
    pytest.importorskip("torch")
    code = ("import sys; sys.modules['stable_baselines3'] = None\n"
            "from physaug.cli import main\nsys.exit(main(sys.argv[1:]))")
    r = _run([sys.executable, "-c", code, "train-policy", "--source", "clips", f"data/sample/hdm05/{KICK}",
              "--out", str(tmp_path / "run")], cwd=ROOT)
    assert r.returncode == 1 and r.stderr.strip().splitlines() == [
        "physaug train-policy: error: this needs stable_baselines3, which is not installed: "
        "pip install 'physaug[learn]'"], r.stderr
    assert not (tmp_path / "run").exists()


def test_a_command_whose_module_fails_to_import_keeps_its_name():
    code = ("import sys; sys.modules['physaug.commands.scan'] = None\n"
            "from physaug.cli import main\nsys.exit(main(sys.argv[1:]))")
    r = _run([sys.executable, "-c", code, "scan", "data/sample"], cwd=ROOT)
    assert r.returncode == 1 and "invalid choice" not in r.stderr, r.stderr
    assert r.stderr.strip().splitlines() == [
        "physaug scan: error: the command could not be loaded (ModuleNotFoundError: import of "
        "physaug.commands.scan halted; None in sys.modules)"], r.stderr
    r = _run([sys.executable, "-c", code, "--help"], cwd=ROOT)
    assert r.returncode == 0 and "scan" in r.stdout and "unavailable" in r.stdout


def test_import_physaug_stays_light():
    code = ("import sys, physaug\n"
            "heavy = sorted(m for m in ('torch', 'mujoco', 'matplotlib', 'scipy', 'numba', 'physaug.api') "
            "if m in sys.modules)\nprint(heavy)")
    r = _run([sys.executable, "-c", code], cwd=ROOT)
    assert r.returncode == 0 and r.stdout.strip() == "[]", r.stdout + r.stderr


@pytest.mark.slow
def test_a_wheel_installed_elsewhere_runs_correct_and_a_shipped_config(tmp_path):
    """Build the wheel, install it (no dependencies, no index) into a fresh venv that sees this interpreter's
    packages, and run from a folder outside the repository: `correct` on a shipped sample clip, and `augment`
    with the shipped `demo` config (its sample clips, IK specs and CVAE model come from the package)."""
    wh = tmp_path / "wheel"
    r = _run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "--no-build-isolation", "-q",
              "-w", str(wh)])
    assert r.returncode == 0, r.stderr
    wheel = next(wh.glob("physaug-*.whl"))
    assert wheel.name.startswith(f"physaug-{physaug.__version__}-")  # the one version, read by pyproject.toml
    venv = tmp_path / "venv"
    r = _run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)])
    assert r.returncode == 0, r.stderr
    py = venv / "bin" / "python"
    env = {"PATH": f"{venv / 'bin'}:/usr/bin:/bin", "HOME": str(tmp_path), "MUJOCO_GL": "egl"}  # no PYTHONPATH
    r = _run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)], env=env)
    assert r.returncode == 0, r.stderr
    # then this interpreter's packages (numpy, mujoco, ...) on the new environment's path, after physaug's own
    site = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                     env=env).stdout.strip())
    (site / "zz_deps_of_the_test.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    work = tmp_path / "elsewhere"
    work.mkdir()
    r = _run([str(py), "-c", "import physaug, physaug.resources as r; print(physaug.__file__); "
                             "print(r.config_dir()); print(r.data_dir())"], cwd=work, env=env)
    assert r.returncode == 0, r.stderr
    installed = Path(r.stdout.split()[0]).parent
    assert installed.is_relative_to(venv), r.stdout
    assert r.stdout.split()[1:] == [str(installed / "configs"), str(installed / "data")]
    clip = installed / "data" / "sample" / "hdm05" / KICK
    exe = str(venv / "bin" / "physaug")
    r = _run([exe, "correct", str(clip), "--out", "corrected", "--samples", "8", "--retries", "0", "--quiet"],
             cwd=work, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert (work / "corrected" / KICK).is_file() and "1 of 1 succeeded" in r.stdout
    r = _run([exe, "augment", "--config", "demo", "--out", "aug", "--stop-after", "cvae", "--quiet",
              "--set", "data.classes=kickLFront1Reps", "--set", "data.max_sources_per_class=1",
              "--set", "ik.n_per_source=1", "--set", "cvae.n_per_class=1"],
             cwd=work, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert len(list((work / "aug" / "ik").rglob("*.amc"))) == 1
    assert len(list((work / "aug" / "cvae").rglob("*.amc"))) == 1
    assert not (work / "aug" / "cvae" / "model").exists()  # the shipped model, from the package: nothing trained
    assert "preset" in (work / "aug" / "run.json").read_text()
