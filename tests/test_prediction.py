"""Motion-prediction benchmark: windowing, canonical frame, MPJPE, training, determinism, leakage, report."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

from physaug import rotations as R
from physaug.errors import ValidationError
from physaug.evaluate.prediction.data import (N_OBS, N_PRED, WINDOW, LeakageError, build_windows, canonical_windows,
                                              check_leakage, clip_arrays, downsample, load_augmented, read_augmented,
                                              select_joints, validation_takes, window_starts)
from physaug.types import Motion, make_skeleton

CLASSES = ("walk", "kick")


def _skeleton():
    # root, a zero-offset hip (coincides with root: dropped), two legs via lfemur/rfemur (forward from hips),
    # a spine with an end site
    names = ["root", "hip", "lfemur", "lfoot", "lfoot_end", "rfemur", "rfoot", "spine", "head_end"]
    parents = [-1, 0, 1, 2, 3, 0, 5, 0, 7]
    offsets = [[0, 1, 0], [0, 0, 0], [0.1, 0, 0], [0, -0.5, 0], [0, 0, 0.1], [-0.1, 0, 0], [0, -0.5, 0],
               [0, 0.4, 0], [0, 0.2, 0]]
    orders = ["zyx", "", "zyx", "x", "", "zyx", "x", "zyx", ""]
    return make_skeleton(names, parents, offsets, orders, name="toy")


def _motion(T=201, fps=120.0, label="walk", seed=0, actor="aa"):
    sk = _skeleton()
    rng = np.random.default_rng(seed)
    t = np.arange(T)
    root = np.stack([0.01 * t, 1.0 + 0.02 * np.sin(t / 7), 0.005 * t], 1)
    rot = R.identity((T, sk.n_joints)).copy()
    rot[:, 0] = R.from_axis_angle(np.array([0.0, 1.0, 0.0]), 0.013 * t + 0.3)
    for j in (2, 3, 5, 6, 7):
        rot[:, j] = R.from_rotvec(0.3 * np.sin(t[:, None] / (5 + j) + rng.uniform(0, 6, 3)))
    return Motion(sk, fps, root, rot, label=label, actor=actor, source=f"/x/HDM_{actor}_{label}_001_120.amc")


# ---------------------------------------------------------------------------
# windowing
# ---------------------------------------------------------------------------
def test_select_joints_drops_end_sites_and_coincident_joints():
    assert select_joints(_skeleton()) == ("root", "lfemur", "lfoot", "rfemur", "rfoot", "spine")


def test_downsample_keeps_every_second_frame_from_zero():
    m = _motion(T=201)
    d = downsample(m)
    assert d.fps == 60.0 and d.n_frames == 101
    np.testing.assert_array_equal(d.root_pos, m.root_pos[0::2])
    # a 240 Hz clip keeps every 4th frame; a 100 Hz clip is resampled to frames at k/60 s
    m4 = m.replace(fps=240.0)
    np.testing.assert_array_equal(downsample(m4).root_pos, m.root_pos[0::4])
    m100 = m.replace(fps=100.0)
    r = downsample(m100)
    assert r.n_frames == int(np.floor(2.0 * 60 + 1e-9)) + 1
    np.testing.assert_allclose(r.root_pos[3], m.root_pos[5])  # t = 3/60 s = frame 5 at 100 Hz


def test_window_starts_exact_and_short_clips_skipped():
    np.testing.assert_array_equal(window_starts(101, 5), np.arange(0, 60, 5))  # last start 55: 55 + 42 = 97 <= 101
    np.testing.assert_array_equal(window_starts(42, 5), [0])
    assert len(window_starts(41, 5)) == 0
    np.testing.assert_array_equal(window_starts(62, 10), [0, 10, 20])
    with pytest.raises(ValidationError):
        window_starts(100, 0)
    short = clip_arrays(_motion(T=81), select_joints(_skeleton()))  # 41 frames at 60 Hz
    long = clip_arrays(_motion(T=201, label="kick"), select_joints(_skeleton()))
    ws = build_windows([short, long], 5, CLASSES)
    assert len(ws) == 12 and ws.clips == [long.name]
    assert set(ws.labels.tolist()) == {1}


def test_canonical_windows_match_canonicalize_oracle():
    from physaug.kinematics import canonicalize, motion_fk

    m = _motion(T=201)
    joints = select_joints(m.skeleton)
    ca = clip_arrays(m, joints)
    ws = build_windows([ca], 5, CLASSES)
    got = ws.get(dtype=np.float64)
    assert got.shape == (12, WINDOW, len(joints) * 3)
    d = downsample(m)
    pos, glob = motion_fk(d)
    idx = [m.skeleton.index(n) for n in joints]
    for i, s in enumerate(window_starts(d.n_frames, 5)):
        p = s + N_OBS - 1
        # oracle: canonicalize with the *first* frame as reference, after prepending the pivot frame
        P = np.concatenate([pos[p:p + 1], pos[s:s + WINDOW]])
        Q = np.concatenate([glob[p:p + 1, 0], glob[s:s + WINDOW, 0]])
        ref = canonicalize(m.skeleton, P, Q, per_frame=False)[1:][:, idx]
        np.testing.assert_allclose(got[i].reshape(WINDOW, -1, 3), ref, atol=1e-9)
        # the root sits over the origin at the last observed frame and keeps its height
        w = got[i].reshape(WINDOW, -1, 3)
        np.testing.assert_allclose(w[N_OBS - 1, 0, [0, 2]], 0.0, atol=1e-12)
        np.testing.assert_allclose(w[N_OBS - 1, 0, 1], pos[p, 0, 1])
        # window i holds 60 Hz frames s .. s+41, i.e. 120 Hz frames 2s .. 2s+82
        np.testing.assert_allclose(w[:, 0, 1], m.root_pos[2 * s:2 * s + 2 * WINDOW:2, 1])


def test_validation_takes_every_sixth_per_class():
    from physaug.io.datasets import Clip

    rows = [Clip(f"/d/HDM_bd_{lab}_{i:03d}_120.amc", None, lab, "bd", 300, 120.0, "amc")
            for lab in CLASSES for i in range(1, 14)]
    vt = validation_takes(rows)
    assert vt == {f"HDM_bd_{lab}_{i:03d}_120" for lab in CLASSES for i in (6, 12)}


# ---------------------------------------------------------------------------
# metric
# ---------------------------------------------------------------------------
def test_mpjpe_hand_computation():
    from physaug.evaluate.prediction.train import mpjpe

    target = np.zeros((1, 2, 6))
    pred = np.zeros((1, 2, 6))
    pred[0, 0, 0:3] = [0.003, 0.004, 0.0]  # joint 0: 5 mm
    pred[0, 0, 3:6] = [0.0, 0.0, 0.001]  # joint 1: 1 mm
    pred[0, 1, 3:6] = [0.0, 0.012, 0.0]  # frame 2 joint 1: 12 mm
    np.testing.assert_allclose(mpjpe(pred, target), [[3.0, 6.0]])


# ---------------------------------------------------------------------------
# models and training
# ---------------------------------------------------------------------------
def _toy_windows(n_clips=6, T=161, seed=0):
    joints = select_joints(_skeleton())
    clips = [clip_arrays(_motion(T=T, seed=seed + k, label=CLASSES[k % 2]), joints, name=f"c{k}")
             for k in range(n_clips)]
    return build_windows(clips, 3, CLASSES)


def test_dct_orthonormal_and_models_start_at_zero_velocity():
    import torch

    from physaug.evaluate.prediction.models import dct_matrix, make_model

    D = dct_matrix(42)
    np.testing.assert_allclose(D @ D.T, np.eye(42), atol=1e-12)
    x = torch.randn(3, N_OBS, 18)
    for kind in ("mlp", "zero"):
        y = make_model(kind, 18, blocks=2)(x)
        assert y.shape == (3, N_PRED, 18)
        np.testing.assert_allclose(y.detach().numpy(), x[:, -1:].expand(-1, N_PRED, -1).numpy(), atol=1e-5)
    assert make_model("gru", 18, hidden=16)(x).shape == (3, N_PRED, 18)
    with pytest.raises(ValidationError):
        make_model("transformer", 18)


@pytest.mark.parametrize("kind", ["gru", "mlp"])
def test_training_reduces_validation_error_and_is_deterministic(kind):
    from physaug.evaluate.prediction.train import TrainConfig, evaluate, train_predictor

    tr = _toy_windows(6)
    va = _toy_windows(2, seed=50).get()
    cfg = TrainConfig(steps=60, batch=16, lr=3e-3, eval_every=10, patience=100, gru_hidden=32, mlp_blocks=2, threads=1)
    zero, _ = train_predictor("zero", tr, va, cfg, 0)
    base = evaluate(zero, va).mean()
    m1, log1 = train_predictor(kind, tr, va, cfg, 3)
    m2, log2 = train_predictor(kind, tr, va, cfg, 3)
    e1, e2 = evaluate(m1, va), evaluate(m2, va)
    assert e1.mean() < 0.8 * base, (e1.mean(), base)
    assert log1["history"][-1]["train_loss_mm"] < log1["history"][0]["train_loss_mm"]
    np.testing.assert_array_equal(e1, e2)
    assert [h["val_mm"] for h in log1["history"]] == [h["val_mm"] for h in log2["history"]]
    m3, _ = train_predictor(kind, tr, va, cfg, 4)
    assert not np.array_equal(evaluate(m3, va), e1)


def test_noise_set_uses_one_percent_of_per_dimension_std():
    from physaug.evaluate.prediction import train as T

    tr = _toy_windows(4)
    mu, sd = T.data_stats(tr, 10**6)
    flat = tr.get(dtype=np.float64).reshape(-1, tr.n_joints * 3)
    np.testing.assert_allclose(sd, np.maximum(flat.std(0), 1e-2))
    np.testing.assert_allclose(mu, flat.mean(0))
    w = np.zeros((4000, WINDOW, sd.shape[0]))
    n = T.add_noise(w, 0.01 * sd, np.random.default_rng(0), "inputs")
    assert np.all(n[:, N_OBS:] == 0)
    emp = n[:, :N_OBS].reshape(-1, sd.shape[0]).std(0)
    np.testing.assert_allclose(emp, 0.01 * sd, rtol=0.03)
    n2 = T.add_noise(w, 0.01 * sd, np.random.default_rng(0), "sequence")
    np.testing.assert_allclose(n2.reshape(-1, sd.shape[0]).std(0), 0.01 * sd, rtol=0.03)
    with pytest.raises(ValidationError):
        T.add_noise(w, sd, np.random.default_rng(0), "targets")


# ---------------------------------------------------------------------------
# augmented folders and leakage
# ---------------------------------------------------------------------------
def _write_aug(folder, rows, cols=("path", "label", "source")):
    from physaug.io import save_motion

    folder.mkdir(parents=True, exist_ok=True)
    lines = ["\t".join(cols)]
    for i, r in enumerate(rows):
        m = _motion(T=161, seed=i, label=r["label"], actor=r.get("actor", "zz"))
        if "actor" not in r:
            m = m.replace(actor=None)
        save_motion(m, folder / f"aug_{i}.npz")
        lines.append("\t".join([f"aug_{i}.npz"] + [str(r.get(c, "")) for c in cols[1:]]))
    (folder / "manifest.tsv").write_text("\n".join(lines) + "\n")


def test_leakage_refused_from_manifest_source(tmp_path):
    joints = select_joints(_skeleton())
    _write_aug(tmp_path / "ok", [{"label": "walk", "source": "HDM_bd_walk_001_120.amc"},
                                 {"label": "kick", "source": "/d/HDM_mm_kick_002_120.amc"}])
    clips, info = load_augmented(tmp_path / "ok", joints, CLASSES, "tr")
    assert len(clips) == 2 and info["unknown_provenance"] == 0
    assert clips[0].source == "HDM_bd_walk_001_120"
    # a source take of the held-out actor
    _write_aug(tmp_path / "bad", [{"label": "walk", "source": "HDM_bd_walk_001_120.amc"},
                                  {"label": "walk", "source": "HDM_tr_walk_003_120.amc"}])
    with pytest.raises(LeakageError, match="held-out actor 'tr'"):
        load_augmented(tmp_path / "bad", joints, CLASSES, "tr")
    # a generator that held out another actor saw 'tr'
    _write_aug(tmp_path / "gen", [{"label": "walk", "holdout": "bd"}], cols=("path", "label", "holdout"))
    with pytest.raises(LeakageError, match="held out"):
        check_leakage(read_augmented(tmp_path / "gen", CLASSES), "tr", "gen")
    check_leakage(read_augmented(tmp_path / "gen", CLASSES), "bd", "gen")


def test_leakage_refused_from_file_actor_and_validation_sources_dropped(tmp_path):
    joints = select_joints(_skeleton())
    _write_aug(tmp_path / "a", [{"label": "walk", "actor": "tr"}], cols=("path", "label"))
    with pytest.raises(LeakageError):
        load_augmented(tmp_path / "a", joints, CLASSES, "tr")
    _write_aug(tmp_path / "b", [{"label": "walk", "source": "HDM_bd_walk_001_120"},
                                {"label": "walk", "source": "HDM_bd_walk_006_120"}])
    clips, info = load_augmented(tmp_path / "b", joints, CLASSES, "tr", exclude_sources={"HDM_bd_walk_006_120"})
    assert len(clips) == 1 and info["dropped_validation_sources"] == 1


def test_jsonl_manifest_and_generated_file_names(tmp_path):
    from physaug.io import save_motion

    m = _motion(label="walk", actor="bd")
    for name in ("HDM_bd_walk_001_120_ik000.npz", "HDM_tr_walk_002_120_ik001.npz"):
        save_motion(m, tmp_path / "ik" / name)
    rows = [{"output": "HDM_bd_walk_001_120_ik000.npz", "source": "/d/HDM_bd_walk_001_120.amc"}]
    (tmp_path / "ik" / "manifest.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    items = read_augmented(tmp_path / "ik", CLASSES)
    assert [(i.path.name, i.label, i.sources, i.actors) for i in items] == \
        [("HDM_bd_walk_001_120_ik000.npz", "walk", ["HDM_bd_walk_001_120"], ["bd"])]
    # a pipeline dataset manifest: rows of rejected motions (kept: false, no file) are skipped
    rows = [dict(rows[0], kept=True), {"output": "walk/missing.npz", "label": "walk", "kept": False}]
    (tmp_path / "ik" / "manifest.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert [i.path.name for i in read_augmented(tmp_path / "ik", CLASSES)] == ["HDM_bd_walk_001_120_ik000.npz"]
    rows = [{"output": "HDM_bd_walk_001_120_ik000.npz", "source": "/d/HDM_bd_walk_001_120.amc"}]
    (tmp_path / "ik" / "manifest.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    # without a manifest, every file counts, and its name tells its source actor
    (tmp_path / "ik" / "manifest.jsonl").unlink()
    items = read_augmented(tmp_path / "ik", CLASSES)
    assert [i.actors for i in items] == [["bd"], ["tr"]]
    with pytest.raises(LeakageError):
        check_leakage(items, "tr", "ik")


def test_cvae_sample_names_are_not_source_takes(tmp_path):
    """``HDM_bd_walk_006_120_cvae`` is CVAE sample 6 on bd's skeleton, not made from take 006."""
    from physaug.io import save_motion

    joints = select_joints(_skeleton())
    save_motion(_motion(label="walk", actor="bd"), tmp_path / "cvae" / "HDM_bd_walk_006_120_cvae.npz")
    save_motion(_motion(label="walk", actor="bd"), tmp_path / "cvae" / "HDM_bd_walk_006_120_ik000.npz")
    items = read_augmented(tmp_path / "cvae", CLASSES)
    assert [(i.path.name, i.sources, i.actors) for i in items] == [
        ("HDM_bd_walk_006_120_cvae.npz", [], ["bd"]), ("HDM_bd_walk_006_120_ik000.npz", ["HDM_bd_walk_006_120"], ["bd"])]
    clips, info = load_augmented(tmp_path / "cvae", joints, CLASSES, "tr", exclude_sources={"HDM_bd_walk_006_120"})
    assert len(clips) == 1 and clips[0].name == "HDM_bd_walk_006_120_cvae" and info["dropped_validation_sources"] == 1


def test_folder_without_manifest_labels_from_class_folder(tmp_path):
    from physaug.io import save_motion

    save_motion(_motion(label="kick").replace(label=None, actor=None), tmp_path / "kick" / "x.npz")
    items = read_augmented(tmp_path, CLASSES)
    assert [(i.path.name, i.label) for i in items] == [("x.npz", "kick")]
    with pytest.raises(ValidationError, match="none of its"):
        read_augmented(tmp_path, ("squat",))


def test_folder_without_manifest_given_as_a_relative_path(tmp_path, monkeypatch):
    """A folder named relative to the working directory: each file's path is the file itself (it was joined to
    the folder twice, 'gen/gen/kick/x.npz', and could not be loaded), and the clip loads."""
    from physaug.io import save_motion

    save_motion(_motion(label="kick", actor="bd"), tmp_path / "gen" / "kick" / "x.npz")
    monkeypatch.chdir(tmp_path)
    items = read_augmented("gen", CLASSES)
    assert [str(i.path) for i in items] == [os.path.join("gen", "kick", "x.npz")]
    assert items[0].path.is_file()
    clips, _ = load_augmented("gen", select_joints(_skeleton()), CLASSES, "tr")
    assert len(clips) == 1


def test_parse_sets():
    from physaug.evaluate.prediction.benchmark import parse_sets

    assert parse_sets("real,noise,ik=A,ikcvae=A+B") == {"real": [], "noise": [], "ik": ["A"], "ikcvae": ["A", "B"]}
    for bad in ("ik", "real=A", "real,real", "", "a b=C"):
        with pytest.raises(ValidationError):
            parse_sets(bad)


# ---------------------------------------------------------------------------
# aggregation and report
# ---------------------------------------------------------------------------
def _fake_runs():
    runs = []
    for s, base in (("real", 100.0), ("noise", 95.0), ("ik", 80.0)):
        for seed in (0, 1, 2):
            curve = np.linspace(10, base + seed, N_PRED)
            runs.append({"heldout": "tr", "set": s, "predictor": "gru", "seed": seed, "mpjpe_mm": curve.tolist(),
                         "train": {"seconds": 1.0}})
    runs.append({"heldout": "tr", "set": "real", "predictor": "zero", "seed": 0,
                 "mpjpe_mm": np.linspace(20, 200, N_PRED).tolist(), "train": {"seconds": 0.0}})
    return runs


def test_aggregate_mean_std_and_comparisons(tmp_path):
    from physaug.evaluate.prediction.report import aggregate, load_results, markdown_table, report_section, write_report

    res = aggregate(_fake_runs())
    row = next(r for r in res["rows"] if r["set"] == "ik" and r["predictor"] == "gru")
    assert row["mean"][-1] == pytest.approx(81.0) and row["std"][-1] == pytest.approx(1.0)  # 80, 81, 82 (ddof=1)
    c = next(c for c in res["comparisons"] if c["set"] == "ik" and c["baseline"] == "real")
    assert c["change_pct"] == pytest.approx(100 * (81 - 101) / 101) and c["better_all_seeds"]
    assert not any(c["set"] == "real" and c["baseline"] == "noise" for c in res["comparisons"])
    md = markdown_table(res)
    assert "| residual GRU | real + IK | 3 |" in md and "81.0 ± 1.0" in md and "500 ms" in md
    paths = write_report(res, tmp_path)
    assert {p.name for p in paths.values()} == {"prediction.md", "prediction.csv", "prediction.json", "prediction.png"}
    assert load_results(tmp_path)["n_runs"] == 10
    assert report_section(tmp_path)["plot"].stat().st_size > 1000
    lines = (tmp_path / "prediction.csv").read_text().splitlines()
    assert lines[0].startswith("fold,set,predictor,frame,ms") and len(lines) == 1 + 4 * N_PRED
    json.loads((tmp_path / "prediction.json").read_text())


def test_aim_line_for_physics_set():
    from physaug.evaluate.prediction.report import aggregate, verdict_lines

    runs = [dict(r, set="physics") for r in _fake_runs() if r["set"] == "ik"]  # 81 vs real 101, noise 96
    runs += [r for r in _fake_runs() if r["set"] in ("real", "noise")]
    lines = verdict_lines(aggregate(runs))
    assert any(ln.startswith("- aim (residual GRU)") and ln.endswith(": MET") for ln in lines)
    runs = [dict(r, mpjpe_mm=(np.asarray(r["mpjpe_mm"]) * 1.2).tolist()) if r["set"] == "physics" else r
            for r in runs]  # 97.2 vs 101: only -3.8%
    assert any(ln.endswith("NOT MET") for ln in verdict_lines(aggregate(runs)))


def test_aggregate_over_folds_averages_each_seed_first():
    from physaug.evaluate.prediction.report import aggregate

    runs = []
    for f, off in (("bd", 0.0), ("tr", 10.0)):
        for seed in (0, 1):
            runs.append({"heldout": f, "set": "real", "predictor": "mlp", "seed": seed,
                         "mpjpe_mm": (np.ones(N_PRED) * (50 + off + seed)).tolist(), "train": {"seconds": 0}})
    res = aggregate(runs)
    row = next(r for r in res["rows"] if r["fold"] == "all")
    assert row["mean"][0] == pytest.approx(55.5) and row["std"][0] == pytest.approx(np.std([55, 56], ddof=1))


# ---------------------------------------------------------------------------
# the real data (shared) and the CLI
# ---------------------------------------------------------------------------
@pytest.mark.shared
def test_hdm05_fold_tr(shared_data):
    from physaug.evaluate.prediction.benchmark import BenchmarkConfig, load_fold

    cfg = BenchmarkConfig(data=str(shared_data / "hdm05" / "cut"), out="unused", sets={"real": []})
    fd = load_fold(cfg, "tr")
    assert len(fd.joints) == 28 and "lhipjoint" not in fd.joints and "ltoes_end" not in fd.joints
    assert fd.n_clips["test"] == 28 and fd.n_clips["train"] + fd.n_clips["val"] == 109
    assert fd.test.shape[1:] == (WINDOW, 28 * 3) and len(fd.test) > 200
    assert not any("_tr_" in n for n in fd.train_real.clips)


@pytest.mark.slow
@pytest.mark.shared
def test_cli_quick_and_resume(shared_data, tmp_path):
    from physaug.cli import main

    argv = ["benchmark-prediction", "--data", str(shared_data / "hdm05" / "cut"), "--out", str(tmp_path), "--quick",
            "--quiet", "--predictors", "mlp", "--steps", "5"]
    assert main(argv) == 0
    runs = sorted((tmp_path / "runs" / "tr").rglob("*_s*.json"))
    assert [p.relative_to(tmp_path / "runs" / "tr").as_posix() for p in runs] == \
        ["noise/mlp_s0.json", "real/mlp_s0.json", "real/zero_s0.json"]
    mt = [p.stat().st_mtime_ns for p in runs]
    assert main(argv) == 0  # resumed: nothing retrained
    assert [p.stat().st_mtime_ns for p in runs] == mt
    assert (tmp_path / "prediction.png").is_file() and (tmp_path / "config.json").is_file()


def test_run_benchmark_end_to_end_on_toy_data(tmp_path):
    """Toy HDM05-named npz clips of two actors; an augmented-only set list (no 'real') still gets
    the zero-velocity reference; a rerun is served from the cache."""
    from physaug.evaluate.prediction.benchmark import BenchmarkConfig, run_benchmark
    from physaug.evaluate.prediction.train import TrainConfig
    from physaug.io import save_motion

    data = tmp_path / "data"
    k = 0
    for actor in ("bd", "mm", "tr"):
        for lab in CLASSES:
            for i in range(1, 4 if actor != "tr" else 2):
                k += 1
                save_motion(_motion(T=161, seed=k, label=lab, actor=actor),
                            data / f"HDM_{actor}_{lab}_{k:03d}_120.npz")
    _write_aug(tmp_path / "aug", [{"label": "walk", "source": "HDM_bd_walk_001_120"},
                                  {"label": "kick", "source": "HDM_mm_kick_010_120"}])
    cfg = BenchmarkConfig(data=str(data), out=str(tmp_path / "out"), classes=list(CLASSES),
                          sets={"aug": [str(tmp_path / "aug")]}, predictors=["mlp"], seeds=[0],
                          train=TrainConfig(steps=3, batch=4, eval_every=1, mlp_blocks=1), val_every=3)
    res = run_benchmark(cfg, progress=False)
    assert {(r["set"], r["predictor"]) for r in res["rows"]} == {("aug", "mlp"), ("real", "zero")}
    fold = res["fold_details"]["tr"]
    assert fold["clips"]["test"] == 2 and fold["sets"]["aug"]["folders"][0]["motions"] == 2
    before = (tmp_path / "out" / "runs" / "tr" / "aug" / "mlp_s0.json").read_text()
    res2 = run_benchmark(cfg, progress=False)
    assert (tmp_path / "out" / "runs" / "tr" / "aug" / "mlp_s0.json").read_text() == before
    assert res2["rows"] == res["rows"]
