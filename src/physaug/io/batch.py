"""Batch jobs: many inputs -> one output folder, resumable, locked, one manifest row per output.

Every batch command (``augment-ik``, ``augment-cvae``, ``correct``) and every pipeline stage runs through
:class:`Batch`:

- **Names.** An output is named by its input's path relative to the inputs' common root
  (:func:`output_names`): ``A/clip.bvh`` and ``B/clip.bvh`` stay apart, and a tree moved as a whole keeps its
  names.
- **Keys.** The manifest is keyed on :func:`content_key`: the content hashes of the input, its skeleton file
  (ASF) and any map file, plus the options that change the output. A changed or fixed input (an ASF that
  appeared) is redone; the same file given as ``A/x``, ``./A/x`` or an absolute path is not.
- **Lock.** One writer per folder (:class:`FolderLock`): a second fails with one line naming the holder's PID,
  or waits for it (``wait=True``).
- **Seeds.** :func:`seed_for` is the one derivation of a per-item seed from the run seed and a name, so a result
  does not depend on the order, the worker count or the backend.
- **Workers** (:func:`run_tasks`) die with their parent, and **exit codes** (:class:`Tally`) say whether all, none
  or some of the items succeeded.

Outputs are written atomically (:mod:`physaug.io.atomic`) before their row is appended
(:mod:`physaug.io.manifest`), so a row always points at a complete file.
"""
from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from physaug.errors import PhysaugError, ValidationError

#: every item succeeded
EXIT_OK = 0
#: no item succeeded (or the run could not start)
EXIT_NONE = 1
#: some items succeeded and some failed or were rejected
EXIT_SOME = 3

#: the lock file in an output folder (holds the PID of the run writing there)
LOCK_NAME = "physaug.lock"


class BatchError(PhysaugError):
    """An output folder cannot be used (a file where a folder should be, no permission, locked)."""


# ---------------------------------------------------------------------------
# seeds
# ---------------------------------------------------------------------------
def stream_of(name: str) -> int:
    """A stable 32-bit number for ``name`` (crc32 of its UTF-8 bytes): the per-item random stream."""
    return zlib.crc32(name.encode("utf-8"))


def seed_for(seed: int, name: str, *, bits: int = 32) -> int:
    """The seed of item ``name`` in a run seeded ``seed``: ``(seed * 1000003 + stream_of(name)) mod 2**bits``.

    It depends on the run seed and the name only (not on the order, the worker count or the backend)."""
    return (int(seed) * 1_000_003 + stream_of(name)) % (2 ** int(bits))


# ---------------------------------------------------------------------------
# names and keys
# ---------------------------------------------------------------------------
def common_root(paths: Sequence[str | Path]) -> Path:
    """The deepest folder holding every one of ``paths`` (resolved)."""
    if not paths:
        raise ValidationError("no input files")
    parents = [str(Path(p).resolve().parent) for p in paths]
    return Path(os.path.commonpath(parents))


def output_names(paths: Sequence[str | Path], suffix: Callable[[Path], str] | str = "same") -> dict[str, str]:
    """``{input as given: output name}``: the input's path relative to the inputs' common root (POSIX), with
    ``suffix`` (``"same"``: the input's own, lower case; ``".npz"``; or a function of the input path).

    Inputs that are the same file spelled differently get the same name; two different files that would get
    one name (``a.bvh`` and ``a.npz`` written as npz) are refused."""
    root = common_root(paths)
    names: dict[str, str] = {}
    owner: dict[str, Path] = {}
    for p in paths:
        q = Path(p)
        rp = q.resolve()
        suf = q.suffix.lower() if suffix == "same" else suffix(q) if callable(suffix) else suffix
        name = rp.relative_to(root).with_suffix(suf).as_posix()
        if name in owner and owner[name] != rp:
            raise ValidationError(f"{owner[name]} and {rp} would both be written as {name}; "
                                  "give them different names or another --format")
        owner[name] = rp
        names[str(p)] = name
    return names


def failed_name(name: str) -> str:
    """The name a failed output is written under: ``A/clip.bvh`` -> ``A/clip.failed.bvh``."""
    p = Path(name)
    return p.with_name(f"{p.stem}.failed{p.suffix}").as_posix()


_DIGESTS: dict[tuple[str, int, int], str] = {}


def file_digest(path: str | Path | None) -> str | None:
    """SHA-256 (hex) of a file's bytes; None for no path. Cached by (resolved path, size, mtime)."""
    if path is None:
        return None
    p = Path(path).resolve()
    st = p.stat()
    k = (str(p), st.st_size, st.st_mtime_ns)
    if k not in _DIGESTS:
        h = hashlib.sha256()
        with open(p, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
        _DIGESTS[k] = h.hexdigest()
    return _DIGESTS[k]


def skeleton_file(path: str | Path, skeleton: str | Path | None = None) -> Path | None:
    """The skeleton file an input is read with: ``skeleton`` if given, else for an AMC the ASF beside it (None
    when there is none: the input is then rejected by the reader, and found again once an ASF appears)."""
    if skeleton is not None:
        return Path(skeleton)
    p = Path(path)
    if p.suffix.lower() != ".amc":
        return None
    from physaug.io.asfamc import find_asf

    try:
        return Path(find_asf(p))
    except (PhysaugError, OSError):
        return None


def input_files(path: str | Path, skeleton: str | Path | None = None) -> dict[str, Path | None]:
    """The files that decide what an input reads as: ``{"input": it, "asf": its skeleton file
    (:func:`skeleton_file`; None where there is none), "map": its joint map
    (:func:`physaug.io.jointmap.find_joint_map`: ``--map``, or one beside it; only where one applies, so an input
    without a map keeps the key it had before maps existed)}``, for :func:`content_key`."""
    from physaug.io.jointmap import find_joint_map

    out: dict[str, Path | None] = {"input": Path(path), "asf": skeleton_file(path, skeleton)}
    try:
        jm = find_joint_map(path)
    except (PhysaugError, OSError):
        jm = None
    if jm is not None:
        out["map"] = jm
    return out


def content_key(inputs: Mapping[str, str | Path | None], options: Mapping[str, Any]) -> str:
    """The manifest key of an output: a hash of the content of ``inputs`` (``{"input": path, "asf": path,
    "map": path}``; None for none) and of ``options`` (JSON-able values that change the output)."""
    digests = {}
    for role, p in inputs.items():
        try:
            digests[role] = file_digest(p)
        except OSError:
            digests[role] = None  # unreadable: the reader says why; a later readable file gets a new key
    text = json.dumps({"inputs": digests, "options": options}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:32]


# ---------------------------------------------------------------------------
# the output folder
# ---------------------------------------------------------------------------
def os_error_line(e: OSError, path: str | Path | None = None) -> str:
    """One line naming the path and the fault of an OSError (``X: no space left on device``)."""
    where = path if path is not None else (e.filename or "")
    fault = e.strerror or str(e)
    if isinstance(e, (FileExistsError, NotADirectoryError)) or e.errno in (errno.EEXIST, errno.ENOTDIR):
        fault = "a file stands where a folder is needed" + (f" ({e.strerror.lower()})" if e.strerror else "")
    return f"{where}: {fault[0].lower() + fault[1:] if fault else type(e).__name__}"


def make_folder(out: str | Path) -> Path:
    """Create ``out`` (and its parents), or one BatchError naming it and the fault."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise BatchError(f"{out}: is a file, not a folder (--out must name a folder)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise BatchError(os_error_line(e, out)) from None
    return out


class FolderLock:
    """An exclusive lock on an output folder (``OUT/physaug.lock``, holding the writer's PID).

    ``wait``: block until the holder finishes; else a second writer gets one BatchError naming the holder's
    PID. The lock goes with the process (a killed run leaves no stale lock)."""

    def __init__(self, out: str | Path, *, wait: bool = False):
        self.path = Path(out) / LOCK_NAME
        self.wait = wait
        self._fd: int | None = None

    def __enter__(self) -> "FolderLock":
        import fcntl

        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise BatchError(os_error_line(e, self.path.parent)) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if self.wait else fcntl.LOCK_NB))
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode("ascii", "replace").strip() or "unknown"
            os.close(fd)
            raise BatchError(f"{self.path.parent}: in use by another physaug run (process {holder}); wait for it "
                             "to finish, or pass --wait") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        self._fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing releases the flock
            self._fd = None


def remove_stale_temps(out: str | Path) -> int:
    """Delete the atomic writers' leftovers (``.NAME.*.tmp*``) under ``out``, which only a killed run leaves; the
    folder must be locked. Returns how many were removed."""
    n = 0
    for p in Path(out).rglob(".*.tmp*"):
        if p.is_file():
            p.unlink(missing_ok=True)
            n += 1
    return n


# ---------------------------------------------------------------------------
# items, the manifest, the tally
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Item:
    """One output of a batch."""

    name: str  #: output path relative to the folder (POSIX)
    key: str  #: what decides its result (:func:`content_key`)
    source: str  #: the input, as given


@dataclass(frozen=True)
class Tally:
    """Outcomes of one batch over all its items (those done by earlier runs included)."""

    succeeded: int = 0
    failed: int = 0  #: computed, not a success (written under a ``.failed`` name, or not at all)
    rejected: int = 0  #: refused before computing (unreadable, non-finite, discontinuous, ...)
    skipped: int = 0  #: of all the items, those an earlier run had done

    @property
    def total(self) -> int:
        return self.succeeded + self.failed + self.rejected

    def exit_code(self) -> int:
        """:data:`EXIT_OK` when every item succeeded, :data:`EXIT_NONE` when none did, else :data:`EXIT_SOME`."""
        if self.succeeded == self.total:
            return EXIT_OK
        return EXIT_NONE if self.succeeded == 0 else EXIT_SOME

    def line(self, command: str, out: str | Path) -> str:
        return (f"{command}: {self.succeeded} of {self.total} succeeded, {self.failed} failed, {self.rejected} "
                f"rejected ({self.skipped} done by an earlier run) -> {out}/")


class Batch:
    """The manifest of one output folder, keyed on :attr:`Item.key`.

    Rows carry ``key``, ``output`` (the file written; None when nothing was), ``source``, ``status`` (``ok``:
    computed, or ``rejected``: refused before computing), where it applies ``success``, and for a row that is not
    a success ``why`` (``fall``, ``non-finite input``, ...)."""

    def __init__(self, out: str | Path, manifest: str = "manifest.jsonl"):
        from physaug.io.manifest import Manifest

        self.out = Path(out)
        self.manifest = Manifest(self.out / manifest, key="key")
        self.by_key = {r["key"]: r for r in self.manifest.rows if "key" in r}
        # rows written before manifests had keys: found by their source and output name (written ones only, so
        # that what they rejected is tried again)
        self.unkeyed = {(str(r.get("source")), r.get("output") or r.get("id")): r for r in self.manifest.rows
                        if "key" not in r and r.get("status", "ok") == "ok" and (r.get("output") or r.get("id"))}

    def done(self, item: Item) -> dict | None:
        """The row of an earlier run that stands for ``item`` (its output file still there), else None."""
        row = self.by_key.get(item.key)
        if row is None and (item.source, item.name) in self.unkeyed:
            row = self.unkeyed[(item.source, item.name)]
            row = {**row, "output": row.get("output") or row.get("id")}
            if (self.out / row["output"]).is_file():
                self.by_key[item.key] = row
                return row
        if row is None:
            return None
        out = row.get("output")
        if out is None:  # a rejection or an unwritten failure: the same input fails the same way
            return row
        return row if (self.out / out).is_file() else None

    def record(self, item: Item, row: Mapping[str, Any]) -> dict:
        full = {"key": item.key, "source": item.source, "output": item.name, "status": "ok", **row}
        if (full["status"] != "ok" or full.get("success") is False) and not full.get("why"):
            raise ValueError("a row that is not a success must say why")
        self.manifest.append(full)
        self.by_key[item.key] = full
        return full

    def tally(self, items: Iterable[Item], skipped: int = 0) -> Tally:
        """Outcomes of ``items`` by their rows (an item without a row counts as failed)."""
        n = {"ok": 0, "failed": 0, "rejected": 0}
        for it in items:
            row = self.by_key.get(it.key) or {"status": "failed"}
            st = row.get("status", "ok")
            if st == "ok" and row.get("success") is False:
                st = "failed"
            n[st if st in n else "failed"] += 1
        return Tally(n["ok"], n["failed"], n["rejected"], skipped)


@contextlib.contextmanager
def open_batch(out: str | Path, *, wait: bool = False, manifest: str = "manifest.jsonl"):
    """``with open_batch(out) as batch:`` create ``out``, lock it (:class:`FolderLock`), remove what a killed run
    left of its temporary files, and read its manifest."""
    out = make_folder(out)
    with FolderLock(out, wait=wait):
        remove_stale_temps(out)
        yield Batch(out, manifest)


@dataclass(frozen=True)
class Job:
    """One load-and-generate call that makes several outputs (the IK motions of a source, the CVAE motions of a
    class): ``make(indices)`` yields ``(index, motion, row, context)`` for the items at ``indices`` (those not done
    yet; ``context``: anything the row's ``check`` needs, not stored), or
    raises a PhysaugError / OSError for an input that cannot be used (each of its items then gets a rejected
    row saying why)."""

    items: tuple[Item, ...]
    make: Callable[[list[int]], Iterable[tuple[int, Any, dict, Any]]]


def run_jobs(batch: Batch, jobs: Sequence[Job], *, progress: bool = True, desc: str = "batch",
             check: Callable[[Item, Path, Any, Any], dict] | None = None, log=None) -> tuple[Tally, int]:
    """The batch loop of the generators: for each job, skip the items ``batch`` has done, make the others, save
    each motion (atomically) and append its row. ``check(item, path, motion, context)`` may add fields to a row
    after its file is written (a read-back). Two items of one name and different keys are refused before anything
    is made. Returns the tally of all the jobs' items and how many were written here."""
    from tqdm import tqdm

    from physaug.io import save_motion

    owner: dict[str, Item] = {}
    for it in (it for j in jobs for it in j.items):
        o = owner.setdefault(it.name, it)
        if o.key != it.key:
            raise ValidationError(f"{o.source} and {it.source} would both be written as {batch.out / it.name}")
    bar = tqdm(total=sum(len(j.items) for j in jobs), desc=desc, unit="motion", disable=not progress)
    skipped = written = 0
    for job in jobs:
        todo = [i for i, it in enumerate(job.items) if batch.done(it) is None]
        skipped += len(job.items) - len(todo)
        bar.update(len(job.items) - len(todo))
        if not todo:
            continue
        try:
            made = list(job.make(todo))
        except (PhysaugError, OSError) as e:
            if log is not None:
                log.error("%s", e)
            for i in todo:
                batch.record(job.items[i], {"output": None, "status": "rejected", "why": str(e), "error": str(e)})
            bar.update(len(todo))
            continue
        for i, motion, row, ctx in made:
            it = job.items[i]
            path = batch.out / it.name
            try:
                save_motion(motion, path)
            except OSError as e:
                raise BatchError(os_error_line(e)) from None
            row = dict(row)
            if check is not None:
                row.update(check(it, path, motion, ctx))
            batch.record(it, row)
            written += 1
            bar.update(1)
    bar.close()
    return batch.tally([it for j in jobs for it in j.items], skipped), written


# ---------------------------------------------------------------------------
# running tasks: in process, in worker processes that die with their parent, or on Ray
# ---------------------------------------------------------------------------
def _die_with_parent(parent: int) -> None:
    """Worker initializer: SIGKILL this process when its parent dies (Linux ``PR_SET_PDEATHSIG``), so that a
    killed driver leaves no orphaned workers (nor the resource tracker they keep alive)."""
    import signal
    import sys

    if sys.platform.startswith("linux"):
        import ctypes

        try:
            libc = ctypes.CDLL("libc.so.6", use_errno=True)
            libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
        except OSError:
            pass
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the driver handles ^C and ends the pool
    if os.getppid() != parent:  # the parent died before the line above
        os._exit(1)


def run_tasks(tasks: Sequence[Any], compute: Callable[[Any], Any], handle: Callable[[Any, Any], None], *,
              workers: int = 1, ray_address: str | None = None, ray_cpus: int = 1) -> None:
    """``handle(task, compute(task))`` for each task, in the driver, as results arrive.

    ``compute`` runs here (``workers`` 1), in ``workers`` spawned processes (it and the tasks must pickle), or
    as Ray tasks (``ray_address``: an address, ``"auto"`` or ``"local"``). The results, not the order, are the
    same in every case when ``compute`` seeds itself from its task."""
    if ray_address is not None:
        import ray

        if not ray.is_initialized():
            if ray_address == "local":
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
            else:
                ray.init(address=ray_address, log_to_driver=False)
        remote = ray.remote(num_cpus=max(1, ray_cpus))(compute)
        pending = {remote.remote(t): t for t in tasks}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                handle(pending.pop(ref), ray.get(ref))
    elif workers > 1 and len(tasks) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        ex = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                 initializer=_die_with_parent, initargs=(os.getpid(),))
        try:
            futs = {ex.submit(compute, t): t for t in tasks}
            for fu in as_completed(futs):
                handle(futs[fu], fu.result())
        except BaseException:
            for p in list(getattr(ex, "_processes", {}).values()):  # do not wait for the clips in flight
                p.kill()
            ex.shutdown(wait=False, cancel_futures=True)
            raise
        ex.shutdown(wait=True)
    else:
        for t in tasks:
            handle(t, compute(t))


# ---------------------------------------------------------------------------
# input checks: refuse before simulating what no body can do
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class InputLimits:
    """What an input may do before it is rejected (real motion, cartwheels included, stays far below)."""

    max_root_distance_m: float = 1000.0  #: the root farther than this from the origin
    max_root_speed_m_s: float = 30.0  #: the root moving faster than this between two frames
    max_joint_speed_rad_s: float = 100.0  #: the root's rotation turning faster than this between two frames, or
    #: any other joint on more than ``max_fast_fraction`` of the frames (real captures have isolated flips of a
    #: hand or a thigh, up to 2 % of the frames of the HDM05 and CMU clips)
    max_fast_fraction: float = 0.05

    def validate(self) -> "InputLimits":
        for k, v in self.__dict__.items():
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0):
                raise ValidationError(f"input limit {k} must be a positive number, got {v!r}")
        if self.max_fast_fraction > 1:
            raise ValidationError(f"input limit max_fast_fraction must be at most 1, got {self.max_fast_fraction}")
        return self

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in self.__dict__.items()}


def input_fault(motion, limits: InputLimits = InputLimits()) -> str | None:
    """Why ``motion`` (a :class:`physaug.types.Motion`) must not be simulated, or None when it may.

    Checks, in this order: non-finite values; the root farther than ``max_root_distance_m`` from the origin;
    the root faster than ``max_root_speed_m_s`` between two frames; the root's rotation turning faster than
    ``max_joint_speed_rad_s`` between two frames (the geodesic angle), or another joint's local rotation doing so
    on more than ``max_fast_fraction`` of the frame steps."""
    import numpy as np

    from physaug import rotations as R

    root = np.asarray(motion.root_pos, dtype=np.float64)  # [T, 3] m
    rot = np.asarray(motion.rotations, dtype=np.float64)  # [T, J, 4]
    if not (np.all(np.isfinite(root)) and np.all(np.isfinite(rot))):
        return "non-finite input"
    dist = np.linalg.norm(root, axis=-1)
    if dist.max() > limits.max_root_distance_m:
        t = int(np.argmax(dist))
        return (f"root out of range: {dist[t]:.3g} m from the origin at frame {t} "
                f"(limit {limits.max_root_distance_m:g} m)")
    if len(root) < 2:
        return None
    dt = 1.0 / float(motion.fps)
    step = np.linalg.norm(np.diff(root, axis=0), axis=-1)  # [T-1] m
    t = int(np.argmax(step))
    if step[t] / dt > limits.max_root_speed_m_s:
        return (f"discontinuous input: root moves {step[t]:.3g} m in one frame at frame {t + 1} "
                f"({step[t] / dt:.3g} m/s, limit {limits.max_root_speed_m_s:g} m/s)")
    turn = R.angle_between(rot[1:], rot[:-1]) / dt  # [T-1, J] rad/s
    lim = limits.max_joint_speed_rad_s
    names = motion.skeleton.joint_names
    t = int(np.argmax(turn[:, 0]))
    if turn[t, 0] > lim:
        return (f"discontinuous input: root {names[0]!r} turns at {turn[t, 0]:.3g} rad/s at frame {t + 1} "
                f"(limit {lim:g} rad/s)")
    if turn.shape[1] > 1:
        fast = turn[:, 1:] > lim  # [T-1, J-1]
        frac = float(fast.any(axis=1).mean())
        if frac > limits.max_fast_fraction:
            j = 1 + int(np.argmax(fast.sum(axis=0)))
            return (f"discontinuous input: joints turn faster than {lim:g} rad/s on {100 * frac:.0f} % of the "
                    f"frames (most often {names[j]!r}; limit {100 * limits.max_fast_fraction:g} %)")
    return None
