"""Recogniser-based evaluation: FID against its closed form, diversity/multimodality on hand-made
features, and a small recogniser run (shapes, probabilities, save/load, determinism)."""
from __future__ import annotations

import numpy as np
import pytest

from physaug.evaluate.recognition import (accuracy, confusion, diversity, fid, fid_sampling_se, frechet_distance,
                                          multimodality, read_manifest)


def test_frechet_distance_closed_form_for_diagonal_gaussians():
    rng = np.random.default_rng(0)
    mu1, mu2 = rng.normal(size=6), rng.normal(size=6)
    s1, s2 = rng.uniform(0.1, 3, 6), rng.uniform(0.1, 3, 6)
    want = np.sum((mu1 - mu2) ** 2) + np.sum((np.sqrt(s1) - np.sqrt(s2)) ** 2)
    assert frechet_distance(mu1, np.diag(s1), mu2, np.diag(s2)) == pytest.approx(want, rel=1e-9)


def test_frechet_distance_rotation_invariant_and_zero_on_itself():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(5, 5))
    S1 = A @ A.T + 0.1 * np.eye(5)
    B = rng.normal(size=(5, 5))
    S2 = B @ B.T + 0.1 * np.eye(5)
    mu1, mu2 = rng.normal(size=5), rng.normal(size=5)
    assert frechet_distance(mu1, S1, mu1, S1) == pytest.approx(0.0, abs=1e-8)
    Q, _ = np.linalg.qr(rng.normal(size=(5, 5)))
    d = frechet_distance(mu1, S1, mu2, S2)
    assert frechet_distance(Q @ mu1, Q @ S1 @ Q.T, Q @ mu2, Q @ S2 @ Q.T) == pytest.approx(d, rel=1e-7)
    # sample version converges to the population value
    x = rng.multivariate_normal(mu1, S1, 20000)
    y = rng.multivariate_normal(mu2, S2, 20000)
    assert fid(x, y) == pytest.approx(d, rel=0.05)
    assert fid(x[:10000], x[10000:]) < 0.05 * d


def test_fid_sampling_se_matches_the_spread_of_fresh_draws():
    """The oracle: the standard deviation of the FID over 200 fresh draws of the generated set from a known
    Gaussian (the reference set held fixed). The bootstrap estimate from a single draw must be within 25 % of it
    (mean over 8 single draws), and the per-class resampling must keep the class mix."""
    rng = np.random.default_rng(3)
    d, n = 8, 300
    A = rng.normal(size=(d, d))
    S = A @ A.T / d + 0.1 * np.eye(d)
    ref = rng.multivariate_normal(np.zeros(d), S, 109)

    def draw():
        return rng.multivariate_normal(0.3 * np.ones(d), 1.5 * S, n)

    true_sd = np.std([fid(draw(), ref) for _ in range(200)], ddof=1)
    est = np.mean([fid_sampling_se(draw(), ref, n_boot=100, seed=k) for k in range(8)])
    assert est == pytest.approx(true_sd, rel=0.25)
    # two classes far apart: resampling the pooled set changes the class mix and with it the mean, resampling
    # within each class does not, so its spread is the smaller
    x = np.concatenate([rng.normal(0, 1, (100, 2)), rng.normal(20, 1, (100, 2))])
    labels = ["a"] * 100 + ["b"] * 100
    r = np.concatenate([rng.normal(0, 1, (50, 2)), rng.normal(20, 1, (50, 2))])
    assert fid_sampling_se(x, r, labels, seed=0) < 0.5 * fid_sampling_se(x, r, seed=0)
    assert fid_sampling_se(x, r, labels, seed=1) == fid_sampling_se(x, r, labels, seed=1)  # same seed, same output
    with pytest.raises(Exception, match="labels"):
        fid_sampling_se(x, r, labels[:-1])


def test_diversity_and_multimodality_by_hand():
    # two classes; all motions of a class share one feature vector
    f = np.array([[0.0, 0.0]] * 10 + [[3.0, 4.0]] * 10)
    labels = ["a"] * 10 + ["b"] * 10
    assert multimodality(f, labels, 20) == 0.0
    # pairs drawn at random: half of them cross classes (distance 5)
    assert diversity(f, 2000, seed=0) == pytest.approx(2.5, abs=0.25)
    assert diversity(np.ones((7, 3)), 50) == 0.0
    # inside a class: two points at distance 2 -> pairs differ half the time
    g = np.array([[0.0], [2.0]] * 10)
    assert multimodality(g, ["c"] * 20, 4000, seed=1) == pytest.approx(1.0, abs=0.1)


def test_accuracy_and_confusion():
    probs = np.array([[0.9, 0.1], [0.2, 0.8], [0.6, 0.4]])
    assert accuracy(probs, ["x", "y", "y"], ["x", "y"]) == pytest.approx(2 / 3)
    assert confusion(probs, ["x", "y", "y"], ["x", "y"]).tolist() == [[1, 0], [1, 1]]


def test_read_manifest(tmp_path):
    from physaug.errors import ValidationError
    from physaug.io.manifest import Manifest

    with pytest.raises(ValidationError):
        read_manifest(tmp_path)
    man = Manifest(tmp_path / "manifest.jsonl")
    man.append({"id": "a/1.amc", "path": "a/1.amc", "label": "a"})
    assert read_manifest(tmp_path) == [(tmp_path / "a" / "1.amc", "a")]


def test_small_recogniser_run(sample_dir, tmp_path):
    """Tell the bundled HDM05 kicks apart from the same kicks played backwards."""
    pytest.importorskip("torch")
    from physaug.evaluate.recognition import Recogniser, RecogniserConfig, train_recogniser
    from physaug.io import load_motion

    ms = [load_motion(p) for p in sorted((sample_dir / "hdm05").glob("*kickLFront1Reps*.amc"))]
    back = [m.replace(root_pos=m.root_pos[::-1], rotations=m.rotations[::-1]) for m in ms]
    cfg = RecogniserConfig(length=32, hidden=16, layers=1, feature_dim=8, epochs=40, crops_per_clip=4, threads=1,
                           dropout=0.0, lr=3e-3)
    motions, labels = ms + back, ["fwd"] * 3 + ["back"] * 3
    rec = train_recogniser(motions, labels, ["fwd", "back"], cfg, progress=False)
    p, f = rec.predict(motions)
    assert p.shape == (6, 2) and f.shape == (6, 8)
    assert np.allclose(p.sum(1), 1.0, atol=1e-6)
    assert rec.train_accuracy >= 5 / 6
    rec.save(tmp_path / "r.pt")
    p2, f2 = Recogniser.load(tmp_path / "r.pt").predict(motions)
    assert np.allclose(p, p2, atol=1e-6) and np.allclose(f, f2, atol=1e-5)
    again = train_recogniser(motions, labels, ["fwd", "back"], cfg, progress=False)
    assert np.allclose(again.predict(motions)[0], p, atol=1e-6)  # seeded: same recogniser


def test_cli_evaluate_generation(sample_dir, tmp_path, capsys):
    """End to end on the bundled sample: bd trains the recogniser, tr is held out, one 'generated'
    set (two real takes written with a manifest)."""
    pytest.importorskip("torch")
    from physaug.cli import main
    from physaug.io import load_motion, save_motion
    from physaug.io.manifest import Manifest

    gen = tmp_path / "gen"
    man = Manifest(gen / "manifest.jsonl")
    for p in sorted((sample_dir / "hdm05").glob("HDM_bd_*_001_120.amc")):
        m = load_motion(p)
        rel = f"{m.label}/{p.stem}.npz"
        save_motion(m, gen / rel)
        man.append({"id": rel, "path": rel, "label": m.label})
    rc = main(["evaluate-generation", "--data", str(sample_dir / "hdm05"), "--classes",
               "kickLFront1Reps,grabHighR", "--heldout", "tr", "--generated", f"copies={gen}", "--epochs", "1", "--quiet",
               "--out", str(tmp_path / "ev"), "--recogniser", str(tmp_path / "rec.pt")])
    assert rc == 0
    out = capsys.readouterr().out
    assert "recog_acc_real_heldout: " in out or "real_heldout_accuracy: " in out
    assert "copies_fid: " in out and (tmp_path / "ev" / "metrics.json").is_file() and (tmp_path / "rec.pt").is_file()
    se = float(out.split("copies_fid_se: ")[1].split()[0])  # the bootstrap standard error is printed beside it
    assert np.isfinite(se) and se >= 0
