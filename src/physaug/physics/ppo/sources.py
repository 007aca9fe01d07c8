"""Motion sources for PPO training: where each episode's reference comes from.

A source makes reference trajectories on the training humanoid at the control
rate: ``source.sample(n) -> list[ReferenceTrajectory]``.

* :class:`ClipSource`: a fixed set of clips (each call draws ``n`` at random).
* :class:`IKSource`: the IK augmenter with a class spec (the paper's setting):
  every motion is new, from a random source clip and a target drawn from the
  class region; motion ``k`` of the source is seeded ``(seed, k, stream)``.
* :class:`CVAESource`: the CVAE sampler (a trained model from ``physaug train-cvae``).
* :class:`MixedSource`: several sources in turn (``--source ik+cvae``: IK and CVAE motions, half each).

Retargeting costs ~20 ms per motion and IK ~4 ms (measured), so the trainer keeps a
rolling pool of fresh motions (see :class:`MotionPool`) rather than making one per
episode: an episode of a 1.3 s kick lasts <= 40 control steps.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from physaug.errors import ValidationError
from physaug.humanoid.mapping import ReferenceTrajectory, Retargeter
from physaug.io.batch import stream_of


FEET = ("source", "contact")


def _check_feet(feet: str) -> str:
    if feet not in FEET:
        raise ValidationError(f"motion source: reference feet must be one of {list(FEET)}, got {feet!r}")
    return feet


def _retarget(cache: dict, humanoid, motion, fps: float, feet: str = "source") -> ReferenceTrajectory:
    """The humanoid's reference for ``motion`` (``feet``: ``Retargeter.to_reference``'s feet mode)."""
    key = id(motion.skeleton)
    rt = cache.get(key)
    if rt is None:
        rt = cache[key] = (Retargeter(humanoid, motion.skeleton), motion.skeleton)
    return rt[0].to_reference(motion, fps=fps, feet=feet)


class ClipSource:
    """A fixed set of reference clips, drawn uniformly."""

    kind = "clips"

    def __init__(self, refs: Sequence[ReferenceTrajectory], seed: int = 0):
        if not refs:
            raise ValidationError("ClipSource: no clips")
        self.refs = list(refs)
        self.rng = np.random.default_rng(seed)

    @classmethod
    def from_motions(cls, humanoid, motions, fps: float = 30.0, seed: int = 0, feet: str = "source") -> "ClipSource":
        cache: dict = {}
        _check_feet(feet)
        return cls([_retarget(cache, humanoid, m, fps, feet) for m in motions], seed=seed)

    @property
    def feet(self) -> str:
        """The references' feet mode (``Retargeter.to_reference``): "contact" if every clip has it."""
        return "contact" if all((r.meta or {}).get("feet") == "contact" for r in self.refs) else "source"

    def sample(self, n: int) -> list[ReferenceTrajectory]:
        return [self.refs[i] for i in self.rng.integers(0, len(self.refs), size=n)]

    def state(self) -> dict:
        return {"rng": self.rng.bit_generator.state}

    def set_state(self, s: dict) -> None:
        self.rng.bit_generator.state = s["rng"]

    def describe(self) -> dict:
        return {"kind": self.kind, "clips": [r.source or r.label for r in self.refs]}


class IKSource:
    """New motions from the IK augmenter: random source clip, random target in the spec's region."""

    kind = "ik"

    def __init__(self, humanoid, motions, spec, fps: float = 30.0, seed: int = 0, batch: int = 8,
                 feet: str = "source"):
        if not motions:
            raise ValidationError("IKSource: no source motions")
        self.feet = _check_feet(feet)
        self.humanoid, self.motions, self.spec = humanoid, list(motions), spec
        self.fps, self.seed, self.batch = float(fps), int(seed), max(1, int(batch))
        self.rng = np.random.default_rng(seed)
        self.made = 0  # motion counter: motion k draws its IK target from (seed, k, stream)
        self._cache: dict = {}
        self._streams = [stream_of(str(m.source or i)) for i, m in enumerate(self.motions)]

    def sample(self, n: int) -> list[ReferenceTrajectory]:
        from physaug.augment.ik import augment

        out: list[ReferenceTrajectory] = []
        while len(out) < n:
            k = min(self.batch, n - len(out))
            s = int(self.rng.integers(0, len(self.motions)))
            idx = list(range(self.made, self.made + k))
            self.made += k
            for r in augment(self.motions[s], self.spec, seed=self.seed, stream=self._streams[s], indices=idx):
                out.append(_retarget(self._cache, self.humanoid, r.motion, self.fps, self.feet))
        return out

    def state(self) -> dict:
        return {"rng": self.rng.bit_generator.state, "made": self.made}

    def set_state(self, s: dict) -> None:
        self.rng.bit_generator.state = s["rng"]
        self.made = int(s["made"])

    def describe(self) -> dict:
        return {"kind": self.kind, "spec": self.spec.to_dict(), "sources": [m.source for m in self.motions],
                "seed": self.seed, "feet": self.feet}


class CVAESource:
    """New motions from a trained CVAE (``physaug.augment.cvae``), class ``label``."""

    kind = "cvae"

    def __init__(self, humanoid, model_path, label: str, fps: float = 30.0, seed: int = 0, batch: int = 16,
                 skeleton=None, feet: str = "source"):
        from physaug.augment.cvae.sample import load_model

        self.feet = _check_feet(feet)
        self.humanoid, self.label, self.fps, self.seed = humanoid, label, float(fps), int(seed)
        self.bundle = load_model(model_path)
        self.model_path = str(model_path)
        if label not in self.bundle.classes:  # refused here, before the trainer writes anything
            raise ValidationError(f"{model_path}: class {label!r} is not one the model was trained on "
                                  f"({', '.join(self.bundle.classes)})")
        self.skeleton = skeleton
        self.batch = max(1, int(batch))
        self.calls = 0
        self._cache: dict = {}

    def sample(self, n: int) -> list[ReferenceTrajectory]:
        from physaug.augment.cvae.sample import generate

        out: list[ReferenceTrajectory] = []
        while len(out) < n:
            k = min(self.batch, n - len(out))
            ms = generate(self.bundle, self.label, k, seed=self.seed * 1_000_003 + self.calls, skeleton=self.skeleton)
            self.calls += 1
            out.extend(_retarget(self._cache, self.humanoid, m, self.fps, self.feet) for m in ms)
        return out

    def state(self) -> dict:
        return {"calls": self.calls}

    def set_state(self, s: dict) -> None:
        self.calls = int(s["calls"])

    def describe(self) -> dict:
        return {"kind": self.kind, "model": self.model_path, "label": self.label, "seed": self.seed,
                "feet": self.feet}


class MixedSource:
    """Several sources, each call's ``n`` motions split among them as evenly as they go (the first sources take
    the remainder), in a fixed order: the same seeds give the same motions."""

    kind = "mixed"

    def __init__(self, sources: Sequence):
        if not sources:
            raise ValidationError("MixedSource: no sources")
        feet = {getattr(s, "feet", "source") for s in sources}
        if len(feet) > 1:
            raise ValidationError(f"MixedSource: the sources make different reference feet {sorted(feet)}")
        self.sources = list(sources)
        self.feet = feet.pop()

    def sample(self, n: int) -> list[ReferenceTrajectory]:
        k, r = divmod(int(n), len(self.sources))
        out: list[ReferenceTrajectory] = []
        for i, s in enumerate(self.sources):
            if k + (i < r):
                out.extend(s.sample(k + (i < r)))
        return out

    def state(self) -> dict:
        return {"sources": [s.state() for s in self.sources]}

    def set_state(self, st: dict) -> None:
        for s, x in zip(self.sources, st["sources"]):
            s.set_state(x)

    def describe(self) -> dict:
        return {"kind": self.kind, "sources": [s.describe() for s in self.sources]}


class MotionPool:
    """A rolling pool of ``size`` references; :meth:`refresh` replaces the oldest ``k`` with new ones.

    Each episode draws a motion from the pool (:meth:`draw`); ``draws / made`` says how many
    episodes each generated motion served on average.
    """

    def __init__(self, source, size: int, seed: int = 0):
        self.source = source
        self.size = int(size)
        self.rng = np.random.default_rng(seed)
        self.refs: list[ReferenceTrajectory] = source.sample(self.size)
        self.ids = list(range(self.size))
        self.made = self.size
        self.draws = 0
        self._next = 0  # the oldest slot

    def refresh(self, k: int) -> None:
        k = min(int(k), self.size)
        if k <= 0:
            return
        new = self.source.sample(k)
        for r in new:
            self.refs[self._next] = r
            self.ids[self._next] = self.made
            self.made += 1
            self._next = (self._next + 1) % self.size

    def draw(self, n: int) -> tuple[list[ReferenceTrajectory], list[int]]:
        j = self.rng.integers(0, self.size, size=n)
        self.draws += n
        return [self.refs[i] for i in j], [self.ids[i] for i in j]
