"""Make and score the small trained models that ship with physaug (``models/``, package data ``physaug/models``)
and that ``configs/demo.toml`` uses: a CVAE (fast preset) and an action recogniser for the demo's two classes,
kickLFront1Reps and grabHighR, trained on the HDM05 cut clips of actors bd, bk, dg and mm (actor tr, the
held-out actor of the demo and of the prediction benchmark, is used only to score them).

Prints ``name: value`` lines:
  clips                                 training clips
  recogniser_train_accuracy             on its training clips
  recogniser_heldout_accuracy           on actor tr's clips of the two classes (never trained on)
  cvae_recognised_<class>               share of 20 CVAE motions of the class the recogniser assigns to it
                                        (from the prior; ``_near``: sampled near the class's training takes)
  kick_foot_peak_m_<set>                median over a set's kicks of the highest foot point's peak height
                                        above the motion's own floor (m): the training kicks, 20 CVAE kicks
                                        from the prior, 20 sampled near the training kicks
  kick_lifting_<set>                    share of the set's kicks whose peak is at least half the training
                                        kicks' median (a kick that kicks; a standing figure stays below)
Usage: python benchmarks/demo_models.py [--data DIR] [--out DIR] [--score-only]
(defaults: ``$PHYSAUG_SHARED/hdm05/cut``, ``models/``). Same data and seed, same models on one host.
"""
from __future__ import annotations

import argparse
import shutil
from pathlib import Path

HERE = Path(__file__).resolve().parents[1] / "models"
CLASSES = ["kickLFront1Reps", "grabHighR"]
HELDOUT = "tr"
SEED = 0


def main() -> None:
    from physaug.io.datasets import shared_data_dir

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, help="HDM05 cut folder (default: $PHYSAUG_SHARED/hdm05/cut)")
    ap.add_argument("--out", type=Path, default=HERE)
    ap.add_argument("--score-only", action="store_true", help="score the models in --out, train nothing")
    args = ap.parse_args()
    data = args.data or shared_data_dir() / "hdm05" / "cut"

    from physaug.augment.cvae.train import load_config, train
    from physaug.evaluate.recognition import RecogniserConfig, train_recogniser
    from physaug.io import load_motion
    from physaug.io.datasets import scan

    clips = [c for c in scan(data, classes=CLASSES) if c.label and c.actor != HELDOUT]
    print(f"clips: {len(clips)}")
    if not args.score_only:
        work = args.out / "_cvae_training"
        model = train(clips, CLASSES, load_config("fast", seed=SEED, threads=1), work, progress=False)
        shutil.copyfile(model, args.out / "demo_cvae.pt")
        shutil.rmtree(work)
        motions = [load_motion(c.path) for c in clips]
        rec = train_recogniser(motions, [c.label for c in clips], CLASSES, RecogniserConfig(epochs=60, seed=SEED),
                               progress=False)
        rec.save(args.out / "demo_recogniser.pt")
    score(data, args.out)


def score(data: Path, folder: Path) -> None:
    import numpy as np

    from physaug.augment.cvae.sample import generate, generate_near, load_model
    from physaug.evaluate.recognition import Recogniser
    from physaug.io import load_motion
    from physaug.io.datasets import scan

    rec = Recogniser.load(folder / "demo_recogniser.pt")
    print(f"recogniser_train_accuracy: {rec.train_accuracy:.3f}")
    held = [c for c in scan(data, classes=CLASSES) if c.label and c.actor == HELDOUT]
    probs, _ = rec.predict([load_motion(c.path) for c in held])
    truth = np.array([rec.classes.index(c.label) for c in held])
    print(f"recogniser_heldout_accuracy: {float(np.mean(probs.argmax(1) == truth)):.3f} ({len(held)} clips)")
    bundle = load_model(folder / "demo_cvae.pt")
    train = [c for c in scan(data, classes=CLASSES) if c.label and c.actor != HELDOUT]
    sets = {}
    for label in CLASSES:
        takes = [load_motion(c.path) for c in train if c.label == label]
        prior = generate(bundle, label, 20, seed=SEED)
        near = generate_near(bundle, takes, [label] * len(takes), 20, seed=SEED)
        for name, ms in (("", prior), ("_near", near)):
            p, _ = rec.predict(ms)
            print(f"cvae_recognised_{label}{name}: {float(np.mean(p.argmax(1) == rec.classes.index(label))):.3f}")
        if label.startswith("kick"):
            sets = {"training": takes, "prior": prior, "near": near}
    peaks = {k: np.array([foot_peak(m) for m in ms]) for k, ms in sets.items()}
    half = 0.5 * float(np.median(peaks["training"]))
    for k, v in peaks.items():
        print(f"kick_foot_peak_m_{k}: {float(np.median(v)):.3f}")
        print(f"kick_lifting_{k}: {float(np.mean(v >= half)):.3f}")


def foot_peak(m) -> float:
    """The highest foot point's peak height above the motion's own floor (m)."""
    from physaug.evaluate.plausibility import UP_AXIS, estimate_floor, foot_points

    return float(m.positions()[:, foot_points(m.skeleton), UP_AXIS].max() - estimate_floor(m))


if __name__ == "__main__":
    main()
