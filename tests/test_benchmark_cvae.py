"""benchmarks/cvae.py's side-by-side training (``--train-only --worker I/N``) and ``--set``: the models that N
workers train are the ones a direct ``train`` call with the same settings gives, in the folders the scoring run
reads; bad options are one clear error."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import cvae as B  # noqa: E402


def _weights(path: Path) -> dict:
    return torch.load(path, weights_only=False)["cvae"]


def test_parse_worker():
    assert B.parse_worker("0/2", [5, 6, 7]) == [5, 7]
    assert B.parse_worker("1/2", [5, 6, 7]) == [6]
    assert B.parse_worker("0/1", [5, 6, 7]) == [5, 6, 7]
    from physaug.errors import ValidationError

    for bad in ("2/2", "-1/2", "1", "a/b", "0/0"):
        with pytest.raises(ValidationError, match="--worker"):
            B.parse_worker(bad, [5, 6])


def test_bad_options_are_one_error(shared_data, tmp_path, capsys):
    data = str(shared_data / "hdm05" / "cut")
    base = ["--quick", "--data", data, "--out", str(tmp_path / "b")]
    assert B.main(base + ["--worker", "0/2"]) == 2  # a worker that would score
    assert "--train-only" in capsys.readouterr().err
    assert B.main(base + ["--train-only", "--worker", "3/2"]) == 2
    assert "--worker" in capsys.readouterr().err
    assert B.main(base + ["--train-only", "--set", "no_such_setting=1"]) == 2
    assert "no_such_setting" in capsys.readouterr().err
    assert B.main(base + ["--train-only", "--set", "adv_form=minimax"]) == 2  # a string needs JSON quotes
    assert "adv_form" in capsys.readouterr().err
    assert not (tmp_path / "b_quick").exists() or not any((tmp_path / "b_quick").rglob("model.pt"))


def test_workers_train_what_one_run_would(shared_data, tmp_path, capsys):
    from physaug.augment.cvae.train import load_config, train
    from physaug.io.datasets import leave_one_actor_out, scan

    data = shared_data / "hdm05" / "cut"
    out = tmp_path / "bench"
    common = ["--quick", "--data", str(data), "--out", str(out), "--seeds", "3", "4", "--train-only",
              "--epochs", "1", "--set", "w_adv_seq=0.0"]
    assert B.main(common + ["--worker", "1/2"]) == 0  # seed 4 only
    text = capsys.readouterr().out
    assert "trained_seed4_full_minutes:" in text and "seed3" not in text
    q = Path(str(out) + "_quick")
    assert (q / "seed4" / "full" / "model.pt").is_file() and not (q / "full").exists()
    assert B.main(common + ["--worker", "0/2"]) == 0  # seed 3, the headline seed: its folders are the top ones
    assert (q / "full" / "model.pt").is_file() and (q / "no_discriminators" / "model.pt").is_file()
    assert not (q / "seed3").exists()

    # the oracle: a direct train() with the same settings, in another folder
    train_c, _ = leave_one_actor_out(scan(data, classes=B.CLASSES), B.HOLDOUT)
    for k, sub in ((3, q), (4, q / "seed4")):
        for name, disc in (("full", True), ("no_discriminators", False)):
            cfg = load_config("tiny", epochs=1, w_adv_seq=0.0, discriminators=disc, seed=k)
            ref = train(train_c, B.CLASSES, cfg, tmp_path / "direct" / f"{k}_{name}", progress=False)
            got, want = _weights(sub / name / "model.pt"), _weights(ref)
            assert got.keys() == want.keys()
            assert all(torch.equal(got[n], want[n]) for n in want), (k, name)
    capsys.readouterr()
    # another --set is another model: its checkpoint is refused with one line, not silently reused
    other = [a if a != "w_adv_seq=0.0" else "w_adv_seq=0.5" for a in common]
    assert B.main(other + ["--worker", "1/2"]) == 2
    assert "another config" in capsys.readouterr().err
