"""CVAE sampling near samples: latents drawn from the encoder's posterior of training motions (their mean at
scale 0, unit-normal standardised draws at scale 1), decoded as the decoder decodes them, with the source take
recorded; seeded."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

CLASS = "kickLFront1Reps"


@pytest.fixture(scope="module")
def trained(sample_dir, tmp_path_factory):
    from physaug.augment.cvae.sample import load_model
    from physaug.augment.cvae.train import load_config, train
    from physaug.io import load_motion
    from physaug.io.datasets import scan

    clips = scan(sample_dir / "hdm05", classes=[CLASS])
    path = train(clips, [CLASS], load_config("tiny"), tmp_path_factory.mktemp("cvae"), progress=False)
    return load_model(path), [load_motion(c.path) for c in clips]


def test_latents_near_are_posterior_draws(trained):
    from physaug.augment.cvae.sample import latents_near

    b, ms = trained
    labels = [CLASS] * len(ms)
    at_mean = latents_near(b, ms, labels, 7, seed=0, scale=0.0)
    np.testing.assert_array_equal(at_mean.source, np.arange(7) % len(ms))
    np.testing.assert_allclose(at_mean.z, at_mean.mu[at_mean.source])
    lat = latents_near(b, ms, labels, 3000, seed=1)
    std = (lat.z - lat.mu[lat.source]) / lat.sigma[lat.source]  # N(0, I) if drawn from q(z | x, c)
    assert abs(std.mean()) < 0.02 and abs(std.std() - 1.0) < 0.02
    half = latents_near(b, ms, labels, 3000, seed=1, scale=0.5)
    np.testing.assert_allclose(half.z - half.mu[half.source], 0.5 * (lat.z - lat.mu[lat.source]))
    # nearer their source's encoding than prior draws are
    prior = np.random.default_rng(9).standard_normal(half.z.shape)
    near_d = np.linalg.norm(half.z - half.mu[half.source], axis=-1).mean()
    assert near_d < 0.75 * np.linalg.norm(prior - half.mu[half.source], axis=-1).mean()


def test_generate_near_decodes_the_latents_and_records_the_source(trained):
    from physaug.augment.cvae.representation import encode
    from physaug.augment.cvae.sample import generate_near, latents_near

    b, ms = trained
    labels = [CLASS] * len(ms)
    out = generate_near(b, ms, labels, 4, seed=3, scale=0.0)
    stems = [Path(m.source).stem for m in ms]
    assert [m.meta["source_take"] for m in out] == [stems[k % len(ms)] for k in range(4)]
    assert [m.actor for m in out] == [ms[k % len(ms)].actor for k in range(4)]
    assert all(m.label == CLASS and m.n_frames == b.spec.length for m in out)
    lat = latents_near(b, ms, labels, 4, seed=3, scale=0.0)
    with torch.no_grad():  # the oracle: the decoder run on the encodings' means directly
        y = b.cvae.one_hot(torch.zeros(4, dtype=torch.long))
        want = b.normalizer.inverse(b.cvae.decoder(torch.from_numpy(lat.z).float(), y, b.spec.length).double().numpy())
    got = np.stack([encode(m, b.spec) for m in out])
    np.testing.assert_allclose(got[:, :, 3:4], want[:, :, 3:4], atol=1e-6)  # root height, read back exactly
    again = generate_near(b, ms, labels, 4, seed=3)
    other = generate_near(b, ms, labels, 4, seed=4)
    same = generate_near(b, ms, labels, 4, seed=3)
    assert all(np.array_equal(a.rotations, c.rotations) for a, c in zip(again, same))
    assert not np.allclose(again[0].rotations, other[0].rotations)


def test_bad_input_is_one_clear_error(trained):
    from physaug.augment.cvae.sample import latents_near
    from physaug.errors import ValidationError

    b, ms = trained
    with pytest.raises(ValidationError, match="not ones the model was trained on"):
        latents_near(b, ms[:1], ["walk"], 2, seed=0)
    with pytest.raises(ValidationError, match="labels"):
        latents_near(b, ms, [CLASS], 2, seed=0)
