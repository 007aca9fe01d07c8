"""The motion-prediction benchmark: training sets x predictors x seeds x held-out actors.

Every run trains one predictor on one training set with one seed, early-stops on
validation takes of the training actors and scores MPJPE per predicted frame on
the held-out actor's windows. Runs are cached as JSON under ``out/runs/`` with a
fingerprint of everything that determines them, so a rerun skips finished runs.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from physaug.errors import ValidationError
from physaug.evaluate.prediction.data import (SIX_CLASSES, TEST_STRIDE, TRAIN_STRIDE, build_windows,
                                              concat_windows, load_augmented, load_real, validation_takes)
from physaug.evaluate.prediction.train import TrainConfig, evaluate, train_predictor

log = logging.getLogger("physaug.prediction")

SPECIAL_SETS = {"real": "real clips only", "noise": "real + Gaussian noise (1% of per-dimension std)"}
PROTOCOL_VERSION = 1  # bump when windowing, joints or the metric change (invalidates cached runs)


def parse_sets(spec: str | Sequence[str]) -> dict[str, list[str]]:
    """``"real,noise,ik=DIR,ikcvae=DIR1+DIR2"`` -> ``{"real": [], "noise": [], "ik": [DIR], ...}``.

    ``real`` and ``noise`` take no folder; any other set is ``NAME=DIR[+DIR...]`` (real
    clips plus the motions of the folders). ``{heldout}`` in a folder is replaced by the
    fold's held-out actor."""
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    out: dict[str, list[str]] = {}
    for it in (s.strip() for s in items):
        if not it:
            continue
        name, _, dirs = it.partition("=")
        name = name.strip()
        if not name.replace("_", "").replace("-", "").isalnum():
            raise ValidationError(f"--sets: bad set name {name!r} in {it!r}")
        if name in out:
            raise ValidationError(f"--sets: set {name!r} given twice")
        if name in SPECIAL_SETS:
            if dirs:
                raise ValidationError(f"--sets: {name!r} takes no folder (got {dirs!r})")
            out[name] = []
        else:
            folders = [d for d in dirs.split("+") if d]
            if not folders:
                raise ValidationError(f"--sets: {name!r} needs folders: {name}=DIR[+DIR...]")
            out[name] = folders
    if not out:
        raise ValidationError("--sets: no training sets")
    return out


@dataclass
class BenchmarkConfig:
    data: str
    out: str
    heldout: list[str] = field(default_factory=lambda: ["tr"])
    classes: list[str] = field(default_factory=lambda: list(SIX_CLASSES))
    sets: dict[str, list[str]] = field(default_factory=lambda: {"real": [], "noise": []})
    predictors: list[str] = field(default_factory=lambda: ["gru", "mlp"])
    seeds: list[int] = field(default_factory=lambda: [0, 1, 2])
    train: TrainConfig = field(default_factory=TrainConfig)
    train_stride: int = TRAIN_STRIDE
    test_stride: int = TEST_STRIDE
    val_every: int = 6  #: every 6th training take of each class is a validation take
    jobs: int = 1
    quick: bool = False

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["train"] = self.train.to_dict()
        return d


def versions() -> dict[str, Any]:
    """:func:`physaug.io.manifest.versions` plus the git commit of the checkout."""
    import subprocess

    from physaug.io.manifest import versions as _versions

    v = _versions()
    try:
        root = Path(__file__).resolve().parents[4]
        v["git"] = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                                  timeout=10).stdout.strip() or None
    except Exception:  # pragma: no cover - no git
        v["git"] = None
    return v


def _folder_signature(folder: str) -> list[Any]:
    p = Path(folder)
    man = p / "manifest.tsv"
    if man.is_file():
        return [str(p.resolve()), hashlib.sha1(man.read_bytes()).hexdigest()]
    files = sorted(q for q in p.rglob("*") if q.is_file())
    return [str(p.resolve()), len(files), sum(q.stat().st_size for q in files)]


# ---------------------------------------------------------------------------
# per-fold data
# ---------------------------------------------------------------------------
@dataclass
class FoldData:
    heldout: str
    joints: tuple[str, ...]
    train_real: Any  # WindowSet
    val: np.ndarray
    test: np.ndarray
    val_takes: list[str]
    n_clips: dict[str, int]
    sets: dict[str, Any] = field(default_factory=dict)  # name -> WindowSet
    set_info: dict[str, Any] = field(default_factory=dict)


def load_fold(cfg: BenchmarkConfig, heldout: str, progress: bool = False, _aug_cache: dict | None = None) -> FoldData:
    from physaug.io.datasets import leave_one_actor_out, scan

    clips = scan(cfg.data, classes=cfg.classes)
    if not clips:
        raise ValidationError(f"--data {cfg.data}: no clips of classes {cfg.classes}")
    missing = sorted(set(cfg.classes) - {c.label for c in clips})
    if missing:
        raise ValidationError(f"--data {cfg.data}: no clips of {missing}")
    try:
        train_rows, test_rows = leave_one_actor_out(clips, heldout)
    except ValueError as e:
        raise ValidationError(f"--heldout: {e}") from None
    vt = validation_takes(train_rows, cfg.val_every)
    real, joints = load_real(train_rows, progress=progress)
    test, _ = load_real(test_rows, joints, progress=progress)
    tr = [c for c in real if c.name not in vt]
    va = [c for c in real if c.name in vt]
    fd = FoldData(heldout, joints, build_windows(tr, cfg.train_stride, cfg.classes),
                  build_windows(va, cfg.test_stride, cfg.classes).get(),
                  build_windows(test, cfg.test_stride, cfg.classes).get(), sorted(vt),
                  {"train": len(tr), "val": len(va), "test": len(test)})
    if len(fd.test) == 0 or len(fd.val) == 0:
        raise ValidationError(f"fold {heldout}: no test or validation windows")
    cache = _aug_cache if _aug_cache is not None else {}
    for name, folders in cfg.sets.items():
        if name in SPECIAL_SETS:
            fd.train_real.materialize()
            fd.sets[name] = fd.train_real
            fd.set_info[name] = {"windows": len(fd.train_real), "real_windows": len(fd.train_real)}
            continue
        ws = fd.train_real
        infos = []
        for f in folders:
            f = f.replace("{heldout}", heldout)
            key = (f, heldout)
            if key not in cache:
                cache[key] = load_augmented(f, joints, cfg.classes, heldout, set(vt), progress=progress)
            aug, info = cache[key]
            ws = concat_windows(ws, build_windows(aug, cfg.train_stride, cfg.classes, real=False))
            infos.append(info)
        ws.materialize()
        fd.sets[name] = ws
        fd.set_info[name] = {"windows": len(ws), "real_windows": int(ws.is_real.sum()), "folders": infos}
    return fd


# ---------------------------------------------------------------------------
# runs
# ---------------------------------------------------------------------------
def run_fingerprint(cfg: BenchmarkConfig, heldout: str, set_name: str, predictor: str, seed: int) -> str:
    folders = [_folder_signature(f.replace("{heldout}", heldout)) for f in cfg.sets.get(set_name, [])]
    key = {"protocol": PROTOCOL_VERSION, "data": str(Path(cfg.data).resolve()), "classes": list(cfg.classes),
           "heldout": heldout, "set": set_name, "folders": folders, "predictor": predictor, "seed": seed,
           "train": cfg.train.to_dict() if predictor != "zero" else None, "strides": [cfg.train_stride, cfg.test_stride],
           "val_every": cfg.val_every}
    return hashlib.sha1(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()[:16]


def run_path(out: str | Path, heldout: str, set_name: str, predictor: str, seed: int) -> Path:
    return Path(out) / "runs" / heldout / set_name / f"{predictor}_s{seed}.json"


def cached_run(path: Path, fingerprint: str) -> dict | None:
    if not path.is_file():
        return None
    try:
        r = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return r if r.get("fingerprint") == fingerprint else None


_FOLD: FoldData | None = None  # for forked workers
_CFG: BenchmarkConfig | None = None


def _do_run(job: tuple[str, str, int, str, str]) -> dict:
    set_name, predictor, seed, fp, path = job
    fd, cfg = _FOLD, _CFG
    assert fd is not None and cfg is not None
    tcfg = cfg.train if cfg.jobs <= 1 else replace(cfg.train, threads=1)
    ws = fd.sets.get(set_name, fd.train_real)  # the zero-velocity reference runs even without a "real" set
    model, tlog = train_predictor(predictor, ws, fd.val, tcfg, seed, noise=(set_name == "noise"))
    t0 = time.perf_counter()
    curve = evaluate(model, fd.test)
    res = {"fingerprint": fp, "heldout": fd.heldout, "set": set_name, "predictor": predictor, "seed": seed,
           "mpjpe_mm": [float(v) for v in curve], "test_windows": int(len(fd.test)),
           "eval_seconds": round(time.perf_counter() - t0, 3), "train": tlog}
    from physaug.io.atomic import atomic_write_json

    atomic_write_json(path, res)
    return res


def run_benchmark(cfg: BenchmarkConfig, progress: bool = True) -> dict[str, Any]:
    """Run (or resume) every run of ``cfg``; write the table, plot and config into ``cfg.out``.
    Returns the aggregated results (see :func:`physaug.evaluate.prediction.report.aggregate`)."""
    global _FOLD, _CFG
    from tqdm import tqdm

    from physaug.evaluate.prediction.models import PREDICTORS
    from physaug.evaluate.prediction.report import aggregate, write_report
    from physaug.io.atomic import atomic_write_json

    for p in cfg.predictors:
        if p not in PREDICTORS:
            raise ValidationError(f"--predictors: unknown {p!r} (choose from {', '.join(PREDICTORS)})")
    if not cfg.seeds:
        raise ValidationError("--seeds: none given")
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    runs: list[dict] = []
    fold_info: dict[str, Any] = {}
    aug_cache: dict = {}
    for heldout in cfg.heldout:
        jobs, done = [], []
        plan = [(s, p, sd) for s in cfg.sets for p in cfg.predictors for sd in cfg.seeds]
        plan.append(("real", "zero", 0))  # reference: zero velocity, no training
        for s, p, sd in plan:
            fp = run_fingerprint(cfg, heldout, s, p, sd)
            path = run_path(out, heldout, s, p, sd)
            r = cached_run(path, fp)
            (done if r else jobs).append(r if r else (s, p, sd, fp, str(path)))
        log.info("fold %s: %d runs cached, %d to do", heldout, len(done), len(jobs))
        runs += done
        if not jobs and (out / "runs" / heldout / "fold.json").is_file():
            fold_info[heldout] = json.loads((out / "runs" / heldout / "fold.json").read_text())
            continue
        t0 = time.perf_counter()
        fd = load_fold(cfg, heldout, progress=progress, _aug_cache=aug_cache)
        fold_info[heldout] = {"joints": list(fd.joints), "clips": fd.n_clips, "val_takes": fd.val_takes,
                              "val_windows": int(len(fd.val)), "test_windows": int(len(fd.test)),
                              "sets": fd.set_info, "load_seconds": round(time.perf_counter() - t0, 2)}
        atomic_write_json(out / "runs" / heldout / "fold.json", fold_info[heldout])
        _FOLD, _CFG = fd, cfg
        bar = tqdm(total=len(jobs), desc=f"benchmark {heldout}", disable=not progress, unit="run")
        try:
            if cfg.jobs > 1 and len(jobs) > 1:
                import multiprocessing as mp

                ctx = mp.get_context("fork")
                with ctx.Pool(min(cfg.jobs, len(jobs))) as pool:
                    for r in pool.imap_unordered(_do_run, jobs):
                        runs.append(r)
                        bar.set_postfix_str(f"{r['set']}/{r['predictor']}/s{r['seed']} {r['mpjpe_mm'][-1]:.0f}mm")
                        bar.update()
            else:
                for j in jobs:
                    bar.set_postfix_str(f"{j[0]}/{j[1]}/s{j[2]}")
                    r = _do_run(j)
                    runs.append(r)
                    bar.update()
        finally:
            bar.close()
            _FOLD = None
    results = aggregate(runs, cfg)
    results["fold_details"] = fold_info
    results["seconds"] = round(time.perf_counter() - t_start, 1)
    results["train_seconds_total"] = round(sum(r["train"]["seconds"] for r in runs), 1)
    atomic_write_json(out / "config.json", {"config": cfg.to_dict(), "versions": versions(),
                                            "cpu_count": os.cpu_count()})
    write_report(results, out)
    return results
