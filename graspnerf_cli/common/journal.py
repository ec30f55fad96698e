"""An append-only JSON-lines file that keeps a stage's finished items across kills.

The first line is a header, ``{"journal": WHAT, "fingerprint": FP}``: the run fingerprint the entries
belong to. Every further line is one JSON object (one finished item), appended with one ``write``, then
flushed and fsynced, so an entry that was reported finished is on disk. A kill in the middle of a write
leaves a last line without its newline: `read_journal` recognises that tail and discards it, and
`Journal.open` cuts it off before appending, so the item is simply done again. A line that ends with
its newline but is not a JSON object was damaged afterwards: that is corrupt data (exit 3), never
skipped in silence.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import DataCorruptionError, storage_failure


@dataclass
class JournalState:
    """What a journal file holds: its header's fingerprint, the complete entry lines (raw text, without
    the newline), how many bytes they take with the header, and whether a torn last line was dropped."""

    fingerprint: str | None
    entries: list[str] = field(default_factory=list)
    valid_bytes: int = 0
    torn_tail: bool = False


def read_journal(path: Path, what: str) -> JournalState | None:
    """The journal at ``path``, or None when there is none (no file, or not even a complete header)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    except IsADirectoryError as exc:
        raise DataCorruptionError(f"{path} is a folder, not a journal", hint="remove it or pass --force") from exc
    *lines, tail = data.split(b"\n")  # ``tail`` is what follows the last newline: empty unless torn
    if not lines:
        return None  # killed while writing the header: nothing was finished
    offset = 0
    parsed: list[str] = []
    for number, raw in enumerate(lines, 1):
        try:
            text = raw.decode("utf-8")
            obj = json.loads(text)
        except (UnicodeDecodeError, ValueError) as exc:
            raise DataCorruptionError(
                f"{path} line {number} is not a JSON object", hint="delete the file or pass --force to start over"
            ) from exc
        if not isinstance(obj, dict):
            raise DataCorruptionError(
                f"{path} line {number} is not a JSON object", hint="delete the file or pass --force to start over"
            )
        if number == 1:
            if obj.get("journal") != what or not isinstance(obj.get("fingerprint"), str):
                raise DataCorruptionError(
                    f"{path} does not start with a {what} header", hint="delete the file or pass --force to start over"
                )
            header = obj
        else:
            parsed.append(text)
        offset += len(raw) + 1
    return JournalState(header["fingerprint"], parsed, offset, torn_tail=bool(tail))


class Journal:
    """An open journal for appending (`Journal.open`); every `append` is on disk when it returns."""

    def __init__(self, path: Path, handle: Any):
        self.path = Path(path)
        self._f = handle

    @classmethod
    def open(cls, path: Path, what: str, fingerprint: str, state: JournalState | None) -> Journal:
        """Continue ``state`` (cut back to its complete lines) or, when it is None, start a new journal."""
        path = Path(path)
        try:
            if state is None:
                f = open(path, "wb")
                journal = cls(path, f)
                journal._write({"journal": what, "fingerprint": fingerprint})
                _fsync_dir(path.parent)
            else:
                f = open(path, "r+b")
                f.truncate(state.valid_bytes)  # a torn last line goes; new entries follow the last complete one
                f.seek(state.valid_bytes)
                os.fsync(f.fileno())
                journal = cls(path, f)
        except OSError as exc:
            full = storage_failure(exc, path)
            if full is not None:
                raise full from exc
            raise
        return journal

    def append_line(self, line: str) -> None:
        """Append one entry (a JSON object's text, no newline) durably."""
        self._write_bytes(line.encode("utf-8") + b"\n")

    def _write(self, obj: dict[str, Any]) -> None:
        self._write_bytes(json.dumps(obj).encode("utf-8") + b"\n")

    def _write_bytes(self, data: bytes) -> None:
        try:
            self._f.write(data)
            self._f.flush()
            os.fsync(self._f.fileno())
        except OSError as exc:
            full = storage_failure(exc, self.path)
            if full is not None:
                raise full from exc
            raise

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()


def _fsync_dir(folder: Path) -> None:
    """Make a new file's name durable too (its folder's entry)."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
