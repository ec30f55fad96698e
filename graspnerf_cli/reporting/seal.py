"""The seal rate beside Table 1: one row per eval run (task, grasp model, method) with its best-success
error and the share of scenes whose top-1 (and any of whose top five) puts the suction cup's disc
entirely on one top face (`grasping.evaluation.metrics.seals`). Built from the Table 1 tables, so it reads the
same step; runs evaluated before the seal metric existed have no row, and without any the table is
left out."""

from __future__ import annotations

from . import listing
from .table import ROWS, Table1, has_steps

HEADER = ("task", "grasp model", "method", "views", "step", "best-success mm", "seal rate", "seal rate of 5")
TITLE = "Seal rate: the top-1 (and any of the top five) with the cup's disc on one top face, geometric"


def _method(t: Table1) -> str:
    polish = f", polish ±{t.polish_mm:g} mm" if t.polish_mm else ""
    nms = f", NMS {t.nms_mm:g} mm" if t.nms_mm else ""
    return t.method + polish + nms


def rows(tables: list[Table1]) -> list[dict]:
    out = []
    for t in tables:
        for row in ROWS:
            for col in t.columns:
                if (row, col) not in t.seal:
                    continue
                top1, of5 = t.seal[(row, col)]
                out.append(
                    {
                        "task": row,
                        "grasp model": f"{col[0]} / {col[1]}",
                        "method": _method(t),
                        "views": t.views,
                        "step": t.step if has_steps(t.method) else None,  # random: one search, no steps
                        "best-success mm": t.cells.get(("best-success", row, col)),
                        "seal rate": top1,
                        "seal rate of 5": of5,
                        "run": t.sources[(row, col)],
                    }
                )
    return out


def _cell(key: str, v) -> str:
    if v is None:
        return "-"
    if key.startswith("seal rate"):
        return f"{100 * v:.1f} %"
    if key == "best-success mm":
        return f"{v:.2f}"
    return str(v)


def to_markdown(tables: list[Table1]) -> str:
    return listing.to_markdown(TITLE, HEADER, rows(tables), _cell)


def to_csv(tables: list[Table1]) -> str:
    return listing.to_csv(HEADER, rows(tables))


def to_rich(tables: list[Table1]):
    return listing.to_rich(TITLE, HEADER, rows(tables), _cell)


def render(tables: list[Table1], fmt: str):
    """The seal table as markdown, csv or a rich Table; None when no run has seal rates, and for json
    (its Table 1 cells carry ``seal_rate`` and ``seal_rate_of_5``)."""
    if fmt == "json" or not rows(tables):
        return None
    return {"markdown": to_markdown, "csv": to_csv, "table": to_rich}[fmt](tables)
