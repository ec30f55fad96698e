"""The versioned dataset store: ``<store>/<name>/v<k>/`` folders and the REF syntax that names them.

REF is ``name@vK`` (that version), ``name`` (its latest complete version) or a path to a version
folder (or to a name folder, meaning its latest version). A version is complete once its
``manifest.json`` exists; runs in progress live in hidden ``.v<k>.partial`` folders that no REF sees.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from ..common.errors import UsageError
from .layout import NAME_MAX, NAME_PATTERN, SHARD_PATTERN

STORE_ENV = "GRASPNERF_DATASETS"
MANIFEST_NAME = "manifest.json"
NAME_RE = re.compile(NAME_PATTERN)
SHARD_RE = re.compile(SHARD_PATTERN)
_VERSION_RE = re.compile(r"^v(\d+)$")
_PARTIAL_RE = re.compile(r"^\.v(\d+)\.partial$")
_REF_RE = re.compile(r"^(?P<name>[A-Za-z0-9][A-Za-z0-9._-]*)(?:@v(?P<version>\d+))?$")


def default_store() -> Path:
    """$GRASPNERF_DATASETS if set, else ./datasets."""
    return Path(os.environ.get(STORE_ENV) or "datasets")


@dataclass(frozen=True)
class DatasetRef:
    """A resolved REF: the dataset name, its version number and the version folder."""

    name: str
    version: int
    path: Path

    def __str__(self) -> str:
        return f"{self.name}@v{self.version}"


def check_name(name: str) -> str:
    if not isinstance(name, str) or not NAME_RE.match(name) or len(name) > NAME_MAX:
        raise UsageError(
            f"invalid dataset name {name!r}", hint="use letters, digits, '.', '_' and '-', not starting with '.'"
        )
    return name


def shard_path(folder: Path, file: str) -> Path:
    """The shard ``file`` of the version folder ``folder``, confined to it: a bare shard-NNNNN.h5 name, and
    not a symbolic link that leads out of the folder. Errors name the shard, never the outside file."""
    from ..common.errors import DataCorruptionError

    folder = Path(folder)
    if not isinstance(file, str) or not SHARD_RE.match(file):
        raise DataCorruptionError(
            f"{folder / MANIFEST_NAME}: shard name {str(file)[:80]!r} is not a bare shard-NNNNN.h5 file name",
            hint="the manifest was edited; regenerate the dataset",
        )
    path = folder / file
    if path.is_symlink():
        real, base = os.path.realpath(path), os.path.realpath(folder)
        if os.path.dirname(real) != base:
            raise DataCorruptionError(
                f"shard {path} is a symbolic link that leads out of its version folder",
                hint="shards must be files inside the version folder; regenerate the dataset",
            )
    return path


def version_dir(store: Path, name: str, version: int) -> Path:
    return Path(store) / name / f"v{version}"


def partial_dir(store: Path, name: str, version: int) -> Path:
    return Path(store) / name / f".v{version}.partial"


def complete_versions(store: Path, name: str) -> list[int]:
    """Version numbers of ``name`` that have a manifest, ascending."""
    return sorted(_numbered(Path(store) / name, _VERSION_RE, require_manifest=True))


def partial_versions(store: Path, name: str) -> list[int]:
    return sorted(_numbered(Path(store) / name, _PARTIAL_RE, require_manifest=False))


def _numbered(folder: Path, pattern: re.Pattern[str], *, require_manifest: bool) -> list[int]:
    if not folder.is_dir():
        return []
    found = []
    for child in folder.iterdir():
        m = pattern.match(child.name)
        if m and child.is_dir() and (not require_manifest or (child / MANIFEST_NAME).is_file()):
            found.append(int(m.group(1)))
    return found


def dataset_names(store: Path) -> list[str]:
    store = Path(store)
    if not store.is_dir():
        return []
    return sorted(p.name for p in store.iterdir() if p.is_dir() and complete_versions(store, p.name))


def resolve_ref(ref: str | os.PathLike[str], store: Path | None = None) -> DatasetRef:
    """Turn REF into a DatasetRef; raise UsageError naming what was not found."""
    store = (Path(store) if store is not None else default_store()).absolute()
    text = os.fspath(ref)
    m = _REF_RE.match(text)
    # A bare name is looked up in the store first; anything else (or a name absent there) as a path.
    if m and (store / m.group("name")).is_dir():
        return _from_store(store, m.group("name"), m.group("version"))
    path = Path(text)
    if path.is_dir():
        return _from_path(path)
    if m:
        raise UsageError(
            f"no dataset {m.group('name')!r} in store {store}",
            hint="see `graspnerf datasets list --out DIR`, or pass a version folder path",
        )
    raise UsageError(f"{text!r} is neither a dataset REF (name or name@vK) nor a folder")


def _from_store(store: Path, name: str, version: str | None) -> DatasetRef:
    versions = complete_versions(store, name)
    if not versions:
        raise UsageError(f"dataset {name!r} in {store} has no complete version", hint="run gen-scenes again")
    if version is None:
        k = versions[-1]
    else:
        k = int(version)
        if k not in versions:
            have = ", ".join(f"v{v}" for v in versions)
            raise UsageError(f"dataset {name!r} has no version v{k}", hint=f"versions: {have}")
    return DatasetRef(name, k, version_dir(store, name, k))


def _from_path(path: Path) -> DatasetRef:
    path = path.resolve()
    if (path / MANIFEST_NAME).is_file():
        # A folder may have been copied or renamed: its manifest says which name and version it is.
        from .manifest import load_manifest

        man = load_manifest(path / MANIFEST_NAME)  # validates the name: it never reaches a path unchecked
        return DatasetRef(man.name, man.version, path)
    versions = complete_versions(path.parent, path.name)
    if versions:
        return DatasetRef(path.name, versions[-1], version_dir(path.parent, path.name, versions[-1]))
    raise UsageError(f"{path} holds no {MANIFEST_NAME}", hint="pass a version folder such as .../multi-B-train/v1")
