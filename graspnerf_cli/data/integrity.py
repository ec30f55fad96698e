"""sha256 of every shard, checked when a stage opens a dataset for training or evaluation.

Hashing is done once per shard file: a successful check is recorded in ``<store>/.verified-shards.json``
(for a version folder inside a store, ``<store>/<name>/v<k>``)
under the shard's absolute path with its (size, mtime_ns, ctime_ns, inode) and the sha256 it matched. A later open
whose stat and manifest hash are the same skips the hash; any change to the file (a rewrite, a copy, a
touch) changes the stat and the shard is hashed again. The cache is an optimisation only: when it cannot
be read or written (a read-only store) every open hashes, with a one-line warning, and nothing fails
because of it.
Cost: docs/RELIABILITY.md.
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path
from typing import Any

from ..common.atomic import sha256_file, write_json_atomic
from ..common.errors import DataCorruptionError, StorageError
from .manifest import DatasetManifest
from .store import DatasetRef, shard_path

CACHE_NAME = ".verified-shards.json"
_CACHE_VERSION = 1


def cache_path(ref: DatasetRef) -> Path | None:
    """The cache file of the store that holds the version (``<store>/<name>/v<k>``); None for a version
    folder that does not sit in a store's layout (copied elsewhere): it is hashed on every open."""
    folder = Path(ref.path).absolute()
    if folder.name != f"v{ref.version}" or folder.parent.name != ref.name:
        return None
    return folder.parent.parent / CACHE_NAME


def _stat_key(st: os.stat_result) -> dict[str, int]:
    # ctime too: unlike mtime it cannot be set back by hand, so an in-place edit is always re-hashed
    return {"size": st.st_size, "mtime_ns": st.st_mtime_ns, "ctime_ns": st.st_ctime_ns, "inode": st.st_ino}


def _read_cache(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return {}
    if not isinstance(data, dict) or data.get("version") != _CACHE_VERSION or not isinstance(data.get("shards"), dict):
        return {}
    return data["shards"]


def verify_shard_bytes(ref: DatasetRef, manifest: DatasetManifest) -> int:
    """Check every shard's size and sha256 against the manifest; returns how many were hashed (not cached)."""
    cpath = cache_path(ref)
    cache = _read_cache(cpath) if cpath is not None else {}
    hashed = 0
    for entry in manifest.shards:
        path = shard_path(ref.path, entry.file)
        try:
            st = path.stat()
        except FileNotFoundError:
            raise DataCorruptionError(
                f"shard {path} is missing", hint="the dataset version is incomplete; regenerate it"
            ) from None
        key = str(path.absolute())
        seen = cache.get(key)
        if isinstance(seen, dict) and seen == {**_stat_key(st), "sha256": entry.sha256}:
            continue
        if st.st_size != entry.bytes:
            raise DataCorruptionError(
                f"shard {path} has {st.st_size} bytes but its manifest says {entry.bytes} (truncated or replaced)",
                hint=f"regenerate {ref.name} (gen-scenes with the same options)",
            )
        if sha256_file(path) != entry.sha256:
            raise DataCorruptionError(
                f"shard {path} does not match the sha256 in its manifest (its bytes changed after gen-scenes wrote it)",
                hint=f"run `graspnerf datasets verify {ref}`, then regenerate {ref.name} (gen-scenes, same options)",
            )
        hashed += 1
        cache[key] = {**_stat_key(path.stat()), "sha256": entry.sha256}
    if hashed and cpath is not None:
        _write_cache(cpath, cache)
    return hashed


def _write_cache(path: Path, cache: dict[str, Any]) -> None:
    kept = {k: v for k, v in cache.items() if os.path.exists(k)}
    try:
        write_json_atomic(path, {"version": _CACHE_VERSION, "shards": dict(sorted(kept.items()))})
    except (OSError, StorageError) as exc:  # a read-only or full store: the check was done, not remembered
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc).rsplit(": ", 1)[-1]
        warnings.warn(
            f"cannot write the verification cache {path} ({reason}): the shards were checked, and will be "
            "hashed again on every open",
            stacklevel=2,
        )
