"""The generators' batch jobs, shared by the commands (``augment-ik``, ``augment-cvae``) and the pipeline stages.

Each function turns sources into :class:`physaug.io.batch.Job` s that :func:`physaug.io.batch.run_jobs` runs:
the loop (skip what is done, load, generate, save, append a row) is written once, there.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence


def ik_jobs(sources, spec_of, names, *, seed: int, options: dict, skeleton=None, keep_dofs: bool = False,
            row_of=None) -> list:
    """One :class:`physaug.io.batch.Job` per ``(source path, n)``: ``n`` IK motions, item ``k`` named
    ``names(src, k)``; the context of each is ``(IKResult, effector index)``.

    ``spec_of(src)``: its IKSpec; ``options``: what else changes the output (``n`` does not: motion ``k`` is the
    same however many are made); ``row_of(src)``: extra manifest fields. The command and the pipeline share it."""
    from pathlib import Path

    from physaug.augment.ik import augment, project_to_dofs
    from physaug.io import load_motion
    from physaug.io.batch import Item, Job, content_key, input_files, stream_of

    jobs = []
    for src, n in sources:
        spec = spec_of(src)
        stream = stream_of(Path(src).stem)
        sdict = {k: v for k, v in spec.to_dict().items() if k != "path"}
        inputs = input_files(src, skeleton)
        items = tuple(Item(name=names(src, k), source=str(src),
                           key=content_key(inputs, {**options, "spec": sdict, "seed": seed, "stream": stream, "k": k}))
                      for k in range(n))
        extra = dict(row_of(src)) if row_of else {}

        def make(todo, src=src, spec=spec, stream=stream, extra=extra):
            m = load_motion(src, skeleton=skeleton)
            eff = m.skeleton.index(spec.resolve(m.skeleton).effector)
            for r in augment(m, spec, seed=seed, stream=stream, indices=todo):
                mo = project_to_dofs(r.motion, m.skeleton) if keep_dofs else r.motion
                yield r.index, mo, {"source": str(src), **extra, "spec": spec.name, "seed": seed, "stream": stream,
                                    **r.row()}, (r, eff)

        jobs.append(Job(items=items, make=make))
    return jobs


def cvae_job(bundle, label: str, names: Sequence[str], *, seed: int, model_path: str | Path, options: dict,
             fps: float | None = None, skeleton=None, skeleton_path: str | Path | None = None,
             motion: Callable | None = None, row: dict | None = None, near: Sequence | None = None,
             near_scale: float = 1.0):
    """One :class:`physaug.io.batch.Job`: ``len(names)`` CVAE motions of ``label`` sampled with ``seed`` (all are
    sampled together, so motion ``k`` does not depend on which are already done). ``motion(m)`` may adjust each
    motion before it is saved; ``row``: extra manifest fields. The context of each item is None.

    ``near``: ``(path, Motion)`` pairs of takes of ``label``: the motions are sampled near their encodings
    (:func:`physaug.augment.cvae.sample.generate_near`, ``near_scale``), motion ``k`` near take ``k mod N``, and
    each row names its ``source_take``; None: from the prior."""
    from physaug.augment.cvae.sample import generate, generate_near
    from physaug.io.batch import Item, Job, content_key

    inputs = {"model": model_path, "skeleton": skeleton_path}
    opts = {**options, "label": label, "seed": seed, "fps": fps}
    near = list(near or [])
    if near:
        inputs.update({f"near{i}": p for i, (p, _) in enumerate(near)})
        opts.update(sampling="near", near_scale=float(near_scale))
    items = tuple(Item(name=nm, source=str(model_path), key=content_key(inputs, {**opts, "index": k}))
                  for k, nm in enumerate(names))
    extra = dict(row or {})

    def make(todo):
        if near:
            motions = generate_near(bundle, [m for _, m in near], [label] * len(near), len(names), seed,
                                    scale=near_scale, names=[Path(p).stem for p, _ in near], skeleton=skeleton,
                                    fps=fps)
        else:
            motions = generate(bundle, label, len(names), seed, skeleton=skeleton, fps=fps)
        for k in todo:
            m = motions[k] if motion is None else motion(motions[k])
            more = {"sampling": "near", "source_take": m.meta.get("source_take")} if near else {}
            yield k, m, {"label": label, "method": "cvae", "seed": seed, "index": k, **more, **extra,
                         "frames": m.n_frames}, None

    return Job(items=items, make=make)
