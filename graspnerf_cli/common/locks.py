"""Exclusive folder locks: one stage at a time per run folder or dataset name.

``fcntl.flock`` on a lock file inside the folder. The kernel drops the lock when the holder's file
descriptor closes, so a process killed with SIGKILL never leaves a stale lock behind. A second process
does not wait: it fails at once with a UsageError (exit 2) naming the holder's pid.
"""

from __future__ import annotations

import errno
import fcntl
import os
import stat
import time
from pathlib import Path

from .errors import UsageError

LOCK_NAME = ".lock"


class FolderLock:
    """``with FolderLock(folder, what):`` holds an exclusive lock on ``folder/.lock``."""

    def __init__(self, folder: Path, what: str = "folder"):
        self.folder = Path(folder)
        self.what = what
        self.fd: int | None = None

    @property
    def path(self) -> Path:
        return self.folder / LOCK_NAME

    def acquire(self) -> FolderLock:
        if self.fd is not None:
            return self
        try:
            # O_NOFOLLOW: a symbolic link planted as .lock must not make us truncate whatever it points at
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | os.O_NOFOLLOW, 0o644)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise _not_a_lock_file(self.path, "a symbolic link") from exc
            raise UsageError(f"cannot create lock file in {self.folder}: {exc.strerror}") from exc
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_nlink != 1:
            os.close(fd)
            raise _not_a_lock_file(self.path, "not a regular file" if not stat.S_ISREG(st.st_mode) else "a hard link")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _wait_for_pid(fd)
            os.close(fd)
            who = f"pid {holder}" if holder else "another process"
            raise UsageError(
                f"{self.what} {self.folder} is locked by {who} (another graspnerf command is writing it)",
                hint="wait until it finishes, or choose another output",
            ) from None
        except BaseException:
            os.close(fd)
            raise
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self.fd = fd
        return self

    def release(self) -> None:
        if self.fd is not None:
            fd, self.fd = self.fd, None
            os.close(fd)  # closing the descriptor drops the flock

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def _not_a_lock_file(path: Path, what: str) -> UsageError:
    return UsageError(
        f"lock file {path} is {what}; refusing to write through it",
        hint="delete it (graspnerf creates its own), or choose another output",
    )


def _wait_for_pid(fd: int, tries: int = 20, pause_s: float = 0.01) -> int | None:
    # The holder writes its pid just after taking the flock; a racing second process may look in between.
    for _ in range(tries):
        holder = _read_pid(fd)
        if holder:
            return holder
        time.sleep(pause_s)
    return None


def _read_pid(fd: int) -> int | None:
    try:
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        return int(text) if text.isdigit() else None
    except OSError:
        return None
