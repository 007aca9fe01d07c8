"""CVAE augmentation on HDM05, judged by an action recogniser (Action2Motion / ACTOR protocol).

Setting: the six MotionAug classes in ../shared/data, train on actors bd, bk, dg, mm, hold out tr.

1. train the CVAE (preset ``fast`` unless ``--preset``) and the ablation without discriminators,
   on the same data, epochs and seed (both resume from their checkpoints in ``--out``);
2. generate ``--n`` motions per class from each (default 300; class ``k`` with sampling seed ``k``), decoded onto the
   reference skeleton (bd);
3. IK-augmented motions too (``--n-ik`` per class, default 50), when ``physaug.augment.ik`` offers a generator (else
   the row is pending);
4. train the GRU recogniser on real clips of the training actors; score real held-out clips and
   every generated set: recognition accuracy, FID (vs real training-actor clips; ``fid_heldout_*``:
   vs the held-out actor's real clips, ACTOR's FID_test), diversity, multimodality, and ``fid_*_sampling_se``: the
   FID's standard error from the sampling of the generated motions (``recognition.fid_sampling_se``, a bootstrap
   within each class).

Why 300 motions per class, not 50: with 50, one model's FID moves by 0.89 (standard deviation) between draws of its
motions alone, as much as it moves between training seeds; 300 cut that spread (docs/cvae.md).

``--seeds 0 1 ...``: also train full and ablation with each further training seed (in
``--out/seed<k>/``) and print ``fid_full_mean`` / ``fid_no_discriminators_mean`` (and the accuracies)
over all seeds, with per-seed lines, and the paired comparison the aim asks for:
``fid_full_minus_no_discriminators_mean`` / ``_se`` and ``fid_full_lower_seeds``.

``--set KEY=VALUE ...`` (JSON values, e.g. ``w_adv_seq=0.0``): settings on top of the preset, for both models (the
ablation ignores the discriminators' own). ``--train-only``: train the models and stop, scoring nothing; with
``--worker I/N`` this process trains only every N-th seed of ``--seeds`` from the I-th (I = 0 .. N-1), into the
same folders a full run uses, so that N processes with the same ``--seeds`` train side by side (one thread each:
``OMP_NUM_THREADS=1``) and a last run without ``--train-only`` loads every model and scores them.

Prints ``name: value`` lines. ``--quick``: the tiny preset, 2 epochs, 4 motions per class (a smoke
run; its numbers mean nothing). ``--gif``: also draw generated motions of two classes.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from physaug.io.datasets import shared_data_dir

ROOT = Path(__file__).resolve().parents[1]
CLASSES = ["kickLFront1Reps", "jogLeftCircle4StepsRstart", "sneak2StepsLStart", "grabHighR", "depositFloorR",
           "throwBasketball"]
TRAIN_ACTORS = ["bd", "bk", "dg", "mm"]
HOLDOUT = "tr"


def ik_set(train_clips, classes, n_per_class, seed):
    """IK-augmented motions (physaug.augment.ik) of every class that has a spec in configs/ik/:
    ``n_per_class`` per class, spread evenly over the class's training clips."""
    try:
        from physaug.augment.ik import augment, load_spec
    except Exception as e:  # noqa: BLE001
        return None, f"physaug.augment.ik not importable ({e})"
    from physaug.io import load_motion

    ms, ls, missing = [], [], []
    for c in classes:
        spec_path = ROOT / "configs" / "ik" / f"hdm05_{c}.toml"
        if not spec_path.is_file():
            missing.append(c)
            continue
        spec = load_spec(spec_path)
        src = [x for x in train_clips if x.label == c]
        per = -(-n_per_class // len(src))
        got = []
        for k, clip in enumerate(src):
            got += [r.motion for r in augment(load_motion(clip.path), spec, per, seed=seed, stream=k)]
        ms += got[:n_per_class]
        ls += [c] * len(got[:n_per_class])
    note = "evaluated" + (f"; no IK spec for {missing}" if missing else "")
    return ((ms, ls) if ms else None), note


def generated_set(bundle, n_per_class: int):
    """``(motions, labels)``: ``n_per_class`` samples of every class, class ``k`` with sampling seed ``k``."""
    from physaug.augment.cvae.sample import generate

    ms, ls = [], []
    for k, c in enumerate(CLASSES):
        g = generate(bundle, c, n_per_class, seed=k)
        ms += g
        ls += [c] * len(g)
    return ms, ls


def parse_worker(text: str, seeds) -> list[int]:
    """``"I/N"`` -> the seeds worker I of N trains: ``seeds[I::N]``."""
    from physaug.errors import ValidationError

    i, sep, n = text.partition("/")
    try:
        i, n = int(i), int(n)
    except ValueError:
        i, n = -1, 0
    if not sep or n < 1 or not 0 <= i < n:
        raise ValidationError(f"--worker {text!r} is not I/N with 0 <= I < N")
    return list(seeds)[i::n]


def main(argv=None) -> int:
    from physaug.errors import ValidationError

    try:
        return _main(argv)
    except ValidationError as e:  # a checkpoint of other settings in --out, bad data...: one line, not a traceback
        print(f"cvae benchmark: {e}", file=sys.stderr)
        return 2


def _main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--data", default=str(shared_data_dir() / "hdm05" / "cut"))
    ap.add_argument("--out", default=str(ROOT / "out" / "bench_cvae_proj"))
    ap.add_argument("--preset", default=None)
    ap.add_argument("--epochs", type=int)
    ap.add_argument("--n", type=int, default=None, help="generated motions per class (default 300)")
    ap.add_argument("--n-ik", type=int, default=None, help="IK-augmented motions per class (default 50)")
    ap.add_argument("--recogniser-epochs", type=int, default=None)
    ap.add_argument("--gif", action="store_true")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0],
                    help="training seeds of full and ablation (the first gives the headline lines)")
    ap.add_argument("--set", nargs="+", default=[], metavar="KEY=VALUE",
                    help="settings on top of the preset, JSON values (strings need quotes)")
    ap.add_argument("--train-only", action="store_true", help="train the models, score nothing")
    ap.add_argument("--worker", default=None, metavar="I/N",
                    help="with --train-only: train every N-th seed of --seeds from the I-th")
    args = ap.parse_args(argv)

    import numpy as np

    from physaug.augment.cvae.representation import dof_projection_error
    from physaug.augment.cvae.sample import load_model
    from physaug.augment.cvae.train import load_config, train
    from physaug.evaluate.recognition import RecogniserConfig, evaluate_generation
    from physaug.io.atomic import atomic_write_json
    from physaug.io.datasets import leave_one_actor_out, scan

    from physaug.commands import parse_key_values
    from physaug.errors import ValidationError

    data = Path(args.data)
    if not data.is_dir():
        print(f"cvae benchmark: no data at {data}", file=sys.stderr)
        return 2
    overrides = parse_key_values(args.set, "--set", bare_words=False)
    part = parse_worker(args.worker, args.seeds) if args.worker else list(args.seeds)
    if args.worker and not args.train_only:
        raise ValidationError("--worker needs --train-only (the scoring run takes every seed)")
    preset = args.preset or ("tiny" if args.quick else "fast")
    base_cfg = load_config(preset, **overrides)  # refuses unknown settings before anything is trained
    out = Path(args.out + ("_quick" if args.quick else ""))
    epochs = args.epochs or (2 if args.quick else None)
    n = args.n or (4 if args.quick else 300)
    n_ik = args.n_ik or (4 if args.quick else 50)
    rec_cfg = RecogniserConfig(epochs=args.recogniser_epochs or (2 if args.quick else 12),
                               length=base_cfg.length)
    clips = scan(data, classes=CLASSES)
    train_c, test_c = leave_one_actor_out(clips, HOLDOUT)
    assert sorted({c.actor for c in train_c}) == TRAIN_ACTORS, sorted({c.actor for c in train_c})

    def cfg_for(k: int, disc: bool):
        """The preset, then --set, then --epochs (if given), the model's discriminators flag and seed."""
        return load_config(preset, **{**overrides, **({"epochs": epochs} if epochs else {}),
                                      "discriminators": disc, "seed": k})

    def fit(k: int, name: str, disc: bool):
        """Train (or resume, or load) one model of seed ``k`` in the folder a scoring run reads."""
        where = out / name if k == args.seeds[0] else out / f"seed{k}" / name
        return load_model(train(train_c, CLASSES, cfg_for(k, disc), where, progress=not args.quick))

    if args.train_only:
        for k in part:
            for name, disc in (("full", True), ("no_discriminators", False)):
                b = fit(k, name, disc)
                print(f"trained_seed{k}_{name}_minutes: {b.seconds / 60:.4f}", flush=True)
        return 0

    models, minutes = {}, {}
    seed0, more = args.seeds[0], args.seeds[1:]
    for name, disc in (("full", True), ("no_discriminators", False)):
        t0 = time.perf_counter()
        b = fit(seed0, name, disc)
        models[name] = b
        minutes[name] = b.seconds / 60.0
        print(f"# trained {name}: {b.epoch} epochs, {b.seconds / 60:.1f} min of training "
              f"({(time.perf_counter() - t0) / 60:.1f} min this call)", file=sys.stderr)

    sets, proj = {}, {}
    for name, b in models.items():
        ms, ls = generated_set(b, n)
        # the dof projection that decoding made (knees, feet, wrists...): measured on the raw decode
        from physaug.augment.cvae.representation import decode
        from physaug.augment.cvae.sample import sample_features

        raw = [decode(f, b.spec, b.reference, project_dofs=False) for f in sample_features(b, CLASSES[0], 8, 0)]
        proj[name] = dof_projection_error(b.reference, np.concatenate([m.rotations for m in raw]))
        sets["generated" if name == "full" else name] = (ms, ls)
    for k in more:  # further training seeds: the same protocol, scored beside the headline sets
        for name, disc in (("full", True), ("no_discriminators", False)):
            sets[f"seed{k}_{name}"] = generated_set(fit(k, name, disc), n)
    ik, ik_note = ik_set(train_c, CLASSES, n_ik, 0)
    if ik is not None:
        sets["ik"] = ik
        ik_classes = set(ik[1])
        ms, ls = sets["generated"]
        sets["generated_ik_classes"] = ([m for m, l in zip(ms, ls) if l in ik_classes],
                                        [l for l in ls if l in ik_classes])

    res = evaluate_generation(data, CLASSES, HOLDOUT, sets, recogniser=out / "recogniser.pt", cfg=rec_cfg,
                              out=out, progress=not args.quick)
    g, a = res["generated"], res["no_discriminators"]
    lines = {
        "recog_acc_real_train": res["real_train"]["accuracy"],
        "recog_acc_real_heldout": res["real_heldout"]["accuracy"],
        "recog_acc_generated": g["accuracy"],
        "recog_acc_no_discriminators": a["accuracy"],
        "fid_real_heldout": res["real_heldout"]["fid"],
        "fid_full": g["fid"],
        "fid_no_discriminators": a["fid"],
        "fid_full_sampling_se": g["fid_se"],
        "fid_no_discriminators_sampling_se": a["fid_se"],
        "fid_heldout_real_train": res["real_train"]["fid_heldout"],
        "fid_heldout_full": g["fid_heldout"],
        "fid_heldout_no_discriminators": a["fid_heldout"],
        "diversity_real_train": res["real_train"]["diversity"],
        "diversity": g["diversity"],
        "diversity_no_discriminators": a["diversity"],
        "multimodality_real_train": res["real_train"]["multimodality"],
        "multimodality": g["multimodality"],
        "multimodality_no_discriminators": a["multimodality"],
        "dof_projection_mean_deg": float(np.degrees(proj["full"]["mean"])),
        "train_minutes": minutes["full"],
        "train_minutes_no_discriminators": minutes["no_discriminators"],
        "epochs": models["full"].epoch,
        "generated_per_class": n,
        "ik_per_class": n_ik,
    }
    if more:
        for name, key in (("full", "generated"), ("no_discriminators", "no_discriminators")):
            runs = [res[key]] + [res[f"seed{k}_{name}"] for k in more]
            for k, r in zip(args.seeds, runs):
                lines[f"fid_{name}_seed{k}"] = r["fid"]
                lines[f"fid_{name}_seed{k}_sampling_se"] = r["fid_se"]
                lines[f"recog_acc_{name}_seed{k}"] = r["accuracy"]
            lines[f"fid_{name}_mean"] = float(np.mean([r["fid"] for r in runs]))
            lines[f"recog_acc_{name}_mean"] = float(np.mean([r["accuracy"] for r in runs]))
            lines[f"multimodality_{name}_mean"] = float(np.mean([r["multimodality"] for r in runs]))
        # the paired comparison the aim asks for: per training seed, full minus ablation
        diff = np.array([lines[f"fid_full_seed{k}"] - lines[f"fid_no_discriminators_seed{k}"] for k in args.seeds])
        lines["fid_full_minus_no_discriminators_mean"] = float(diff.mean())
        lines["fid_full_minus_no_discriminators_se"] = float(diff.std(ddof=1) / np.sqrt(len(diff)))
        lines["fid_full_lower_seeds"] = int(np.sum(diff < 0))
        lines["seeds"] = len(args.seeds)
    if "ik" in res:
        gi = res["generated_ik_classes"]
        lines.update({"ik_classes": len(res["ik"]["classes"]),
                      "recog_acc_ik": res["ik"]["accuracy"], "fid_ik": res["ik"]["fid"],
                      "fid_heldout_ik": res["ik"]["fid_heldout"],
                      "diversity_ik": res["ik"]["diversity"], "multimodality_ik": res["ik"]["multimodality"],
                      "recog_acc_generated_ik_classes": gi["accuracy"], "fid_full_ik_classes": gi["fid"],
                      "diversity_ik_classes": gi["diversity"]})
    else:
        print(f"# ik: pending ({ik_note})", file=sys.stderr)
    for k, v in lines.items():
        print(f"{k}: {v:.4f}" if isinstance(v, float) else f"{k}: {v}")
    atomic_write_json(out / "benchmark.json", {"lines": lines, "ik": ik_note,
                                               "preset": preset, "set": overrides,
                                               "confusion_generated": g["confusion"],
                                               "confusion_no_discriminators": a["confusion"],
                                               "confusion_real_heldout": res["real_heldout"]["confusion"],
                                               "classes": CLASSES})
    if args.gif:
        draw_gif(models, out, train_c)
    return 0


def draw_gif(models, out: Path, train_clips) -> list[Path]:
    """Per class (kick, basketball throw): a real training clip (green), three samples of the full
    model (blue) and one of the model without discriminators (orange), side by side; a GIF and a
    contact sheet (PNG) each."""
    from physaug.augment.cvae.sample import generate
    from physaug.io import load_motion

    try:
        from physaug.viz import contact_sheet, save_animation
        from physaug.viz.render import GENERATED, ORIGINAL
    except ImportError:
        print("# gif: physaug.viz not available", file=sys.stderr)
        return []
    written = []
    for c in ("kickLFront1Reps", "throwBasketball"):
        real = load_motion(next(x.path for x in train_clips if x.label == c and x.actor == "bd"))
        full = generate(models["full"], c, 3, seed=100)
        abl = generate(models["no_discriminators"], c, 1, seed=100)
        ms = [real] + full + abl
        labels = ["real (bd)"] + [f"CVAE #{k}" for k in range(3)] + ["no discriminators"]
        colors = [ORIGINAL] + [GENERATED] * 3 + ["#ff7f0e"]
        kw = dict(colors=colors, labels=labels, layout="side", size=(1500, 360), title=c)
        written.append(save_animation(ms, out / f"cvae_{c}.gif", **kw))
        contact_sheet(ms, out / f"cvae_{c}_sheet.png", n_frames=6, cols=1, select="even", colors=colors,
                      labels=labels, layout="side")
    for p in written:
        print(f"# gif: {p}", file=sys.stderr)
    return written


if __name__ == "__main__":
    sys.exit(main())
