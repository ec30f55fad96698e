"""Generate a dataset version: episodes -> shards (in worker processes) -> manifest -> visible version.

Crash safety: everything is written inside a hidden ``.v<k>.partial`` folder; each shard is written to a
temporary name and renamed; the manifest is written last and only then is the folder renamed to
``v<k>``. Re-running the same config resumes the partial folder and keeps the shards already finished.

Determinism: a shard's bytes depend only on the config and its index (each shard re-derives its episode
seeds, see seeds.py), so ``--workers`` changes the speed, never the bytes.
"""

from __future__ import annotations

import atexit
import concurrent.futures as cf
import ctypes
import datetime as dt
import multiprocessing as mp
import os
import queue
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py

from .. import __version__
from ..common.atomic import ensure_writable_dir, sha256_file, write_json_atomic, write_text_atomic
from ..common.errors import DataCorruptionError, GraspNerfError, UsageError, ValidationError
from ..common.locks import FolderLock
from .layout import ATTR_FINGERPRINT, SCHEMA_VERSION, shard_name
from .manifest import DatasetManifest, GenerationConfig, ShardEntry, Totals, current_catalog, load_manifest
from .seeds import episode_seed
from .shardio import H5_READ_ERRORS, stack_scenes, structure_problems, write_shard
from .store import (
    MANIFEST_NAME,
    DatasetRef,
    check_name,
    complete_versions,
    partial_dir,
    partial_versions,
    version_dir,
)

_PR_SET_PDEATHSIG = 1  # linux/prctl.h
PENDING_CONFIG = "generation.json"  # inside a .partial folder: which config it is being written for
HASH_NOTE_SUFFIX = ".sha256"  # .shard-00000.h5.sha256 inside a .partial folder: the shard's hash when written


@dataclass(frozen=True)
class GenerationResult:
    ref: DatasetRef
    manifest: DatasetManifest
    reused: bool  # an identical complete version existed; nothing was generated
    resumed_shards: int  # shards kept from an interrupted run of the same config
    seconds: float

    def summary(self) -> dict[str, Any]:
        """Machine-readable summary (printed by ``gen-scenes --json``)."""
        m = self.manifest
        return {
            "ref": str(self.ref),
            "path": str(self.ref.path),
            "reused": self.reused,
            "resumed_shards": self.resumed_shards,
            "scenes": m.totals.scenes,
            "episodes": m.totals.episodes,
            "shards": len(m.shards),
            "bytes": m.totals.bytes,
            "fingerprint": m.dataset_fingerprint,
            "config_fingerprint": m.config_fingerprint,
            "seconds": round(self.seconds, 3),
        }


def shard_scene_range(cfg: GenerationConfig, index: int) -> tuple[int, int]:
    start = index * cfg.shard_size
    return start, min(start + cfg.shard_size, cfg.total_scenes)


# -- worker side --------------------------------------------------------------------------------
_WORKER: dict[str, Any] = {}


def _worker_init(sim_json: str, progress_queue: Any, parent_pid: int | None = None) -> None:
    """Pool initializer: one Simulator per process, reused for all its shards."""
    from ..sim import SimConfig, Simulator

    _exit_with_parent(parent_pid if parent_pid is not None else os.getppid())
    sim = Simulator(SimConfig.model_validate_json(sim_json))
    sim.__enter__()
    atexit.register(sim.__exit__, None, None, None)
    _WORKER["sim"] = sim
    _WORKER["queue"] = progress_queue


def set_parent_death_signal(sig: int = signal.SIGKILL) -> bool:
    """Linux: have the kernel send ``sig`` to this process when its parent dies (prctl PR_SET_PDEATHSIG).
    Returns False where that is not available (then only the watchdog thread of _exit_with_parent acts)."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, ctypes.c_ulong(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _exit_with_parent(parent: int) -> None:
    """If the parent dies (kill -9), stop too instead of lingering as an orphan: its partial folder stays
    hidden and the next run redoes whatever this worker had not finished.

    ``parent`` is the pid the pool was created by, passed in: if it died before this initializer ran,
    os.getppid() is already another process (init), so comparing with it would never fire."""
    set_parent_death_signal()
    if os.getppid() != parent:  # died before the prctl took effect
        os._exit(1)

    def watch() -> None:  # a second line of defence, and the only one off Linux
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def _worker_shard(cfg_json: str, index: int, path: str) -> int:
    cfg = GenerationConfig.model_validate_json(cfg_json)
    q = _WORKER["queue"]
    build_shard(_WORKER["sim"], cfg, index, Path(path), progress=q.put)
    return index


def build_shard(sim: Any, cfg: GenerationConfig, index: int, path: Path, progress: Callable[[int], Any]) -> None:
    """Simulate the episodes that cover shard ``index`` and write it to ``path`` (atomically)."""
    start, end = shard_scene_range(cfg, index)
    spe = cfg.scenes_per_episode
    scenes: list[dict[str, Any]] = []
    for ep in range(start // spe, (end - 1) // spe + 1):
        got = sim.generate_episode(episode_seed(cfg.split, cfg.seed, ep), ep)
        if len(got) != spe:
            raise RuntimeError(f"simulator returned {len(got)} scenes for episode {ep}, expected {spe}")
        lo, hi = max(start, ep * spe), min(end, (ep + 1) * spe)
        scenes.extend(got[lo - ep * spe : hi - ep * spe])
        progress(hi - lo)
    h, w = cfg.sim.image_size
    arrays = stack_scenes(scenes, h, w)
    write_shard(path, arrays, config_fingerprint=cfg.fingerprint(), index=index, start=start, image_size=(h, w))
    write_text_atomic(_hash_note(path), sha256_file(path) + "\n")  # after the rename: a resume checks it


def _hash_note(shard: Path) -> Path:
    """Where a partial folder keeps a finished shard's sha256 (hidden; removed before the version is made)."""
    return shard.with_name(f".{shard.name}{HASH_NOTE_SUFFIX}")


def _noted_hash(shard: Path) -> str | None:
    try:
        return _hash_note(shard).read_text(encoding="ascii").strip() or None
    except (OSError, UnicodeDecodeError):
        return None


# -- parent side --------------------------------------------------------------------------------
def find_identical(store: Path, cfg: GenerationConfig) -> DatasetRef | None:
    """The newest complete version of cfg.name written with exactly this config, if any."""
    fp = cfg.fingerprint()
    for k in reversed(complete_versions(store, cfg.name)):
        try:
            man = load_manifest(version_dir(store, cfg.name, k) / MANIFEST_NAME)
        except ValidationError:
            continue  # a broken version is verify's business; it is never "identical"
        if man.config_fingerprint == fp:
            return DatasetRef(cfg.name, k, version_dir(store, cfg.name, k))
    return None


def _claim_partial(store: Path, cfg: GenerationConfig) -> tuple[int, Path]:
    """Reuse the partial folder of an interrupted run of this config, or create the next version's."""
    fp = cfg.fingerprint()
    for k in partial_versions(store, cfg.name):
        folder = partial_dir(store, cfg.name, k)
        pending = _pending_config(folder)
        if pending is not None and pending.fingerprint() == fp:
            return k, folder
    used = complete_versions(store, cfg.name) + partial_versions(store, cfg.name)
    k = max(used, default=0) + 1
    folder = partial_dir(store, cfg.name, k)
    folder.mkdir(parents=True)
    write_json_atomic(folder / PENDING_CONFIG, cfg.model_dump(mode="json"))
    return k, folder


def _pending_config(folder: Path) -> GenerationConfig | None:
    """The config a partial folder is being written for (None if unreadable: then it is left alone)."""
    try:
        if (folder / PENDING_CONFIG).is_file():
            return GenerationConfig.model_validate_json((folder / PENDING_CONFIG).read_text(encoding="utf-8"))
        return load_manifest(folder / MANIFEST_NAME).config
    except (OSError, ValueError, ValidationError):
        return None


def _shard_is_done(path: Path, cfg: GenerationConfig, index: int) -> bool:
    """A shard left by an interrupted run: keep it if its bytes still hash to what was noted when it was
    written, and it is readable, for this config, and well formed. (Shards are renamed into place only
    when complete, so a present file is never half-written; one without a note, or whose bytes changed
    since, is generated again, byte-identical to what it should hold.)"""
    if not path.is_file():
        return False
    noted = _noted_hash(path)
    if noted is None or sha256_file(path) != noted:
        return False
    start, end = shard_scene_range(cfg, index)
    try:
        with h5py.File(path, "r") as h5:
            if h5.attrs.get(ATTR_FINGERPRINT) != cfg.fingerprint():
                return False
            return not structure_problems(h5, scenes=end - start, image_size=tuple(cfg.sim.image_size), images=True)
    except H5_READ_ERRORS:
        return False


def generate_dataset(
    cfg: GenerationConfig,
    store: Path,
    *,
    workers: int = 1,
    progress: Callable[[int], Any] | None = None,
    on_shard_written: Callable[[int], Any] | None = None,
) -> GenerationResult:
    """Write (or reuse) the version of ``cfg`` in ``store``; see the module docstring.

    progress(n) is called with the number of scenes just finished; on_shard_written(index) after each
    shard is in place (the tests use it to interrupt a run at a known point)."""
    t0 = time.perf_counter()
    check_name(cfg.name)
    if workers < 1:
        raise ValueError("workers must be >= 1")
    store = ensure_writable_dir(Path(store))
    progress = progress or (lambda n: None)

    existing = find_identical(store, cfg)  # complete versions are immutable: reuse needs no lock
    if existing is None:
        if (store / cfg.name).is_symlink():  # written through, the version would land outside the store
            raise UsageError(
                f"dataset folder {store / cfg.name} is a symbolic link; refusing to write through it",
                hint="replace the link with a folder, or choose another --name",
            )
        name_dir = ensure_writable_dir(store / cfg.name)
        # One writer per dataset name: the version number and the partial folder are chosen under it.
        with FolderLock(name_dir, "dataset"):
            existing = find_identical(store, cfg)  # finished by the previous holder
            if existing is None:
                return _generate_locked(cfg, store, workers, progress, on_shard_written, t0)
    man = load_manifest(existing.path / MANIFEST_NAME)
    progress(man.totals.scenes)
    return GenerationResult(existing, man, True, 0, time.perf_counter() - t0)


def _generate_locked(cfg, store, workers, progress, on_shard_written, t0) -> GenerationResult:
    k, folder = _claim_partial(store, cfg)
    for stale in folder.glob(".*.tmp"):  # temporaries of a killed run (atomic_path could not clean up)
        stale.unlink()
    todo = []
    resumed = 0
    for i in range(cfg.n_shards):
        path = folder / shard_name(i)
        if _shard_is_done(path, cfg, i):
            resumed += 1
            start, end = shard_scene_range(cfg, i)
            progress(end - start)
        else:
            path.unlink(missing_ok=True)
            _hash_note(path).unlink(missing_ok=True)
            todo.append(i)

    from ..sim.tasks import PlacementError

    try:
        if workers == 1 or len(todo) <= 1:
            _run_inline(cfg, folder, todo, progress, on_shard_written)
        else:
            _run_pool(cfg, folder, todo, min(workers, len(todo)), progress, on_shard_written)
    except PlacementError as exc:
        raise UsageError(f"set {cfg.set}: {exc}", hint="use smaller objects (--size-cm) or a larger workspace") from exc

    man = _finish(store, cfg, k, folder)
    return GenerationResult(
        DatasetRef(cfg.name, k, version_dir(store, cfg.name, k)), man, False, resumed, time.perf_counter() - t0
    )


def _run_inline(cfg, folder, todo, progress, on_shard_written) -> None:
    if not todo:
        return
    from ..sim import Simulator

    with Simulator(cfg.sim) as sim:
        for i in todo:
            build_shard(sim, cfg, i, folder / shard_name(i), progress)
            if on_shard_written:
                on_shard_written(i)


def _run_pool(cfg, folder, todo, workers, progress, on_shard_written) -> None:
    # spawn: a fresh interpreter per worker, so no pybullet client or h5py handle is inherited by fork.
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    cfg_json = cfg.model_dump_json()
    with cf.ProcessPoolExecutor(
        workers, mp_context=ctx, initializer=_worker_init, initargs=(cfg.sim.model_dump_json(), q, os.getpid())
    ) as pool:
        pending = {pool.submit(_worker_shard, cfg_json, i, str(folder / shard_name(i))) for i in todo}
        try:
            while pending:
                done, pending = cf.wait(pending, timeout=0.2, return_when=cf.FIRST_COMPLETED)
                _drain(q, progress)
                for fut in done:
                    try:
                        index = fut.result()  # re-raises a worker's exception here
                    except cf.process.BrokenProcessPool as exc:
                        raise GraspNerfError(
                            "a gen-scenes worker process died (killed, or out of memory)",
                            hint="run the same command again: finished shards are kept",
                        ) from exc
                    if on_shard_written:
                        on_shard_written(index)
        except BaseException:
            for fut in pending:
                fut.cancel()
            raise
        _drain(q, progress)


def _drain(q: Any, progress: Callable[[int], Any]) -> None:
    while True:
        try:
            progress(q.get_nowait())
        except queue.Empty:
            return


def _finish(store: Path, cfg: GenerationConfig, k: int, folder: Path) -> DatasetManifest:
    """Hash the shards, write the manifest, then make the version visible with one rename."""
    shards = []
    for i in range(cfg.n_shards):
        path = folder / shard_name(i)
        start, end = shard_scene_range(cfg, i)
        digest = sha256_file(path)
        if digest != _noted_hash(path):
            raise DataCorruptionError(
                f"{path} changed on disk after it was written (its sha256 differs from the one noted then)",
                hint="check the disk, then run the same gen-scenes again: the shard is generated anew",
            )
        shards.append(ShardEntry(file=path.name, scenes=end - start, bytes=path.stat().st_size, sha256=digest))
    for note in folder.glob(f".*{HASH_NOTE_SUFFIX}"):
        note.unlink()
    man = DatasetManifest(
        schema_version=SCHEMA_VERSION,
        generator_version=__version__,
        name=cfg.name,
        version=k,
        config_fingerprint=cfg.fingerprint(),
        config=cfg,
        catalog=current_catalog(),
        shards=shards,
        totals=Totals(scenes=cfg.total_scenes, episodes=cfg.episodes, bytes=sum(s.bytes for s in shards)),
        created_at=dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
    )
    write_json_atomic(folder / MANIFEST_NAME, man.model_dump(mode="json"))
    os.chmod(folder / MANIFEST_NAME, 0o644)
    (folder / PENDING_CONFIG).unlink(missing_ok=True)  # after the manifest: _pending_config reads either
    final = version_dir(store, cfg.name, k)
    if final.is_symlink():  # before exists(): a link to a folder would read as a version written beside us
        shutil.rmtree(folder)
        raise ValidationError(
            f"{final} is a symbolic link, where this version's folder goes",
            hint="remove the link (a dataset version is a plain folder) and run gen-scenes again",
        )
    if final.exists():  # another process finished the same version number first
        shutil.rmtree(folder)
        raise ValidationError(f"{final} appeared while writing it", hint="do not run two gen-scenes at once")
    folder.rename(final)
    return man
