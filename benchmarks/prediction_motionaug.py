"""Motion prediction on MotionAug's own protocol (Maeda & Ukita, CVPR 2022; issue 40).

    python benchmarks/prediction_motionaug.py --quick                 # one class, one fold, tiny: minutes
    python benchmarks/prediction_motionaug.py --classes kick --jobs 2  # kick, five folds, three seeds (hours)
    python benchmarks/prediction_motionaug.py --summary results/prediction_motionaug

The protocol:

* **one predictor per action class** (``--classes``: kick, grab, deposit, jog, sneak, throw), trained on that
  class's HDM05 takes only;
* **five leave-one-actor-out folds** (bd, bk, dg, mm, tr): the held-out actor's takes are the test set;
  nothing a fold trains on is made from them (checked for every augmented motion);
* **12 observed -> 12 predicted frames at 30 Hz** (every 4th frame of 120 Hz: 400 ms ahead), 3-D positions of
  the reference skeleton's non-coincident joints, each window in the frame of the root at its last observed
  frame (:func:`physaug.evaluate.prediction.data.canonical_windows`); MPJPE (mm) per predicted frame;
* **training sets** (MotionAug's ``run_train.py``, each ``..._offset`` set with both debiasers):
  ``noaug`` (real takes), ``noise`` (real + 1 % Gaussian input noise), ``ik`` (real + IK motions),
  ``ik_physical`` (real + the IK motions corrected by physics and kept on reward), ``ik_physical_offset_linear``
  / ``_nn`` (those, debiased: :mod:`physaug.augment.debias`), ``vae`` (real + CVAE motions sampled near the
  training takes: :func:`physaug.augment.cvae.sample.generate_near`), ``vae_physical``,
  ``vae_physical_offset_{linear,nn}``, ``vae_ik``, ``vae_ik_physical``, ``vae_ik_physical_offset_{linear,nn}``;
* **predictors** ``gru`` (residual seq2seq GRU), ``gcn`` (LTD-style GCN), ``mlp`` (siMLPe), each trained for
  the same number of optimiser steps (``--steps``) in every run of a class, whatever its set's size, so that
  augmentation is not confounded with training length; no early stopping; normalised with the real training
  windows' statistics in every set;
* **seeds** ``--seeds`` (three by default: standard errors over folds and seeds).

Physics: every real training take is corrected too (the bias the debiasers remove); a corrected motion is kept
when its ``reward_mean_mean_reading`` (DeepMimic's normalised reward, MotionAug's 0.7 threshold) reaches
``--reward-thres``; one that stopped early is kept as far as it was simulated (its success is recorded).
The corrector's config, the kept counts and the commit go to ``<class>.json``
and ``config.json``. The IK motions and corrections of a take do not depend on the fold and are made once per class
(cached below ``--cache``); the CVAE is trained per fold on the training actors' takes.

Resumable: each finished run is one JSON under ``OUT/runs/``; every augmented motion and correction one file
under ``--cache``. Writes ``OUT/<class>.json`` (every fold x set x predictor x seed curve), ``OUT/<class>.md``
and ``OUT/<class>.png``. ``--summary OUT`` prints, per class ``C``, predictor ``P`` and set ``S``:
``C_folds``, ``C_P_S_400ms_mm``, ``C_P_S_vs_noaug_pct``, ``C_P_S_vs_noise_pct`` (mean over folds and seeds at
400 ms) and ``C_P_S_vs_noaug_se_pct`` (standard error of the paired per-fold-and-seed change).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

CLASSES = {"kick": "kickLFront1Reps", "grab": "grabHighR", "deposit": "depositFloorR",
           "jog": "jogLeftCircle4StepsRstart", "sneak": "sneak2StepsLStart", "throw": "throwBasketball"}
ACTORS = ("bd", "bk", "dg", "mm", "tr")
SETS = ("noaug", "noise", "ik", "ik_physical", "ik_physical_offset_linear", "ik_physical_offset_nn",
        "vae", "vae_physical", "vae_physical_offset_linear", "vae_physical_offset_nn",
        "vae_ik", "vae_ik_physical", "vae_ik_physical_offset_linear", "vae_ik_physical_offset_nn")
PREDICTORS = ("gru", "gcn", "mlp")
FPS = 30.0
N_OBS = 12
N_PRED = 12
WINDOW = N_OBS + N_PRED
PROTOCOL_VERSION = 1  #: bump when windows, joints, models or the metric change (finished runs are then redone)


def shared_data_dir() -> Path:
    """The shared mocap folder (:func:`physaug.io.datasets.shared_data_dir`)."""
    from physaug.io.datasets import shared_data_dir as _shared

    return _shared()


# ---------------------------------------------------------------------------
# settings
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Volumes:
    ik_per_take: int = 10  #: MotionAug: 10
    vae_per_fold: int = 200  #: per class and fold (MotionAug: 1000)
    max_takes_per_actor: int | None = None  #: None: every take (the quick mode keeps one)


@dataclass(frozen=True)
class TrainSettings:
    steps: int = 600  #: optimiser steps of every run of a class (about 38 epochs of kick's real windows)
    batch: int = 64
    lr: float = 1e-3
    lr_final: float = 0.05
    clip: float = 1.0
    noise_frac: float = 0.01
    gru_hidden: int = 256
    gcn_hidden: int = 128
    gcn_stages: int = 2
    mlp_blocks: int = 8
    train_stride: int = 2  #: 30 Hz frames between training windows
    test_stride: int = 4
    threads: int = 1


@dataclass(frozen=True)
class Settings:
    out: str
    cache: str
    data: str
    classes: tuple[str, ...] = ("kick",)
    folds: tuple[str, ...] = ACTORS
    sets: tuple[str, ...] = SETS
    predictors: tuple[str, ...] = ("gru", "gcn")
    seeds: tuple[int, ...] = (0, 1, 2)
    volumes: Volumes = field(default_factory=Volumes)
    train: TrainSettings = field(default_factory=TrainSettings)
    reward_thres: float = 0.7
    cvae_preset: str = "fast"
    mpc: dict[str, Any] = field(default_factory=dict)  #: MPCConfig overrides ({}: its defaults)
    jobs: int = 1
    quick: bool = False


def quick_settings(s: Settings) -> Settings:
    return replace(s, classes=s.classes[:1], folds=s.folds[-1:], seeds=s.seeds[:1],
                   volumes=Volumes(ik_per_take=1, vae_per_fold=4, max_takes_per_actor=1),
                   train=replace(s.train, steps=150, batch=32, gru_hidden=64, gcn_hidden=32, gcn_stages=1,
                                 mlp_blocks=2),
                   cvae_preset="tiny")


def mpc_config(s: Settings):
    from physaug.correction import MPCConfig

    return MPCConfig(**s.mpc)


# ---------------------------------------------------------------------------
# data: real takes, IK, CVAE, physics, debiasing (cached)
# ---------------------------------------------------------------------------
def class_takes(s: Settings, cls: str) -> list[Any]:
    """Dataset rows of class ``cls`` (at most ``max_takes_per_actor`` per training actor in the quick mode;
    the held-out actors keep every take)."""
    from physaug.errors import ValidationError
    from physaug.io.datasets import scan

    label = CLASSES[cls]
    rows = scan(Path(s.data) / "hdm05" / "cut", classes=[label])
    if not rows:
        raise ValidationError(f"{s.data}: no HDM05 takes of {label}")
    k = s.volumes.max_takes_per_actor
    if k is None:
        return rows
    out, seen = [], {}
    for r in rows:
        if r.actor in s.folds or seen.get(r.actor, 0) < k:
            out.append(r)
            seen[r.actor] = seen.get(r.actor, 0) + 1
    return out


def _stem_seed(stem: str, salt: int = 0) -> int:
    from physaug.correction.runner import seed_for

    return seed_for(salt, stem)


def _load_or(path: Path, make):
    """The motion cached at ``path``, else ``make()`` saved there."""
    from physaug.io import load_motion, save_motion

    if path.is_file():
        return load_motion(path)
    m = make()
    save_motion(m, path)
    return m


def ik_motions(s: Settings, cls: str, takes: dict[str, Any]) -> dict[str, list[Any]]:
    """``{take stem: [IK motions]}``; empty when the class has no IK spec."""
    from physaug.augment import augment, load_spec
    from physaug.io import load_motion

    spec_path = ROOT / "configs" / "ik" / f"hdm05_{CLASSES[cls]}.toml"
    if not spec_path.is_file() or s.volumes.ik_per_take < 1:
        return {}
    spec = load_spec(spec_path)
    out: dict[str, list[Any]] = {}
    for stem, m in takes.items():
        folder = Path(s.cache) / cls / "ik"
        paths = [folder / f"{stem}_ik{k:03d}.npz" for k in range(s.volumes.ik_per_take)]
        if not all(p.is_file() for p in paths):
            res = augment(m, spec, n=s.volumes.ik_per_take, seed=_stem_seed(stem))
            for p, r in zip(paths, res):
                meta = dict(r.motion.meta, source_take=stem)
                _load_or(p, lambda r=r, p=p, meta=meta: r.motion.replace(label=m.label, actor=m.actor, meta=meta,
                                                                          source=str(p)))
        out[stem] = [load_motion(p) for p in paths]
    return out


def _correct_task(task: tuple[str, str, dict, int]) -> tuple[str, dict]:
    from physaug.io import load_motion, save_motion
    from physaug.correction import MPCConfig, correct_motion

    src, dst, mpc, seed = task
    m = load_motion(src)
    c = correct_motion(m, config=MPCConfig(**mpc), seed=seed, input_floor=0.0)
    save_motion(c.motion.replace(actor=m.actor, label=m.label, meta=dict(c.motion.meta, **{
        k: v for k, v in m.meta.items() if k == "source_take"})), dst)
    row = {k: c.row.get(k) for k in ("success", "fell", "failed_frame", "reward_mean", "reward_mean_mean_reading",
                                     "mpjpe_m", "wall_s", "frames", "simulated_frames", "residual_forces",
                                     "residual_force_bw_mean")}
    from physaug.io.atomic import atomic_write_json

    atomic_write_json(Path(dst).with_suffix(".json"), row)
    return dst, row


def correct_all(s: Settings, pairs: Sequence[tuple[Path, Path]]) -> dict[str, dict]:
    """Correct every ``(source file, output file)`` not yet done (``--jobs`` processes); ``{output: row}``."""
    mpc = dict(s.mpc, nthread=1) if s.jobs > 1 else dict(s.mpc)  # the thread count does not change a correction
    todo = [(str(a), str(b), mpc, _stem_seed(Path(b).stem)) for a, b in pairs
            if not (b.is_file() and b.with_suffix(".json").is_file())]
    t0 = time.perf_counter()
    for _ in _map(_correct_task, todo, s.jobs):
        pass
    if todo:
        print(f"  corrected {len(todo)} motions in {time.perf_counter() - t0:.0f} s", flush=True)
    return {str(b): json.loads(b.with_suffix(".json").read_text()) for _, b in pairs}


def kept(s: Settings, row: dict) -> bool:
    """MotionAug's filter: the mean normalised reward over the simulated frames reaches the threshold (a
    correction that stopped early is kept as far as it was simulated, as DeepMimic's early termination does)."""
    r = row.get("reward_mean_mean_reading")
    return r is not None and float(r) >= s.reward_thres


@dataclass
class ClassData:
    """Everything a class needs, fold-independent: takes, IK motions, physics corrections."""

    label: str
    rows: list[Any]
    takes: dict[str, Any]  #: stem -> Motion
    actor: dict[str, str]  #: stem -> actor
    ik: dict[str, list[Any]]  #: take stem -> IK motions
    take_phys: dict[str, Any]  #: take stem -> corrected take
    take_rows: dict[str, dict]
    ik_phys: dict[str, list[tuple[Any, dict]]]  #: take stem -> [(corrected IK motion, row)]


def class_data(s: Settings, cls: str) -> ClassData:
    from physaug.io import load_motion

    rows = class_takes(s, cls)
    takes = {Path(r.path).stem: load_motion(r.path) for r in rows}
    actor = {Path(r.path).stem: r.actor for r in rows}
    base = Path(s.cache) / cls
    trained_on = {a for f in s.folds for a in ACTORS if a != f}  # actors some fold trains on
    aug_rows = [r for r in rows if r.actor in trained_on]
    ik = ik_motions(s, cls, {Path(r.path).stem: takes[Path(r.path).stem] for r in aug_rows})
    pairs = [(Path(r.path), base / "take_phys" / f"{Path(r.path).stem}.npz") for r in aug_rows]
    for stem, ms in ik.items():
        pairs += [(base / "ik" / f"{stem}_ik{k:03d}.npz", base / "ik_phys" / f"{stem}_ik{k:03d}.npz")
                  for k in range(len(ms))]
    res = correct_all(s, pairs)
    take_phys, take_rows, ik_phys = {}, {}, {}
    for stem in (Path(r.path).stem for r in aug_rows):
        p = base / "take_phys" / f"{stem}.npz"
        take_phys[stem], take_rows[stem] = load_motion(p), res[str(p)]
    for stem, ms in ik.items():
        ik_phys[stem] = [(load_motion(p), res[str(p)]) for p in
                         (base / "ik_phys" / f"{stem}_ik{k:03d}.npz" for k in range(len(ms)))]
    return ClassData(CLASSES[cls], rows, takes, actor, ik, take_phys, take_rows, ik_phys)


def vae_motions(s: Settings, cls: str, cd: ClassData, heldout: str, train_stems: Sequence[str]):
    """CVAE motions sampled near the fold's training takes (model trained on them only), and their corrections:
    ``(motions, [(corrected, row)])``."""
    from physaug.augment.cvae.sample import generate_near, load_model
    from physaug.augment.cvae.train import load_config, train
    from physaug.io import load_motion

    n = s.volumes.vae_per_fold
    if n < 1:
        return [], []
    folder = Path(s.cache) / cls / f"vae_{heldout}"
    rows = [r for r in cd.rows if Path(r.path).stem in set(train_stems)]
    model = folder / "model" / "model.pt"
    if not model.is_file():
        train(rows, [cd.label], load_config(s.cvae_preset), folder / "model", progress=False)
    paths = [folder / "motions" / f"{cls}_{heldout}_vae{k:04d}.npz" for k in range(n)]
    if not all(p.is_file() for p in paths):
        b = load_model(model)
        stems = list(train_stems)
        ms = generate_near(b, [cd.takes[t] for t in stems], [cd.label] * len(stems), n, seed=_stem_seed(heldout),
                           names=stems)
        for p, m in zip(paths, ms):
            _load_or(p, lambda m=m, p=p: m.replace(source=str(p)))
    gen = [load_motion(p) for p in paths]
    res = correct_all(s, [(p, folder / "phys" / p.name) for p in paths])
    phys = [(load_motion(folder / "phys" / p.name), res[str(folder / "phys" / p.name)]) for p in paths]
    return gen, phys


# ---------------------------------------------------------------------------
# windows
# ---------------------------------------------------------------------------
def windows(motions: Sequence[Any], joints: Sequence[str], stride: int) -> np.ndarray:
    """``[N, 24, 3 J]`` canonical 30 Hz windows of ``motions`` (12 observed + 12 predicted frames)."""
    from physaug.evaluate.prediction.data import canonical_windows, clip_arrays, window_starts

    out = []
    for m in motions:
        c = clip_arrays(m, joints, label=m.label or "x", name="m", fps=FPS)
        st = window_starts(c.n_frames, stride, WINDOW)
        if len(st):
            w = canonical_windows(c.pos, c.heading, st, N_OBS, WINDOW)
            out.append(w.reshape(len(st), WINDOW, -1).astype(np.float32))
    return np.concatenate(out) if out else np.zeros((0, WINDOW, 3 * len(joints)), np.float32)


def check_no_leak(motions: Sequence[Any], heldout: str, actor_of: dict[str, str], where: str) -> None:
    from physaug.evaluate.prediction.data import LeakageError

    for m in motions:
        src = m.meta.get("source_take") or m.meta.get("debias_source")
        a = actor_of.get(str(src)) if src else m.actor
        if a is None or a == heldout or m.actor == heldout:
            raise LeakageError(f"{where}: {m.source or 'a motion'} derives from {src or m.actor!r}, not a training "
                               f"take of fold {heldout!r}")


def set_parts(name: str) -> list[str]:
    """The augmented parts a training set adds to the real windows (``vae_ik_physical`` -> both kinds)."""
    if name in ("noaug", "noise"):
        return []
    if name.startswith("vae_ik"):
        rest = name[len("vae_ik"):]  # "", "_physical", "_physical_offset_linear", ...
        return ["vae" + rest, "ik" + rest]
    return [name]


def fold_sets(s: Settings, cls: str, cd: ClassData, heldout: str
              ) -> tuple[dict[str, np.ndarray], dict[str, list[str]], np.ndarray, np.ndarray, dict]:
    """The augmented parts' windows, each set's parts, the real training windows, the test windows and what
    went into each set."""
    from physaug.augment.debias import Bias, debias_linear, debias_nn, fit_nn_debiaser
    from physaug.evaluate.prediction.data import select_joints

    train_stems = sorted(t for t, a in cd.actor.items() if a != heldout)
    test_stems = sorted(t for t, a in cd.actor.items() if a == heldout)
    if not train_stems or not test_stems:
        from physaug.errors import ValidationError

        raise ValidationError(f"{cls} fold {heldout}: {len(train_stems)} training and {len(test_stems)} test takes")
    joints = select_joints(cd.takes[train_stems[0]].skeleton)
    st = s.train.train_stride
    real = [cd.takes[t] for t in train_stems]
    need_vae = any(x.startswith("vae") for x in s.sets)
    need_nn = any(x.endswith("_nn") for x in s.sets)
    biases = {t: Bias(cd.takes[t], cd.take_phys[t], t) for t in train_stems}
    nn = fit_nn_debiaser(list(biases.values())) if need_nn else None
    ik = [m for t in train_stems for m in cd.ik.get(t, [])]
    ik_kept = [m for t in train_stems for m, r in cd.ik_phys.get(t, []) if kept(s, r)]
    vae, vae_kept = [], []
    if need_vae:
        gen, phys = vae_motions(s, cls, cd, heldout, train_stems)
        vae, vae_kept = gen, [m for m, r in phys if kept(s, r)]
    for name, ms in (("ik", ik), ("ik_physical", ik_kept), ("vae", vae), ("vae_physical", vae_kept)):
        check_no_leak(ms, heldout, cd.actor, f"{cls} fold {heldout} {name}")

    def lin(ms):
        return [debias_linear(m, biases[m.meta["source_take"]]) for m in ms]

    def nnd(ms):
        return [debias_nn(m, nn) for m in ms] if nn is not None else []

    motions = {"ik": ik, "ik_physical": ik_kept, "vae": vae, "vae_physical": vae_kept}
    w = {k: windows(v, joints, st) for k, v in motions.items()}
    for base in ("ik_physical", "vae_physical"):
        if any("_offset_linear" in x for x in s.sets):
            w[base + "_offset_linear"] = windows(lin(motions[base]), joints, st)
        if any("_offset_nn" in x for x in s.sets):
            w[base + "_offset_nn"] = windows(nnd(motions[base]), joints, st)
    real_w = windows(real, joints, st)
    sets = {name: set_parts(name) for name in s.sets}
    parts = {k: v for k, v in w.items() if any(k in ps for ps in sets.values())}
    test = windows([cd.takes[t] for t in test_stems], joints, s.train.test_stride)
    info = {"train_takes": train_stems, "test_takes": test_stems, "joints": len(joints),
            "real_windows": int(len(real_w)), "test_windows": int(len(test)),
            "motions": {"ik": len(ik), "ik_physical_kept": len(ik_kept), "vae": len(vae),
                        "vae_physical_kept": len(vae_kept)},
            "windows": {k: len(real_w) + sum(len(parts[q]) for q in ps) for k, ps in sets.items()},
            "nn_debiaser": None if nn is None else {k: v for k, v in nn.log.items() if k != "takes"}}
    return parts, sets, real_w, test, info


# ---------------------------------------------------------------------------
# predictors and runs
# ---------------------------------------------------------------------------
def build_model(kind: str, dim: int, t: TrainSettings):
    from physaug.evaluate.prediction.gcn import LTDGCN
    from physaug.evaluate.prediction.models import ResidualGRU, SiMLPe

    if kind == "gru":
        return ResidualGRU(dim, t.gru_hidden, n_pred=N_PRED)
    if kind == "gcn":
        return LTDGCN(dim, t.gcn_hidden, t.gcn_stages, n_obs=N_OBS, n_pred=N_PRED)
    if kind == "mlp":
        return SiMLPe(dim, t.mlp_blocks, n_obs=N_OBS, n_pred=N_PRED)
    from physaug.errors import ValidationError

    raise ValidationError(f"--predictors: unknown {kind!r} (choose from {', '.join(PREDICTORS)})")


def train_and_score(kind: str, train_w: np.ndarray, real_w: np.ndarray, test_w: np.ndarray, t: TrainSettings,
                    seed: int, noise: bool) -> tuple[list[float], dict]:
    """Train ``kind`` for exactly ``t.steps`` steps on ``train_w [N, 24, D]``; MPJPE (mm) per predicted frame on
    ``test_w``. Standardised with the real windows' statistics ``real_w``."""
    import torch

    from physaug.evaluate.prediction.train import add_noise, mpjpe

    torch.set_num_threads(max(1, t.threads))
    torch.manual_seed(seed)
    rng = np.random.default_rng([seed, 7919])
    flat = real_w.reshape(-1, real_w.shape[-1]).astype(np.float64)
    mu, sd = flat.mean(0), np.maximum(flat.std(0), 1e-2)
    model = build_model(kind, train_w.shape[-1], t)
    model.set_stats(mu, sd)
    opt = torch.optim.Adam(model.parameters(), lr=t.lr)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda k: t.lr_final + (1 - t.lr_final) * 0.5 * (1 + np.cos(np.pi * min(k, t.steps) / t.steps)))
    noise_sd = (t.noise_frac * sd).astype(np.float32)
    t0 = time.perf_counter()
    losses = []
    model.train()
    for step in range(t.steps):
        w = train_w[rng.integers(0, len(train_w), t.batch)]
        if noise:
            w = add_noise(w, noise_sd, rng, "inputs")
        x = torch.from_numpy(w)
        pred = model(x[:, :N_OBS])
        loss = (pred - x[:, N_OBS:]).reshape(pred.shape[0], N_PRED, -1, 3).norm(dim=-1).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if t.clip:
            torch.nn.utils.clip_grad_norm_(model.parameters(), t.clip)
        opt.step()
        sched.step()
        if step % max(1, t.steps // 10) == 0 or step == t.steps - 1:
            losses.append(round(float(loss.detach()) * 1000, 3))
    train_s = time.perf_counter() - t0
    model.eval()
    with torch.no_grad():
        pred = np.concatenate([model(torch.from_numpy(test_w[i:i + 1024, :N_OBS])).numpy()
                               for i in range(0, len(test_w), 1024)])
    curve = mpjpe(pred, test_w[:, N_OBS:]).mean(0)
    return [float(v) for v in curve], {"train_seconds": round(train_s, 3), "loss_mm": losses,
                                       "train_windows": int(len(train_w)), "steps": t.steps}


def fingerprint(s: Settings, cls: str, heldout: str, set_name: str, kind: str, seed: int, info: dict) -> str:
    key = {"protocol": PROTOCOL_VERSION, "class": cls, "heldout": heldout, "set": set_name, "predictor": kind,
           "seed": seed, "train": asdict(s.train), "volumes": asdict(s.volumes), "mpc": s.mpc,
           "reward_thres": s.reward_thres, "cvae": s.cvae_preset, "windows": info["windows"].get(set_name),
           "test_windows": info["test_windows"]}
    return hashlib.sha1(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _save_array(path: Path, a: np.ndarray) -> None:
    from physaug.io.atomic import atomic_write

    def w(q):
        with open(q, "wb") as f:
            np.save(f, a)

    atomic_write(path, w)


def _run_task(task: tuple) -> dict:
    """One run from the fold's window files: train, score, write its JSON (atomically)."""
    from physaug.io.atomic import atomic_write_json

    wdir, name, parts, kind, seed, train, fp, path, ids = task
    load = lambda k: np.load(Path(wdir) / f"{k}.npy", mmap_mode="r")  # noqa: E731
    real = load("real")
    tr = np.concatenate([real] + [load(f"part_{q}") for q in parts]) if parts else real
    curve, log = train_and_score(kind, tr, real, np.array(load("test")), train, seed, noise=(name == "noise"))
    r = {"fingerprint": fp, **ids, "set": name, "predictor": kind, "seed": seed, "mpjpe_mm": curve, **log}
    atomic_write_json(path, r)
    return r


def portable_settings(s) -> dict:
    """The settings as JSON, their folders relative to the repository (or to the shared data folder, written
    ``$PHYSAUG_SHARED/...``): results committed to the repository name no machine's paths."""
    from physaug.io.datasets import shared_data_dir

    d = json.loads(json.dumps(asdict(s), default=str))
    roots = [(Path(__file__).resolve().parents[1], ""), (Path(shared_data_dir()).resolve(), "$PHYSAUG_SHARED/")]
    for k in ("out", "cache", "data"):
        p = Path(d[k]).resolve()
        for root, prefix in roots:
            if p == root or root in p.parents:
                d[k] = prefix + (str(p.relative_to(root)) if p != root else ".")
                break
    return d


def _map(fn, tasks: Sequence, jobs: int):
    """``fn`` over ``tasks`` in order of completion: ``jobs`` spawned processes (one thread each), or here."""
    if jobs > 1 and len(tasks) > 1:
        import concurrent.futures as cf
        import multiprocessing as mp

        with cf.ProcessPoolExecutor(min(jobs, len(tasks)), mp_context=mp.get_context("spawn")) as ex:
            futs = [ex.submit(fn, t) for t in tasks]
            for f in cf.as_completed(futs):
                yield f.result()
    else:
        for t in tasks:
            yield fn(t)


def run_class(s: Settings, cls: str) -> list[dict]:
    from physaug.io.atomic import atomic_write_json

    out = Path(s.out)
    t0 = time.perf_counter()
    print(f"{cls}: preparing takes, IK motions and corrections", flush=True)
    cd = class_data(s, cls)
    print(f"  {len(cd.takes)} takes, {sum(map(len, cd.ik.values()))} IK motions "
          f"({time.perf_counter() - t0:.0f} s)", flush=True)
    runs, fold_info = [], {}
    for heldout in s.folds:
        tf = time.perf_counter()
        parts, sets, real_w, test, info = fold_sets(s, cls, cd, heldout)
        info["prepare_seconds"] = round(time.perf_counter() - tf, 1)
        fold_info[heldout] = info
        atomic_write_json(out / "runs" / cls / heldout / "fold.json", info)
        print(f"  fold {heldout}: {info['motions']}, windows {info['windows']} ({info['prepare_seconds']} s)",
              flush=True)
        wdir = Path(s.cache) / cls / f"windows_{heldout}"
        for k, v in {"real": real_w, "test": test, **{f"part_{q}": v for q, v in parts.items()}}.items():
            _save_array(wdir / f"{k}.npy", v)
        del parts
        todo = []
        for name in s.sets:
            for kind in s.predictors:
                for seed in s.seeds:
                    path = out / "runs" / cls / heldout / name / f"{kind}_s{seed}.json"
                    fp = fingerprint(s, cls, heldout, name, kind, seed, info)
                    r = json.loads(path.read_text()) if path.is_file() else {}
                    if r.get("fingerprint") == fp:
                        runs.append(r)
                        continue
                    todo.append((str(wdir), name, sets[name], kind, seed, s.train, fp, str(path),
                                 {"class": cls, "fold": heldout}))
        for r in _map(_run_task, todo, s.jobs):
            runs.append(r)
            print(f"    {r['set']:32s} {r['predictor']} s{r['seed']}: {r['mpjpe_mm'][-1]:.1f} mm at 400 ms "
                  f"({r['train_seconds']:.1f} s)", flush=True)
    write_class(s, cls, runs, fold_info, cd)
    return runs


# ---------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------
def horizons_ms() -> list[float]:
    return [1000.0 * (k + 1) / FPS for k in range(N_PRED)]


def _git() -> str | None:
    import subprocess

    try:
        return subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=10).stdout.strip() or None
    except Exception:  # noqa: BLE001 - no git
        return None


def summarise(runs: Sequence[dict]) -> dict[str, Any]:
    """Per (predictor, set): mean curve over folds and seeds, and the 400-ms changes against noaug and noise,
    paired per (fold, seed), with the standard error of the paired change."""
    by: dict[tuple[str, str], dict[tuple[str, int], np.ndarray]] = {}
    for r in runs:
        by.setdefault((r["predictor"], r["set"]), {})[(r["fold"], int(r["seed"]))] = np.asarray(r["mpjpe_mm"])
    out: dict[str, Any] = {}
    order = {n: i for i, n in enumerate(SETS)}
    for (p, name), d in sorted(by.items(), key=lambda kv: (kv[0][0], order.get(kv[0][1], len(order)), kv[0][1])):
        curves = np.stack(list(d.values()))
        row = {"n": len(d), "folds": sorted({f for f, _ in d}), "mean_mm": curves.mean(0).tolist(),
               "mm_400": float(curves[:, -1].mean())}
        for base in ("noaug", "noise"):
            b = by.get((p, base), {})
            keys = sorted(set(b) & set(d))
            if not keys:
                continue
            x = np.array([d[k][-1] for k in keys])
            y = np.array([b[k][-1] for k in keys])
            rel = 100.0 * (x - y) / y
            row[f"vs_{base}_pct"] = float(100.0 * (x.mean() - y.mean()) / y.mean())
            row[f"vs_{base}_se_pct"] = float(rel.std(ddof=1) / np.sqrt(len(rel))) if len(rel) > 1 else float("nan")
            row[f"vs_{base}_n"] = len(keys)
        out[f"{p}/{name}"] = row
    return out


def _pct(r: dict, base: str) -> str:
    """``-3.2 ± 1.1 %`` (the change and its standard error; no error with one pair), or empty."""
    if f"vs_{base}_pct" not in r:
        return ""
    se = r[f"vs_{base}_se_pct"]
    return f"{r[f'vs_{base}_pct']:+.1f}" + ("" if not np.isfinite(se) else f" ± {se:.1f}") + " %"


def markdown(cls: str, summary: dict[str, Any], n_folds: int) -> str:
    cols = [3, 6, 9, 12]  # 100, 200, 300, 400 ms
    head = ["predictor", "set", "runs"] + [f"{1000 * k / FPS:.0f} ms" for k in cols] + ["vs noaug", "vs noise"]
    lines = [f"# {cls}: MPJPE (mm), mean over {n_folds} fold(s) and seeds\n",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key, r in summary.items():
        p, name = key.split("/")
        vs = [_pct(r, b) for b in ("noaug", "noise")]
        lines.append("| " + " | ".join([p, name, str(r["n"])] + [f"{r['mean_mm'][k - 1]:.1f}" for k in cols] + vs)
                     + " |")
    return "\n".join(lines) + "\n"


def plot(cls: str, summary: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from physaug.io.atomic import atomic_write

    preds = sorted({k.split("/")[0] for k in summary})
    fig, axes = plt.subplots(1, len(preds), figsize=(6 * len(preds), 4.5), squeeze=False, sharey=True)
    t = horizons_ms()
    for ax, p in zip(axes[0], preds):
        for key, r in summary.items():
            if key.startswith(p + "/"):
                ax.plot(t, r["mean_mm"], lw=1.4, label=key.split("/")[1])
        ax.set_title(f"{cls}, {p}")
        ax.set_xlabel("prediction horizon (ms)")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("MPJPE (mm)")
    axes[0, -1].legend(fontsize=7)
    fig.tight_layout()
    atomic_write(path, lambda q: fig.savefig(q, dpi=100, format="png"))
    plt.close(fig)


def write_class(s: Settings, cls: str, runs: Sequence[dict], fold_info: dict, cd: ClassData) -> None:
    from physaug.io.atomic import atomic_write_json, atomic_write_text

    out = Path(s.out)
    summ = summarise(runs)
    rows = list(cd.take_rows.values()) + [r for v in cd.ik_phys.values() for _, r in v]
    corrector = {"method": "mpc", "config": mpc_config(s).to_dict(), "reward_thres": s.reward_thres,
                 "takes_and_ik_corrected": len(rows), "kept": int(sum(kept(s, r) for r in rows)),
                 "succeeded": int(sum(bool(r.get("success")) for r in rows)),
                 "simulated_fraction": float(np.mean([r["simulated_frames"] / max(r["frames"], 1) for r in rows]))
                 if rows else None,
                 "residual_forces": sorted({bool(r.get("residual_forces")) for r in rows}),
                 "residual_force_bw_mean": [r["residual_force_bw_mean"] for r in rows
                                            if r.get("residual_force_bw_mean") is not None] or None}
    atomic_write_json(out / f"{cls}.json", {
        "class": cls, "label": CLASSES[cls], "horizons_ms": horizons_ms(), "folds": sorted(fold_info),
        "runs": [{k: r[k] for k in ("fold", "set", "predictor", "seed", "mpjpe_mm", "train_seconds")} for r in runs],
        "summary": summ, "fold_info": fold_info, "corrector": corrector, "git": _git(),
        "settings": portable_settings(s)})
    atomic_write_text(out / f"{cls}.md", markdown(cls, summ, len(fold_info)))
    plot(cls, summ, out / f"{cls}.png")


def summary_lines(folder: str | Path) -> list[str]:
    """The ``name: value`` lines of every ``<class>.json`` in ``folder``."""
    lines = []
    for cls in CLASSES:
        p = Path(folder) / f"{cls}.json"
        if not p.is_file():
            continue
        d = json.loads(p.read_text())
        lines.append(f"{cls}_folds: {len(d['folds'])}")
        for key, r in d["summary"].items():
            pred, name = key.split("/")
            pre = f"{cls}_{pred}_{name}"
            lines.append(f"{pre}_400ms_mm: {r['mm_400']:.2f}")
            for b in ("noaug", "noise"):
                if f"vs_{b}_pct" in r and name != b:
                    lines.append(f"{pre}_vs_{b}_pct: {r[f'vs_{b}_pct']:.2f}")
            if "vs_noaug_se_pct" in r and name != "noaug":
                lines.append(f"{pre}_vs_noaug_se_pct: {r['vs_noaug_se_pct']:.2f}")
    return lines


def estimate(t: TrainSettings, predictors: Sequence[str], jobs: int, dim: int = 84, seconds: float = 3.0
             ) -> list[str]:
    """``name: value`` lines: each predictor's optimiser steps per second (one thread, ``t``'s sizes and batch,
    random windows of ``dim`` coordinates), its seconds per run of ``t.steps`` steps, and the hours of kick's
    matrix (14 sets x 5 folds x 3 seeds x the predictors) on ``jobs`` cores."""
    import torch

    torch.set_num_threads(1)
    w = np.random.default_rng(0).standard_normal((4096, WINDOW, dim)).astype(np.float32) * 0.1
    out, total = [], 0.0
    for kind in predictors:
        torch.manual_seed(0)
        model = build_model(kind, dim, t)
        opt = torch.optim.Adam(model.parameters(), lr=t.lr)
        n, t0 = 0, None
        while True:
            x = torch.from_numpy(w[np.random.default_rng(n).integers(0, len(w), t.batch)])
            loss = (model(x[:, :N_OBS]) - x[:, N_OBS:]).pow(2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            n += 1
            if n == 3:
                t0 = time.perf_counter()
            elif n > 3 and time.perf_counter() - t0 > seconds:
                break
        rate = (n - 3) / (time.perf_counter() - t0)
        total += t.steps / rate
        out += [f"steps_per_s_{kind}: {rate:.2f}", f"seconds_per_run_{kind}: {t.steps / rate:.1f}"]
    runs = len(SETS) * len(ACTORS) * 3
    out.append(f"kick_matrix_runs: {runs * len(predictors)}")
    out.append(f"kick_matrix_training_hours_on_{jobs}_cores: {runs * total / 3600 / max(jobs, 1):.2f}")
    return out


# ---------------------------------------------------------------------------
def parse_mpc(spec: str) -> dict[str, Any]:
    """``"samples=8,fallback=null"`` -> ``{"samples": 8, "fallback": None}``, checked against MPCConfig."""
    from physaug.errors import ValidationError
    from physaug.correction import MPCConfig

    out: dict[str, Any] = {}
    for item in _csv(spec):
        k, eq, v = item.partition("=")
        if not eq:
            raise ValidationError(f"--mpc: {item!r} is not KEY=VALUE")
        try:
            out[k.strip()] = json.loads(v)
        except json.JSONDecodeError:
            raise ValidationError(f"--mpc: the value of {k!r} is not JSON: {v!r}") from None
    try:
        MPCConfig(**out).validate()
    except TypeError as e:
        raise ValidationError(f"--mpc: {e}") from None
    return out


def _csv(v: str) -> tuple[str, ...]:
    return tuple(x.strip() for x in v.split(",") if x.strip())


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="one class, one fold, one seed, tiny volumes and models")
    ap.add_argument("--summary", metavar="DIR", help="print the name: value lines of DIR's results and stop")
    ap.add_argument("--out", help="results folder (default results/prediction_motionaug; --quick: out/...)")
    ap.add_argument("--cache", help="augmented motions and corrections (default out/prediction_motionaug_cache)")
    ap.add_argument("--data", default=str(shared_data_dir()), help="the shared data folder (holds hdm05/cut)")
    ap.add_argument("--classes", default="kick", help=f"comma-separated from {', '.join(CLASSES)}")
    ap.add_argument("--folds", default=",".join(ACTORS), help="held-out actors")
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--predictors", default="gru,gcn", help=f"from {', '.join(PREDICTORS)}")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--steps", type=int, help="optimiser steps per run (default 600)")
    ap.add_argument("--ik-per-take", type=int)
    ap.add_argument("--vae-per-fold", type=int)
    ap.add_argument("--reward-thres", type=float, default=0.7)
    ap.add_argument("--mpc", default="", metavar="K=V,...",
                    help="MPCConfig overrides, values as JSON (e.g. samples=8,horizon=4,retries=0,fallback=null)")
    ap.add_argument("--jobs", type=int, default=1, help="processes for the physics corrections and the runs")
    ap.add_argument("--estimate", action="store_true",
                    help="time each predictor's training step and print the seconds per run and kick's hours")
    a = ap.parse_args(argv)
    if a.summary:
        lines = summary_lines(a.summary)
        if not lines:
            print(f"no results in {a.summary}", file=sys.stderr)
            return 1
        print("\n".join(lines))
        return 0
    from physaug.errors import ValidationError

    bad = [c for c in _csv(a.classes) if c not in CLASSES] + [x for x in _csv(a.sets) if x not in SETS] + \
        [p for p in _csv(a.predictors) if p not in PREDICTORS] + [f for f in _csv(a.folds) if f not in ACTORS]
    if bad:
        raise ValidationError(f"unknown class, set, predictor or fold: {bad}")
    default_out = "out/prediction_motionaug_quick" if a.quick else "results/prediction_motionaug"
    s = Settings(out=a.out or str(ROOT / default_out),
                 cache=a.cache or str(ROOT / ("out/prediction_motionaug_quick_cache" if a.quick
                                              else "out/prediction_motionaug_cache")),
                 data=a.data, classes=_csv(a.classes), folds=_csv(a.folds), sets=_csv(a.sets),
                 predictors=_csv(a.predictors), seeds=tuple(int(x) for x in _csv(a.seeds)),
                 reward_thres=a.reward_thres, mpc=parse_mpc(a.mpc), jobs=a.jobs, quick=a.quick)
    if a.quick:
        s = quick_settings(s)
    vol = s.volumes
    if a.ik_per_take is not None:
        vol = replace(vol, ik_per_take=a.ik_per_take)
    if a.vae_per_fold is not None:
        vol = replace(vol, vae_per_fold=a.vae_per_fold)
    s = replace(s, volumes=vol, train=replace(s.train, steps=a.steps) if a.steps else s.train)
    if a.estimate:
        print("\n".join(estimate(s.train, s.predictors, max(1, s.jobs), seconds=1.0 if s.quick else 3.0)))
        return 0
    if not (Path(s.data) / "hdm05" / "cut").is_dir():
        print(f"skipped_no_data: {s.data}")
        return 0
    t0 = time.perf_counter()
    n = 0
    train_s = 0.0
    for cls in s.classes:
        runs = run_class(s, cls)
        n += len(runs)
        train_s += sum(r["train_seconds"] for r in runs)
    from physaug.io.atomic import atomic_write_json

    atomic_write_json(Path(s.out) / "config.json", {"settings": portable_settings(s),
                                                    "mpc": mpc_config(s).to_dict(), "git": _git(),
                                                    "cpu_count": os.cpu_count()})
    print("\n".join(summary_lines(s.out)))
    print(f"runs: {n}")
    print(f"seconds_per_run: {train_s / max(n, 1):.2f}")
    print(f"seconds_total: {time.perf_counter() - t0:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
