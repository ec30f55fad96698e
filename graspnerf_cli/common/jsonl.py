"""One reader for the per-run JSON-lines files (results.jsonl, attempts.jsonl, metrics.jsonl, ...).

A run folder holds each such file either plain (``results.jsonl``, as a live run writes it) or gzip-
compressed beside where it would be (``results.jsonl.gz``, as `pipelines/export_results.sh` commits it).
Every reader goes through `read_jsonl_text`, so both forms read the same. `write_gzip` writes the
compressed form reproducibly: no file name and mtime 0 in the header, so the same text gives the same
bytes.
"""

from __future__ import annotations

import gzip
import io
import zlib
from pathlib import Path

from .errors import DataCorruptionError

GZ_SUFFIX = ".gz"


def jsonl_path(path: Path) -> Path:
    """``path`` if it exists, else its ``.gz`` sibling if that exists, else ``path`` (so a caller's
    FileNotFoundError still names the plain file)."""
    path = Path(path)
    if path.exists():
        return path
    gz = path.with_name(path.name + GZ_SUFFIX)
    return gz if gz.exists() else path


def jsonl_exists(path: Path) -> bool:
    """True when ``path`` or its ``.gz`` sibling is a file."""
    return jsonl_path(path).is_file()


def read_jsonl_text(path: Path, hint: str = "re-create the run") -> str:
    """The text of ``path`` or of its ``.gz`` sibling. A missing file raises FileNotFoundError (for the
    plain name); a .gz that does not decompress, or is not UTF-8, is DataCorruptionError (exit 3)."""
    real = jsonl_path(path)
    if real.name.endswith(GZ_SUFFIX):
        try:
            with gzip.open(real, "rb") as f:
                data = f.read()
        except (OSError, EOFError, zlib.error) as exc:
            raise DataCorruptionError(f"{real} is not a readable gzip file ({exc})", hint=hint) from exc
        try:
            return data.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise DataCorruptionError(f"{real} is not UTF-8 text (byte {exc.start})", hint=hint) from exc
    return real.read_text(encoding="utf-8")


def read_jsonl_lines(path: Path, hint: str = "re-create the run") -> list[str]:
    """The non-blank lines of ``path`` (plain or .gz)."""
    return [line for line in read_jsonl_text(path, hint).splitlines() if line.strip()]


def gzip_bytes(data: bytes) -> bytes:
    """``data`` gzip-compressed reproducibly (level 9, no file name, mtime 0)."""
    buf = io.BytesIO()
    with gzip.GzipFile(filename="", mode="wb", fileobj=buf, compresslevel=9, mtime=0) as f:
        f.write(data)
    return buf.getvalue()


def write_gzip(src: Path, dst: Path | None = None) -> Path:
    """Compress ``src`` into ``dst`` (default: ``src`` + .gz) reproducibly; returns ``dst``. ``src`` stays."""
    src = Path(src)
    dst = Path(dst) if dst is not None else src.with_name(src.name + GZ_SUFFIX)
    dst.write_bytes(gzip_bytes(src.read_bytes()))
    return dst
