"""Errors that the CLI turns into a one-line message and an exit code."""

from __future__ import annotations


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


class DataCorruptionError(GraspNerfError):
    """A file whose bytes or structure do not match its manifest: exit code 3."""

    exit_code = 3


class TrainingDivergedError(GraspNerfError):
    """A loss became NaN or infinite; the last good checkpoint is kept: exit code 4."""

    exit_code = 4
