"""How far a CVAE's raw output is off the manifold that encoded motions lie on, and whether its
discriminators use that to tell fakes from real windows.

For each trained model folder given (``checkpoint.pt`` and ``model.pt`` inside, e.g. out/exp_cvae/sn_s0
or out/bench_cvae_s15/full), samples 20 prior windows per class (sampling seed 0) and prints, for the
raw decoder output and for real training-actor windows (the HDM05 six-class setting, tr held out):

* ``col1_norm_err_pct``, ``col2_norm_err_pct``: mean |norm - 1| of the two 6-D columns, per cent;
* ``orthogonality_pct``: mean |cos| of the angle between them, per cent;
* ``dof_offset_deg``: mean angle that the dof projection removes from the joints with 1-2 dofs;
* with discriminators in the checkpoint: the mean D(x) (sigmoid) of each discriminator on real windows,
  on the raw prior samples and on the same samples projected (``augment.cvae.manifold``). A model trained
  with ``adv_project`` saw only projected fakes.

Usage: python benchmarks/cvae_manifold.py DIR [DIR ...] [--data DIR]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "src"))


def cues(features: np.ndarray, spec, skeleton) -> dict[str, float]:
    """The four manifold figures of de-normalised windows ``[N, T, F]``."""
    from physaug.augment.cvae.representation import decode, dof_projection_error

    d6 = features[..., 4:].reshape(*features.shape[:-1], spec.n_joints, 6)
    a1, a2 = d6[..., :3], d6[..., 3:]
    n1, n2 = np.linalg.norm(a1, axis=-1), np.linalg.norm(a2, axis=-1)
    cos = np.abs((a1 * a2).sum(-1) / (n1 * n2))
    dof = [dof_projection_error(skeleton, decode(f, spec, skeleton, project_dofs=False).rotations)["mean"]
           for f in features]
    return {"col1_norm_err_pct": float(np.mean(np.abs(n1 - 1)) * 100),
            "col2_norm_err_pct": float(np.mean(np.abs(n2 - 1)) * 100),
            "orthogonality_pct": float(np.mean(cos) * 100), "dof_offset_deg": float(np.degrees(np.mean(dof)))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("models", nargs="+", type=Path)
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "hdm05" / "cut"))
    ap.add_argument("--n", type=int, default=20, help="prior samples per class")
    args = ap.parse_args(argv)

    import torch

    import cvae as B
    from physaug.augment.cvae.manifold import FeatureProjector
    from physaug.augment.cvae.representation import Normalizer, ReprSpec, crop_or_pad, encode
    from physaug.augment.cvae.sample import load_model, sample_features
    from physaug.augment.cvae.train import CVAEConfig, build
    from physaug.io import load_motion
    from physaug.io.datasets import leave_one_actor_out, scan

    torch.set_num_threads(1)
    data = Path(args.data)
    if not data.is_dir():
        print(f"cvae_manifold: no data at {data}", file=sys.stderr)
        return 2
    train_c, _ = leave_one_actor_out(scan(data, classes=B.CLASSES), B.HOLDOUT)
    motions = [load_motion(c.path) for c in train_c]  # read once: the same real windows for every model
    real_printed = False
    for folder in args.models:
        ck_path = folder / "checkpoint.pt"
        if not ck_path.is_file():
            print(f"cvae_manifold: no checkpoint.pt in {folder}", file=sys.stderr)
            return 2
        b = load_model(folder / "model.pt")
        ck = torch.load(ck_path, weights_only=False, map_location="cpu")
        spec, norm = ReprSpec.from_dict(ck["spec"]), Normalizer.from_dict(ck["normalizer"])
        labels = torch.tensor([list(ck["classes"]).index(c.label) for c in train_c])
        real = np.stack([crop_or_pad(encode(m, spec), spec.length) for m in motions])
        if not real_printed:
            for k, v in cues(real, spec, motions[0].skeleton).items():
                print(f"real_{k}: {v:.3g}")
            real_printed = True
        raw = np.concatenate([sample_features(b, c, args.n, 0) for c in b.classes])
        name = folder.name if folder.name not in ("full", "no_discriminators") else f"{folder.parent.name}_{folder.name}"
        for k, v in cues(raw, spec, b.reference).items():
            print(f"{name}_{k}: {v:.4f}")
        if ck.get("disc") is None:
            continue
        cfg = CVAEConfig(**{**ck["config"], "betas": tuple(ck["config"]["betas"])})
        cvae, disc, _, _ = build(cfg, spec.n_features, len(ck["classes"]))
        cvae.load_state_dict(ck["cvae"])
        disc.load_state_dict(ck["disc"])
        cvae.eval()
        disc.eval()
        project = FeatureProjector(spec, b.reference, norm)
        x = torch.tensor(norm(real), dtype=torch.float32)
        with torch.no_grad():
            c = cvae.one_hot(labels)
            z = torch.randn((len(labels), cfg.latent), generator=torch.Generator().manual_seed(1))
            fake = cvae.decoder(z, c, spec.length)
            for dname, d in (("seq", disc.seq), ("frame", disc.frame)):
                for what, v in (("real", x), ("raw_fake", fake), ("projected_fake", project(fake))):
                    print(f"{name}_D{dname}_{what}: {float(torch.sigmoid(d(v, c)).mean()):.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
