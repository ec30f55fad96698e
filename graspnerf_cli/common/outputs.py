"""The one check every user-named output file goes through (``--out`` of optimize and report, ``--png``,
``--figures``, ``--save``): it may not be a folder, and it may not lie in a folder that graspnerf owns.

graspnerf owns a run folder (its ``.graspnerf-run.json`` marker, or a ``manifest.json`` of a run kind),
a dataset version (a ``manifest.json`` of kind ``dataset``), a dataset's name folder (its ``v<k>``
versions) and anything below them (checkpoints, shards). Writing a file there would replace a manifest, a
shard, weights or a checkpoint, or add a file that a later ``--force`` deletes with the run; so such a
path is a UsageError (exit 2) naming the folder, and nothing is written. The store's own files
(``.verified-shards.json``, ``.lock``, run markers) are refused wherever they are.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
from collections.abc import Iterator
from pathlib import Path

from .atomic import atomic_path
from .errors import UsageError
from .locks import LOCK_NAME
from .run_kinds import BY_KIND
from .runs import MANIFEST, RUN_MARKER

OWNED_KINDS = frozenset(BY_KIND) | {"dataset"}
OWNED_NAMES = frozenset({RUN_MARKER, LOCK_NAME, ".verified-shards.json"})
_VERSION = re.compile(r"v\d+")


def _manifest_kind(folder: Path) -> str | None:
    try:
        data = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    kind = data.get("kind") if isinstance(data, dict) else None
    return kind if isinstance(kind, str) else None


def owner(folder: Path) -> str | None:
    """What graspnerf keeps in ``folder`` (a run, a dataset version, a dataset), or None for a user folder."""
    if (folder / RUN_MARKER).is_file():
        return "a run folder"
    kind = _manifest_kind(folder)
    if kind in OWNED_KINDS:
        return "a dataset version" if kind == "dataset" else f"a {BY_KIND[kind].stage} run"
    try:
        versions = [c for c in folder.iterdir() if _VERSION.fullmatch(c.name) and c.is_dir()]
    except OSError:
        return None
    if any(_manifest_kind(v) == "dataset" for v in versions):
        return "a dataset's folder in the store"
    return None


def check_output_file(path: Path, flag: str) -> Path:
    """``path`` if a file may be written there; a UsageError naming the problem otherwise."""
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"{flag} {path} is a folder", hint=f"give {flag} a file name")
    if path.name in OWNED_NAMES:
        raise UsageError(f"{flag} {path} is a file graspnerf keeps for itself", hint=f"choose another {flag}")
    _check_parents(path.parent, path, flag)
    _refuse_owned_folders(path, flag, {path.absolute().parent, path.resolve().parent})
    return path


def _check_parents(folder: Path, path: Path, flag: str) -> None:
    """The folders above an output must be folders or not exist yet: a file or a link to nothing there
    would fail half-way (the folder cannot be made)."""
    for p in (folder, *folder.parents):
        if p.is_symlink() and not p.exists():
            raise UsageError(
                f"{flag} {path}: {p} is a link to a missing folder ({os.readlink(p)})",
                hint=f"create the folder it points to, or give {flag} another path",
            )
        if p.exists() and not p.is_dir():
            raise UsageError(f"{flag} {path}: {p} is a file, not a folder", hint=f"give {flag} another path")


def check_output_folder(path: Path, flag: str) -> Path:
    """``path`` if output files may be written into it as a folder (``--figures``)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UsageError(f"{flag} {path} is a file, not a folder", hint=f"give {flag} a folder")
    _check_parents(path, path, flag)
    _refuse_owned_folders(path, flag, {path.absolute(), path.resolve()})
    return path


def _refuse_owned_folders(path: Path, flag: str, starts: set[Path]) -> None:
    for start in starts:
        for folder in (start, *start.parents):
            what = owner(folder)
            if what is not None:
                raise UsageError(
                    f"{flag} {path} lies in {what} ({folder}); refusing to write into it",
                    hint=f"write {flag} outside graspnerf's run folders and dataset store",
                )


@contextlib.contextmanager
def output_path(path: Path, flag: str) -> Iterator[Path]:
    """``atomic_path`` for a user-named output: checked first, then written to a temporary and renamed."""
    with atomic_path(check_output_file(path, flag)) as tmp:
        yield tmp
