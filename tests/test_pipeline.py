"""`physaug augment` end to end on a tiny config: determinism, and kill -9 then resume."""
from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from physaug.pipeline import load_config, run

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow

OVERRIDES = {
    "data.folder": str(ROOT / "data/sample/hdm05"), "data.classes": "kickLFront1Reps",
    "data.max_sources_per_class": 1, "ik.n_per_source": 2, "cvae.preset": "tiny", "cvae.n_per_class": 1,
    # mechanics, not quality: keep whatever the corrector returns so the export path is exercised
    "filter.require_success": "false", "filter.min_reward": 0.0, "filter.recogniser": "false",
    "report.examples": 1,
}
TIMING = ("wall_s", "wall_total_s", "realtime_factor", "curves")  # measured times, not results
# manifest keys hash the inputs' bytes, and a model.pt trained here records its training time
KEYS = ("key",)
MPC = {"samples": 8, "horizon": 4, "knots": 2, "nthread": 1}


def _cfg(out: Path):
    cfg = load_config(ROOT / "configs/demo.toml", dict(OVERRIDES, out=str(out)))
    cfg.correct.options = dict(MPC)
    return cfg


def _args(out: Path) -> list[str]:
    a = [sys.executable, "-m", "physaug", "augment", "--config", str(ROOT / "configs/demo.toml"), "--out", str(out),
         "--no-progress"]
    for k, v in OVERRIDES.items():
        a += ["--set", f"{k}={v}"]
    return a


def _digest(out: Path) -> dict[str, str]:
    """Hashes of every motion file of the run, and the stable fields of every manifest row."""
    d = {}
    for p in sorted(out.rglob("*")):
        if p.suffix in (".amc", ".asf", ".bvh", ".npz") and "model" not in p.parts:
            d[str(p.relative_to(out))] = hashlib.sha256(p.read_bytes()).hexdigest()
    for m in sorted(out.rglob("manifest.jsonl")):
        rows = [json.loads(l) for l in m.read_text().splitlines() if l.strip()]
        keys = [r.get("output") or r.get("source") for r in rows]
        assert len(keys) == len(set(keys)), f"duplicate rows in {m}"
        stable = [{k: v for k, v in r.items() if k not in TIMING + KEYS} for r in rows]
        text = json.dumps(sorted(stable, key=str), sort_keys=True, default=str).replace(str(out), "<OUT>")
        d[str(m.relative_to(out))] = text
    return d


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref")
    cfg = _cfg(out)
    ctx = run(cfg, progress=False)
    return out, ctx


def _with_mpc_options(out: Path) -> list[str]:
    return _args(out) + [f"--set=correct.options={json.dumps(MPC)}"]


def test_pipeline_outputs(reference):
    out, ctx = reference
    assert ctx.stats["ik"]["written"] == 2 and ctx.stats["cvae"]["written"] == 1
    assert ctx.stats["corrected"]["total"] == 3
    kept = [json.loads(l) for l in (out / "dataset/manifest.jsonl").read_text().splitlines()]
    assert len(kept) == 3 and all(r["kept"] for r in kept)
    for r in kept:
        assert (out / "dataset" / r["output"]).is_file()
        assert r["method"] in ("ik", "cvae") and r["label"] == "kickLFront1Reps"
    html = (out / "report/index.html").read_text()
    assert "Motions per stage" in html and "kickLFront1Reps" in html
    # the sampling corrector applies no root assist: 0 in every row and in the report's table
    assert all(r[k] == 0.0 for r in kept for k in ("residual_force_bw_mean", "residual_force_bw_max",
                                                   "residual_torque_bwh_mean", "residual_torque_bwh_max"))
    assert "assist |F|/mg mean (max)" in html and "<td>0.000 (0.000)</td><td>0.000 (0.000)</td>" in html
    run_json = json.loads((out / "run.json").read_text())
    assert run_json["config"]["seed"] == 0 and run_json["versions"]["mujoco"]
    assert not list(out.rglob("*.tmp*"))


def test_cvae_motions_are_sampled_near_their_source_takes(reference):
    """The default CVAE sampling is near the class's source takes: each row names its take, one of the sources
    (``sources.tsv``), and the motion is decoded from that take's posterior (oracle: generate_near on it)."""
    import numpy as np

    from physaug.augment.cvae.sample import generate_near, load_model
    from physaug.io import load_motion

    out, ctx = reference
    rows = [json.loads(l) for l in (out / "cvae/manifest.jsonl").read_text().splitlines() if l.strip()]
    sources = {Path(c.path).stem: c for c in ctx.sources}
    assert rows and all(r["sampling"] == "near" and r["source_take"] in sources for r in rows)
    r = rows[0]
    take = sources[r["source_take"]]
    asf = Path(take.path).with_suffix(".asf")
    bundle = load_model(ctx.stats["cvae"]["model"])
    want = generate_near(bundle, [load_motion(take.path, skeleton=asf if asf.exists() else None)], [take.label],
                         1, r["seed"], fps=120.0)[0]
    got = load_motion(out / "cvae" / r["output"])
    np.testing.assert_allclose(got.root_pos, want.root_pos, atol=1e-4)


def test_debiased_motions_are_the_corrected_ones_offset_by_their_takes_bias(reference):
    """correct.debias "linear" (the default): the source takes are corrected too, each corrected motion is offset by
    its take's bias (oracle: debias_linear on the files), and the dataset exports the debiased motions."""
    import numpy as np

    from physaug.augment.debias import Bias, debias_linear
    from physaug.io import load_motion
    from physaug.io.manifest import read_manifest

    out, ctx = reference
    assert ctx.stats["debias"]["method"] == "linear" and ctx.stats["debias"]["takes"] == len(ctx.sources)
    takes = {Path(str(r["source"])).stem: r for r in read_manifest(out / "corrected/sources/manifest.jsonl")}
    rows = read_manifest(out / "debiased/ik/manifest.jsonl") + read_manifest(out / "debiased/cvae/manifest.jsonl")
    assert len(rows) == ctx.stats["corrected"]["total"] and all(r["status"] == "ok" for r in rows)
    for r in rows:
        t = takes[r["source_take"]]
        bias = Bias(load_motion(t["source"]), load_motion(out / "corrected/sources" / t["output"]), r["source_take"])
        want = debias_linear(load_motion(r["corrected"]), bias)
        got = load_motion(Path(r["corrected"]).parents[1].parent / "debiased" / Path(r["corrected"]).parent.name
                          / r["output"])
        np.testing.assert_allclose(got.root_pos, want.root_pos, atol=1e-4)
        assert np.abs(got.root_pos - load_motion(r["corrected"]).root_pos).max() > 1e-3  # it did move
    kept = [json.loads(l) for l in (out / "dataset/manifest.jsonl").read_text().splitlines()]
    for k in [k for k in kept if k["kept"]]:
        assert k["file"].startswith(f"debiased/{k['method']}/")
        assert k["output"] == f"{k['label']}/{Path(k['file']).name}"  # dataset/<class>/<name>, one class folder
        assert (out / "dataset" / k["output"]).read_bytes() == (out / k["file"]).read_bytes()


def test_same_seed_same_dataset(reference, tmp_path):
    out, _ = reference
    run(_cfg(tmp_path / "again"), progress=False)
    assert _digest(tmp_path / "again") == _digest(out)


def test_kill_and_resume(reference, tmp_path):
    out, _ = reference
    b = tmp_path / "killed"
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    proc = subprocess.Popen(_with_mpc_options(b), env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    marker = b / "corrected" / "ik" / "manifest.jsonl"
    t0 = time.time()
    while time.time() - t0 < 300 and proc.poll() is None:
        if marker.exists() and marker.stat().st_size > 0:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the run finished before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (b / "dataset" / "manifest.jsonl").exists()
    r = subprocess.run(_with_mpc_options(b), env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    assert _digest(b) == _digest(out)
    assert not list(b.rglob("*.tmp*"))


def test_changed_filters_rebuild_the_dataset(tmp_path):
    c = tmp_path / "run"
    first = run(_cfg(c), progress=False)
    assert first.stats["dataset"]["kept"] == 3
    cfg = _cfg(c)
    cfg.filter.min_reward = 2.0  # nothing can pass
    ctx = run(cfg, progress=False)
    assert ctx.stats["dataset"]["kept"] == 0 and ctx.stats["dataset"]["rejected"] == 3
    assert not list((c / "dataset").rglob("*.amc"))
