"""The whole chain: dataset -> IK and CVAE augmentation -> physics correction -> filters -> export -> report.

``physaug augment --config configs/hdm05.toml`` runs :func:`run`. Every stage
writes into its own folder under ``out`` with a JSONL manifest
(:mod:`physaug.io.manifest`); files are written atomically before their row is
appended, so a run killed at any point (even ``kill -9``) is finished by a
rerun with no duplicate or partial files. Seeds are derived from the config's
``seed`` and each item's name, so the same config gives the same dataset.

Layout of ``out``::

    run.json                 resolved config + versions
    sources.tsv              the source clips (held-out actor excluded)
    ik/<class>/...           IK motions           + ik/manifest.jsonl
    cvae/model/model.pt      the CVAE (trained here unless cvae.model is given)
    cvae/<class>/...         CVAE motions         + cvae/manifest.jsonl
    recogniser.pt            action recogniser on the real training clips
    corrected/{ik,cvae}/...  physics-corrected    + corrected/<stage>/manifest.jsonl (+ curves, report.md)
    corrected/sources/...    the source takes corrected (their bias; with correct.debias)
    debiased/{ik,cvae}/...   corrected motions offset by their source take's bias + debiased/<stage>/manifest.jsonl
    dataset/<class>/...      kept motions, the augmented dataset + dataset/manifest.jsonl
    report/index.html        tables, plots, animated comparisons
"""
from __future__ import annotations

import dataclasses
import logging
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from physaug.errors import ValidationError

log = logging.getLogger("physaug.pipeline")


# ---------------------------------------------------------------------------
# configuration: typed dataclasses; TOML keys = field names; `--set section.key=value` on the CLI
# ---------------------------------------------------------------------------
@dataclass
class DataConfig:
    folder: str = "../shared/data/hdm05/cut"  #: folder of source clips (scanned recursively)
    classes: list[str] = field(default_factory=list)  #: class labels to use (empty: every labelled class)
    heldout: str = "tr"  #: actor whose clips are never used as sources (the prediction test actor)
    max_sources_per_class: int = 0  #: 0 = all sources; else the first N per class (sorted by path)
    fps: float = 120.0  #: frame rate of the exported motions (AMC stores none; HDM05 is 120)


@dataclass
class IKConfig:
    enabled: bool = True
    n_per_source: int = 4  #: IK motions per source clip
    specs: dict[str, str] = field(default_factory=dict)  #: class -> IK spec TOML (classes without one get no IK)


@dataclass
class CVAEStageConfig:
    enabled: bool = True
    model: str = ""  #: an existing model.pt; empty: train one on the sources here
    preset: str = "fast"  #: training preset (configs/cvae/<preset>.toml) or a TOML path
    epochs: int = 0  #: override the preset's epochs (0 = keep)
    n_per_class: int = 20  #: CVAE motions per class
    #: "near": latents drawn near the encodings of the class's source takes (MotionAug's "sampling near
    #: samples"; each motion's row names its source take); "prior": from N(0, I)
    sampling: str = "near"
    near_scale: float = 1.0  #: "near": z = mu + near_scale * sigma * eps of the take's posterior


@dataclass
class CorrectConfig:
    enabled: bool = True
    method: str = "mpc"  #: "mpc" (sampling corrector, no training) or "ppo" (needs policy)
    policy: str = ""  #: PPO checkpoint for method "ppo"
    workers: int = 0  #: local worker processes (0 = automatic)
    ray_address: str = ""  #: spread clips over this Ray cluster ("auto" or host:port); empty: local cores
    options: dict[str, Any] = field(default_factory=dict)  #: extra corrector options (see docs/correct.md)
    #: motion debiasing (MotionAug; physaug.augment.debias): the source takes are corrected too and each corrected
    #: motion is offset by its source take's bias into debiased/<stage>/ ("linear", "nn"), which the dataset then
    #: exports; "none": no debiasing, the dataset exports the corrected motions
    debias: str = "linear"


@dataclass
class FilterConfig:
    require_success: bool = True  #: keep only corrections that did not fall or drift
    min_reward: float = 0.7  #: MotionAug's threshold on the mean per-step reward
    recogniser: bool = True  #: keep only motions the recogniser assigns to their class
    recogniser_epochs: int = 60
    #: an existing recogniser file (physaug.evaluate.recognition.Recogniser.save); empty: train one on the sources
    recogniser_model: str = ""


@dataclass
class ExportConfig:
    format: str = "same"  #: "same" (the sources' format), "amc", "bvh" or "npz"


@dataclass
class ReportConfig:
    enabled: bool = True
    examples: int = 3  #: animated comparisons (original green, generated blue, corrected red)
    fps: float = 30.0


@dataclass
class PipelineConfig:
    seed: int = 0
    out: str = "out/augment"
    data: DataConfig = field(default_factory=DataConfig)
    ik: IKConfig = field(default_factory=IKConfig)
    cvae: CVAEStageConfig = field(default_factory=CVAEStageConfig)
    correct: CorrectConfig = field(default_factory=CorrectConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)
    export: ExportConfig = field(default_factory=ExportConfig)
    report: ReportConfig = field(default_factory=ReportConfig)
    base_dir: str = ""  #: folder relative paths in the config are resolved against (the config's folder)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def path(self, p: str) -> Path:
        """A config path, relative to ``base_dir`` unless absolute."""
        q = Path(p)
        return q if q.is_absolute() or not self.base_dir else Path(self.base_dir) / q


_SECTIONS = {"data": DataConfig, "ik": IKConfig, "cvae": CVAEStageConfig, "correct": CorrectConfig,
             "filter": FilterConfig, "export": ExportConfig, "report": ReportConfig}


def load_config(path: str | Path | None = None, overrides: Mapping[str, Any] | None = None) -> PipelineConfig:
    """Read a pipeline TOML (a path, or a shipped config's name such as ``demo``; see configs/hdm05.toml) and
    apply ``overrides`` (``{"ik.n_per_source": 2}``). Relative paths in a config under a ``configs/`` folder
    are read from the folder above it (the repository root, or the installed package's)."""
    raw: dict[str, Any] = {}
    base = ""
    if path is not None:
        from physaug.io.tomlfile import read_toml
        from physaug.resources import find_config

        p = find_config(path, what="pipeline config")
        raw = read_toml(p, "pipeline config")
        base = str(p.resolve().parent.parent if p.resolve().parent.name == "configs" else p.resolve().parent)
    from physaug.fields import parse_fields

    cfg = PipelineConfig(base_dir=base)
    where = f"{path}" if path is not None else "config"
    top = {}
    for k, v in raw.items():
        if k in _SECTIONS:
            if not isinstance(v, dict):
                raise ValidationError(f"{where}: [{k}] must be a table")
            sec = getattr(cfg, k)
            for kk, vv in parse_fields(type(sec), v, f"{where} [{k}]").items():
                setattr(sec, kk, vv)
        else:
            top[k] = v
    for k, v in parse_fields(PipelineConfig, {k: v for k, v in top.items()}, where).items():
        if k in _SECTIONS:
            raise ValidationError(f"{where}: {k} must be a table")
        setattr(cfg, k, v)
    for dotted, v in (overrides or {}).items():
        # a string is command-line text (--set ik.n_per_source=2): read as JSON where the field is not a string
        s, _, kk = dotted.rpartition(".")
        if s and s not in _SECTIONS:
            raise ValidationError(f"--set {dotted}: unknown section {s!r} (known: {', '.join(_SECTIONS)})")
        target = getattr(cfg, s) if s else cfg
        if not s and kk in _SECTIONS:
            raise ValidationError(f"--set {dotted}: {kk} is a section; set its keys ({kk}.KEY=VALUE)")
        for key, val in parse_fields(type(target), {kk: v}, f"--set {dotted}", text=True).items():
            setattr(target, key, val)
    if cfg.correct.method not in ("mpc", "ppo"):
        raise ValidationError(f"correct.method must be 'mpc' or 'ppo', got {cfg.correct.method!r}")
    if cfg.export.format not in ("same", "amc", "bvh", "npz"):
        raise ValidationError(f"export.format must be same, amc, bvh or npz, got {cfg.export.format!r}")
    from physaug.augment.debias import DEBIASERS

    if cfg.correct.debias not in DEBIASERS:
        raise ValidationError(f"correct.debias must be one of {', '.join(DEBIASERS)}, got {cfg.correct.debias!r}")
    if cfg.cvae.sampling not in ("near", "prior"):
        raise ValidationError(f"cvae.sampling must be 'near' or 'prior', got {cfg.cvae.sampling!r}")
    if not (np.isfinite(cfg.cvae.near_scale) and cfg.cvae.near_scale >= 0):
        raise ValidationError(f"cvae.near_scale must be >= 0, got {cfg.cvae.near_scale!r}")
    return cfg


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------
def _suffix(cfg: PipelineConfig, source_suffix: str) -> str:
    return source_suffix if cfg.export.format == "same" else "." + cfg.export.format


def _load(path: Path):
    from physaug.io import load_motion

    asf = path.with_suffix(".asf")
    return load_motion(path, skeleton=asf if path.suffix.lower() == ".amc" and asf.exists() else None)


def _copy_motion_file(src: Path, dst: Path) -> None:
    """Copy a motion file (and its ASF for AMC), atomically."""
    from physaug.io.atomic import atomic_write

    atomic_write(dst, lambda t: shutil.copyfile(src, t))
    if src.suffix.lower() == ".amc" and src.with_suffix(".asf").exists():
        atomic_write(dst.with_suffix(".asf"), lambda t: shutil.copyfile(src.with_suffix(".asf"), t))


@dataclass
class Context:
    cfg: PipelineConfig
    out: Path
    progress: bool = True
    sources: list = field(default_factory=list)
    classes: list[str] = field(default_factory=list)
    stats: dict[str, Any] = field(default_factory=dict)


# ---------------------------------------------------------------------------
# stages
# ---------------------------------------------------------------------------
def stage_sources(ctx: Context) -> None:
    from physaug.io.datasets import scan, write_table

    cfg = ctx.cfg
    folder = cfg.path(cfg.data.folder)
    clips = scan(folder, classes=cfg.data.classes or None)
    clips = [c for c in clips if c.label]
    if cfg.data.heldout:
        clips = [c for c in clips if c.actor != cfg.data.heldout]
    if cfg.data.max_sources_per_class > 0:
        keep, seen = [], {}
        for c in clips:
            if seen.get(c.label, 0) < cfg.data.max_sources_per_class:
                keep.append(c)
                seen[c.label] = seen.get(c.label, 0) + 1
        clips = keep
    if not clips:
        raise ValidationError(f"no labelled source clips in {folder} (classes {cfg.data.classes or 'any'}, "
                              f"held-out actor {cfg.data.heldout!r} excluded)")
    ctx.sources = clips
    ctx.classes = list(cfg.data.classes) or sorted({c.label for c in clips})
    missing = [k for k in ctx.classes if not any(c.label == k for c in clips)]
    if missing:
        raise ValidationError(f"classes {missing} have no source clips in {folder}")
    write_table(clips, ctx.out / "sources.tsv")
    ctx.stats["sources"] = {k: sum(c.label == k for c in clips) for k in ctx.classes}
    log.info("%d source clips in %d classes (held out: %s)", len(clips), len(ctx.classes), cfg.data.heldout or "-")


def stage_ik(ctx: Context) -> None:
    from physaug.augment.ik import load_spec
    from physaug.batch import ik_jobs
    from physaug.io.batch import open_batch, run_jobs

    cfg = ctx.cfg
    specs = {k: load_spec(cfg.path(v)) for k, v in cfg.ik.specs.items() if k in ctx.classes}
    todo_sources = [c for c in ctx.sources if c.label in specs]
    by_path = {str(c.path): c for c in todo_sources}

    def name(src, k):
        c = by_path[src]
        return f"{c.label}/{Path(src).stem}_ik{k:03d}{_suffix(cfg, Path(src).suffix.lower())}"

    jobs = ik_jobs([(str(c.path), cfg.ik.n_per_source) for c in todo_sources], lambda src: specs[by_path[src].label],
                   name, seed=cfg.seed, options={"format": cfg.export.format}, skeleton=None,
                   row_of=lambda src: {"label": by_path[src].label, "actor": by_path[src].actor, "method": "ik"})
    with open_batch(ctx.out / "ik") as batch:
        tally, _ = run_jobs(batch, jobs, progress=ctx.progress, desc="ik", log=log)
    ctx.stats["ik"] = {"written": tally.succeeded, "failed": tally.rejected + tally.failed}


def stage_cvae(ctx: Context) -> None:
    from physaug.augment.cvae.sample import load_model
    from physaug.batch import cvae_job
    from physaug.io.batch import open_batch, run_jobs, seed_for

    cfg = ctx.cfg
    root = ctx.out / "cvae"
    if cfg.cvae.model:
        model_path = cfg.path(cfg.cvae.model)
    else:
        from physaug.augment.cvae.train import load_config as cvae_config
        from physaug.augment.cvae.train import train

        model_path = root / "model" / "model.pt"
        if not model_path.exists():
            preset = cfg.cvae.preset
            if preset.endswith(".toml"):
                preset = str(cfg.path(preset))
            over = {"seed": cfg.seed}
            if cfg.cvae.epochs > 0:
                over["epochs"] = cfg.cvae.epochs
            ccfg = cvae_config(preset, **over)
            train(ctx.sources, ctx.classes, ccfg, root / "model", progress=ctx.progress)
    bundle = load_model(model_path)
    suf = _suffix(cfg, Path(ctx.sources[0].path).suffix.lower())
    ref_actor = ctx.sources[0].actor or "xx"
    n = cfg.cvae.n_per_class
    jobs = []
    for label in ctx.classes:
        if label not in bundle.classes:
            log.warning("cvae: model %s has no class %r; skipped", model_path, label)
            continue
        names = [f"{label}/HDM_{ref_actor}_{label}_{k:03d}_{int(cfg.data.fps)}_cvae{suf}" for k in range(n)]
        near = None
        if cfg.cvae.sampling == "near":
            near = [(str(c.path), _load(Path(c.path))) for c in ctx.sources if c.label == label]
            if not near:
                log.warning("cvae: no source take of class %r to sample near; skipped", label)
                continue
        jobs.append(cvae_job(bundle, label, names, seed=seed_for(cfg.seed, label, bits=31), model_path=model_path,
                             fps=cfg.data.fps, options={"format": suf}, near=near, near_scale=cfg.cvae.near_scale,
                             motion=lambda m: m.replace(actor=None, source=str(model_path))))
    with open_batch(root) as batch:
        tally, _ = run_jobs(batch, jobs, progress=ctx.progress, desc="cvae", log=log)
    ctx.stats["cvae"] = {"written": tally.succeeded, "model": str(model_path)}


def _recogniser(ctx: Context):
    from physaug.evaluate.recognition import Recogniser, RecogniserConfig, train_recogniser

    if ctx.cfg.filter.recogniser_model:
        given = ctx.cfg.path(ctx.cfg.filter.recogniser_model)
        rec = Recogniser.load(given)
        missing = sorted(set(ctx.classes) - set(rec.classes))
        if missing:
            raise ValidationError(f"filter.recogniser_model {given}: it does not know the classes {missing} "
                                  f"(it knows {rec.classes})")
        return rec
    path = ctx.out / "recogniser.pt"
    if path.exists():
        return Recogniser.load(path)
    motions = [_load(Path(c.path)) for c in ctx.sources]
    rec = train_recogniser(motions, [c.label for c in ctx.sources], ctx.classes,
                           RecogniserConfig(epochs=ctx.cfg.filter.recogniser_epochs, seed=ctx.cfg.seed),
                           progress=ctx.progress)
    rec.save(path)
    return rec


def _generated(ctx: Context) -> list[tuple[str, Path, dict]]:
    """``(stage, path, manifest row)`` of every generated motion (IK, then CVAE)."""
    from physaug.io.manifest import read_manifest

    items = []
    for stage in ("ik", "cvae"):
        for r in read_manifest(ctx.out / stage / "manifest.jsonl"):
            if r.get("status", "ok") == "ok" and r.get("output"):
                items.append((stage, ctx.out / stage / r["output"], r))
    return items


def _generated_rows(ctx: Context) -> dict[str, dict]:
    """The manifest row of every generated motion by its path (the ``source`` of its correction's row)."""
    return {str(p): r for _, p, r in _generated(ctx)}


def stage_correct(ctx: Context) -> None:
    """Correct every generated motion by physics (``corrected/<stage>/``, one file and manifest row each)."""
    from physaug.io.manifest import read_manifest

    cfg = ctx.cfg
    if cfg.correct.method == "ppo" and not cfg.correct.policy:
        raise ValidationError("correct.method = 'ppo' needs correct.policy (a checkpoint from physaug train-policy)")
    items = _generated(ctx)
    total = ok = 0
    for stage in ("ik", "cvae"):
        files = [p for s, p, _ in items if s == stage]
        if not files:
            continue
        out = ctx.out / "corrected" / stage
        _correct_files(cfg, files, out, ctx.progress)
        rows = read_manifest(out / "manifest.jsonl")
        total += len(rows)
        ok += sum(bool(r.get("success")) for r in rows)
    ctx.stats["corrected"] = {"total": total, "success": ok}


def _source_take(stage: str, row: Mapping[str, Any]) -> str | None:
    """The stem of the real take a generated motion was made from: an IK motion's source file, the take a CVAE
    motion was sampled near (None for a motion from the prior)."""
    if stage == "ik":
        return Path(str(row["source"])).stem if row.get("source") else None
    return row.get("source_take")


def stage_debias(ctx: Context) -> None:
    """Motion debiasing: correct the source takes (``corrected/sources/``), then offset each corrected motion by
    its source take's bias (``correct.debias``, :mod:`physaug.augment.debias`) into ``debiased/<stage>/``."""
    from physaug.augment.debias import Bias, NNDebiasConfig, debias, fit_nn_debiaser
    from physaug.io import save_motion
    from physaug.io.manifest import Manifest, read_manifest

    cfg = ctx.cfg
    method = cfg.correct.debias
    takes_out = ctx.out / "corrected" / "sources"
    files = sorted({Path(c.path) for c in ctx.sources}, key=str)
    _correct_files(cfg, files, takes_out, ctx.progress)
    biases = {}
    for r in read_manifest(takes_out / "manifest.jsonl"):
        if r.get("output") and r.get("status", "ok") == "ok":
            src = Path(str(r["source"]))
            biases[src.stem] = Bias(_load(src), _load(takes_out / r["output"]), src.stem)
    nn = fit_nn_debiaser(list(biases.values()), NNDebiasConfig(seed=cfg.seed)) if method == "nn" and biases else None
    gen = _generated_rows(ctx)
    written = missing = 0
    for stage in ("ik", "cvae"):
        cdir, ddir = ctx.out / "corrected" / stage, ctx.out / "debiased" / stage
        rows = read_manifest(cdir / "manifest.jsonl")
        if not rows:
            continue
        ddir.mkdir(parents=True, exist_ok=True)
        man = Manifest(ddir / "manifest.jsonl", key="output")
        for r in rows:
            if not r.get("output") or r.get("status", "ok") != "ok" or r["output"] in man:
                continue
            take = _source_take(stage, gen.get(str(r.get("source")), {}))
            bias = biases.get(take) if take else None
            if (method == "linear" and bias is None) or (method == "nn" and nn is None):
                log.warning("debias: %s has no bias of its source take (%s); not debiased", r["output"], take)
                man.append({"output": r["output"], "status": "rejected", "why": f"no bias of source take {take}"})
                missing += 1
                continue
            m = debias(_load(cdir / r["output"]), method, bias=bias, debiaser=nn)
            save_motion(m, ddir / r["output"])
            man.append({"output": r["output"], "status": "ok", "corrected": str(cdir / r["output"]),
                        "source_take": take, "debias": method, "success": r.get("success")})
            written += 1
    ctx.stats["debias"] = {"method": method, "takes": len(biases), "written": written, "no_bias": missing}


def _correct_files(cfg: PipelineConfig, files: list[Path], out: Path, progress: bool) -> None:
    from physaug.physics.mpc import MPCConfig
    from physaug.correction.runner import correct_files

    opts = dict(cfg.correct.options)
    mpc_cfg = MPCConfig.from_dict(opts) if opts else MPCConfig()
    kw: dict[str, Any] = {}
    if cfg.correct.method == "ppo":
        kw["policy"] = cfg.correct.policy
    correct_files([str(f) for f in files], out, config=mpc_cfg, seed=cfg.seed, method=cfg.correct.method,
                  workers=max(1, cfg.correct.workers or 1), ray_address=cfg.correct.ray_address or None,
                  progress=progress, **kw)


def stage_filter_export(ctx: Context) -> None:
    """Keep corrected motions that pass the filters; export them with a manifest row each."""
    from physaug.io.manifest import Manifest, read_manifest
    from physaug.physics.assist import ASSIST_KEYS

    import json

    from physaug.io.atomic import atomic_write_json

    cfg = ctx.cfg
    root = ctx.out / "dataset"
    # the filters decide what is in the dataset: if they changed since the last run, rebuild this stage
    fsig = {"filter": dataclasses.asdict(cfg.filter), "format": cfg.export.format, "debias": cfg.correct.debias}
    sig_path = root / "filters.json"
    old = json.loads(sig_path.read_text()) if sig_path.exists() else None
    if (root / "manifest.jsonl").exists() and old != fsig:
        log.info("dataset: the filters changed since the last run; rebuilding dataset/")
        shutil.rmtree(root)
    root.mkdir(parents=True, exist_ok=True)
    atomic_write_json(sig_path, fsig)
    man = Manifest(root / "manifest.jsonl", key="output")
    gen = _generated_rows(ctx)
    rec = None
    use_rec = cfg.filter.recogniser and len(ctx.classes) > 1
    if cfg.filter.recogniser and not use_rec:
        log.info("filter: one class only, the recogniser filter is skipped")
    debiased = cfg.correct.debias != "none"
    for stage in ("ik", "cvae"):
        cdir = ctx.out / "corrected" / stage
        # what is exported: the debiased motion where debiasing is on, else the corrected one
        ddir = ctx.out / "debiased" / stage if debiased else cdir
        dmap = {d["output"]: d for d in read_manifest(ddir / "manifest.jsonl")} if debiased else {}
        for r in read_manifest(cdir / "manifest.jsonl"):
            g = gen.get(str(r.get("source")), {})
            label = g.get("label")
            # dataset/<class>/<file name>: the corrected output's path already starts with its class folder when
            # the stage made several classes; file names are unique within a class (_ikNNN, _cvae suffixes)
            cid = f"{label}/{Path(str(r.get('output') or r.get('source'))).name}"
            if cid in man:
                continue
            why = []
            if r.get("status") != "ok":
                why.append("rejected: " + str(r.get("error")))
            else:
                if cfg.filter.require_success and not r.get("success"):
                    why.append("not success")
                if float(r.get("reward_mean", 0.0)) < cfg.filter.min_reward:
                    why.append(f"reward < {cfg.filter.min_reward}")
                if debiased and not why and dmap.get(r["output"], {}).get("status") != "ok":
                    why.append("not debiased: " + str(dmap.get(r["output"], {}).get("why", "no row")))
            pred = None
            if not why and use_rec:
                if rec is None:
                    rec = _recogniser(ctx)
                p, _ = rec.predict([_load(ddir / r["output"])])
                pred = rec.classes[int(np.argmax(p[0]))]
                if pred != label:
                    why.append(f"recognised as {pred}")
            row = {"output": cid, "label": label, "method": stage, "generated": str(r.get("source")),
                   "source": g.get("source"), "seed": g.get("seed"), "p_key": g.get("p_key"),
                   "reward_mean": r.get("reward_mean"), "success": r.get("success"), "recognised": pred,
                   "mpjpe_m": r.get("mpjpe_m"), "metrics_before": r.get("before"), "metrics_after": r.get("after"),
                   **{k: r.get(k, 0.0) for k in ASSIST_KEYS},  # the correction's root assist (0: none)
                   "kept": not why, "rejected_because": why,
                   "debias": cfg.correct.debias, "source_take": dmap.get(r.get("output"), {}).get("source_take"),
                   "file": str((ddir / r["output"]).relative_to(ctx.out)) if r.get("output") else None}
            if not why:
                _copy_motion_file(ddir / r["output"], root / cid)
            man.append(row)
    reasons: dict[str, int] = {}
    for x in man.rows:
        for w in x.get("rejected_because") or []:
            k = w.split(" as ")[0].split(":")[0]
            reasons[k] = reasons.get(k, 0) + 1
    ctx.stats["dataset"] = {"kept": sum(bool(x.get("kept")) for x in man.rows),
                            "rejected": sum(not x.get("kept") for x in man.rows), "reasons": reasons}


STAGES = ("sources", "ik", "cvae", "correct", "debias", "dataset", "report")


def run(cfg: PipelineConfig, *, progress: bool = True, stop_after: str | None = None) -> Context:
    """Run (or resume) the pipeline; returns the context with per-stage statistics."""
    from physaug.io.batch import FolderLock, make_folder

    out = make_folder(cfg.out)
    with FolderLock(out):  # one run per folder (each stage's folder is locked again by its own batch)
        return _run_stages(cfg, out, progress=progress, stop_after=stop_after)


def _run_stages(cfg: PipelineConfig, out: Path, *, progress: bool, stop_after: str | None) -> Context:
    from physaug.io.manifest import write_run_info

    write_run_info(out, cfg.to_dict())
    ctx = Context(cfg, out, progress)
    steps: list[tuple[str, Callable[[], None]]] = [("sources", lambda: stage_sources(ctx))]
    if cfg.ik.enabled:
        steps.append(("ik", lambda: stage_ik(ctx)))
    if cfg.cvae.enabled:
        steps.append(("cvae", lambda: stage_cvae(ctx)))
    if cfg.correct.enabled:
        steps.append(("correct", lambda: stage_correct(ctx)))
        if cfg.correct.debias != "none":
            steps.append(("debias", lambda: stage_debias(ctx)))
        steps.append(("dataset", lambda: stage_filter_export(ctx)))
    if cfg.report.enabled:
        from physaug.report import write_report

        steps.append(("report", lambda: write_report(ctx)))
    for name, fn in steps:
        log.info("stage %s", name)
        fn()
        if stop_after == name:
            break
    from physaug.io.atomic import atomic_write_json

    atomic_write_json(out / "stats.json", ctx.stats)
    return ctx
