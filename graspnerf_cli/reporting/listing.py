"""A table of one row per run (the declutter and seal tables): rows are dicts keyed by the header's
names, ``cell(key, value)`` formats one value; the first three columns are labels, the rest numbers."""

from __future__ import annotations

import csv
import io
from collections.abc import Callable, Sequence

Cell = Callable[[str, object], str]


def to_markdown(title: str, header: Sequence[str], rows: list[dict], cell: Cell) -> str:
    lines = [f"### {title}\n", "| " + " | ".join(header) + " |", "|---|---|---|" + "---:|" * (len(header) - 3)]
    for r in rows:
        lines.append("| " + " | ".join(cell(k, r[k]) for k in header) + " |")
    return "\n".join(lines) + "\n"


def to_csv(header: Sequence[str], rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow(["" if r[k] is None else r[k] for k in header])
    return buf.getvalue()


def to_rich(title: str, header: Sequence[str], rows: list[dict], cell: Cell):
    from rich.table import Table

    t = Table(title=title, title_justify="left")
    for i, h in enumerate(header):
        t.add_column(h, justify="left" if i < 3 else "right")
    for r in rows:
        t.add_row(*(cell(k, r[k]) for k in header))
    return t
