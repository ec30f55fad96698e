"""Silence C libraries that print on the process's own descriptors (pybullet's "pybullet build time:
..." line, which goes to stderr, on every command that touches data).

Redirects the file descriptors themselves, not only ``sys.stdout``/``sys.stderr``: the line comes from
C. The C library's buffers are flushed before the descriptors are restored, or a pipe would still get
a buffered line at exit.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator


def _flush_c_stdout() -> None:
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # pragma: no cover - no C library to flush (non-POSIX)
        pass


@contextlib.contextmanager
def quiet_fds(fds: tuple[int, ...] = (1, 2)) -> Iterator[None]:
    """Send whatever C code writes to ``fds`` inside the block to /dev/null (Python's streams are
    flushed first, so nothing of ours is lost)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, ValueError):  # pragma: no cover - closed or replaced stream
            pass
    _flush_c_stdout()
    saved = {}
    try:
        for fd in fds:
            saved[fd] = os.dup(fd)
    except OSError:  # pragma: no cover - a descriptor is not open at all
        for s in saved.values():
            os.close(s)
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in fds:
            os.dup2(devnull, fd)
        yield
    finally:
        _flush_c_stdout()
        for fd, s in saved.items():
            os.dup2(s, fd)
            os.close(s)
        os.close(devnull)
