"""Errors that the CLI turns into a one-line message and an exit code."""

from __future__ import annotations

import errno
import os
import re


class GraspNerfError(Exception):
    """A failure the user can act on. ``exit_code`` is what the CLI exits with."""

    exit_code = 1

    def __init__(self, message: str, *, hint: str | None = None):
        super().__init__(message)
        self.hint = hint

    def one_line(self) -> str:
        text = str(self)
        return f"{text} ({self.hint})" if self.hint else text


class UsageError(GraspNerfError):
    """Bad option values, unknown references, invalid configs: exit code 2."""

    exit_code = 2


class ValidationError(GraspNerfError):
    """A manifest, shard or checkpoint that does not match what it claims: exit code 2."""

    exit_code = 2


class CheckpointError(ValidationError):
    """A checkpoint that ``--resume`` cannot continue from: another run's, or one that does not fit."""


class DataCorruptionError(GraspNerfError):
    """A file whose bytes or structure do not match its manifest: exit code 3."""

    exit_code = 3


class StorageError(GraspNerfError):
    """An output could not be written: disk full, quota, file size limit, read-only file system: exit 2
    (like an unwritable --out: the user frees space or chooses another output). Nothing half-written stays."""

    exit_code = 2


_STORAGE_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS}
_STORAGE_TEXT = ("no space left", "disk quota", "file too large", "read-only file system", "file write failed")


def storage_failure(exc: BaseException, target: object) -> StorageError | None:
    """A StorageError naming ``target`` if ``exc`` is a failed write for lack of space (or a size limit),
    else None. h5py and torch report these without errno, so their text is checked too."""
    code = getattr(exc, "errno", None)
    text = str(exc).lower()
    if code in _STORAGE_ERRNOS or (isinstance(exc, (OSError, RuntimeError)) and any(t in text for t in _STORAGE_TEXT)):
        reason = os.strerror(code) if code in _STORAGE_ERRNOS else "write failed (disk full or file size limit)"
        return StorageError(f"cannot write {target}: {reason}", hint="free disk space or choose another output folder")
    return None


def one_line(exc: BaseException) -> str:
    """The first line of an exception's text, without terminal escape codes (torch puts some in)."""
    lines = [ln.strip() for ln in re.sub(r"\x1b\[[0-9;]*m", "", str(exc)).splitlines() if ln.strip()]
    if not lines:
        return type(exc).__name__
    if lines[0].endswith(":") and len(lines) > 1:  # "Error(s) in loading state_dict for X:" + the detail
        return f"{lines[0]} {lines[1]}"
    return lines[0]


class TrainingDivergedError(GraspNerfError):
    """A loss became NaN or infinite; the last good checkpoint is kept: exit code 4."""

    exit_code = 4
