"""`graspnerf runs list`: every finished run under the runs folder, with its lineage and key metric."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import typer

from ..common.cli_support import console, err_console, handle_errors, print_json
from ..common.errors import UsageError
from ..common.run_kinds import BY_KIND, RUN_KINDS
from . import options

runs_app = typer.Typer(
    help="List the finished runs (pretrain, transfer, ensemble, train-baseline, evaluate, declutter).",
    no_args_is_help=True,
)
PIPELINE_RUNS = (Path("quickstart-out/runs"), Path("general-out/runs"))
"""Where the pipelines put their runs: listed when no runs folder is given and ./runs does not exist."""


def _age(seconds: float) -> str:
    for unit, size in (("d", 86400), ("h", 3600), ("min", 60)):
        if seconds >= size:
            return f"{seconds / size:.0f} {unit}"
    return f"{seconds:.0f} s"


def _row(path: Path, root: Path, m: dict[str, Any], now: float) -> dict[str, Any] | None:
    kind = BY_KIND.get(str(m.get("kind")))
    if kind is None:
        return None
    lineage, metric = kind.entry(m)
    age = now - (path / "manifest.json").stat().st_mtime
    return {"kind": kind.listed_as, "name": str(path.relative_to(root)), "path": str(path), "lineage": lineage,
            "metric": metric, "age_s": round(age, 1)}  # fmt: skip


def list_runs(root: Path) -> list[dict[str, Any]]:
    """One row per folder under ``root`` holding a finished run's manifest.json, sorted by kind and name."""
    now = time.time()
    rows = []
    for mf in sorted(root.rglob("manifest.json")):
        if "checkpoints" in mf.parts:
            continue
        try:
            m = json.loads(mf.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            continue  # not a manifest graspnerf wrote (unreadable, not UTF-8, not JSON): not a run to list
        row = _row(mf.parent, root, m, now) if isinstance(m, dict) else None
        if row is not None:
            rows.append(row)
    order = [k.listed_as for k in RUN_KINDS]
    return sorted(rows, key=lambda r: (order.index(r["kind"]), r["name"]))


def _fmt_metric(row: dict[str, Any]) -> str:
    v = row["metric"]["value"]
    if v is None:
        return "n/a"
    return next(k.metric_text for k in RUN_KINDS if k.listed_as == row["kind"]).format(v)


@runs_app.command("list")
@handle_errors
def list_cmd(
    root: Path | None = typer.Option(
        None,
        "--dir",
        help="Runs folder. Default: $GRASPNERF_RUNS, else ./runs, else quickstart-out/runs and general-out/runs.",
    ),
    json_out: bool = options.json("Print JSON rows instead of a table."),
) -> None:
    """List finished runs: kind (nerf, grasp, ensemble, pick, eval, declutter), name, lineage, key metric and age.

    Key metrics: nerf = held-out PSNR, grasp = held-out top-1, ensemble = its number of members, pick =
    mean x-y distance of the argmax to the demonstrated cell on the training heightmaps (mm), eval =
    best-success mean (mm) at the last recorded step, declutter = grasp success rate.

    Without --dir and $GRASPNERF_RUNS, and no ./runs, the pipelines' quickstart-out/runs and
    general-out/runs are listed (one line on stderr says where it looked).
    """
    roots = _roots(root)
    rows = [r for d in roots for r in list_runs(d)]
    if json_out:
        print_json(rows)
        return
    where = " and ".join(str(d) for d in roots)
    if not rows:
        err_console.print(f"no finished runs in {where}")
        return
    from rich.table import Table

    table = Table(title=f"runs in {where}")
    for col in ("kind", "name", "lineage", "key metric", "age"):
        table.add_column(col, justify="right" if col in ("key metric", "age") else "left")
    for r in rows:
        table.add_row(r["kind"], r["name"], r["lineage"], _fmt_metric(r), _age(r["age_s"]))
    console.print(table)


def _roots(given: Path | None) -> list[Path]:
    """The runs folders to list: --dir, else $GRASPNERF_RUNS (each must exist), else ./runs, else
    those of PIPELINE_RUNS that exist (stderr says so); none of them is a usage error naming them all."""
    import os

    from ..common.runs import RUNS_ENV

    explicit = Path(given) if given is not None else (Path(os.environ[RUNS_ENV]) if os.environ.get(RUNS_ENV) else None)
    if explicit is not None:
        if not explicit.is_dir():
            how = "--dir" if given is not None else RUNS_ENV
            raise UsageError(f"runs folder {explicit} ({how}) does not exist", hint="pass --dir or set GRASPNERF_RUNS")
        return [explicit]
    default = Path("runs")
    if default.is_dir():
        return [default]
    found = [d for d in PIPELINE_RUNS if d.is_dir()]
    looked = ", ".join(str(d) for d in (default, *PIPELINE_RUNS))
    if not found:
        raise UsageError(
            f"no runs folder: looked in {looked}", hint="pass --dir DIR or set GRASPNERF_RUNS to the runs folder"
        )
    err_console.print(f"no ./{default}; listing {' and '.join(str(d) for d in found)} (looked in {looked})")
    return found


def register(app: typer.Typer) -> None:
    app.add_typer(runs_app, name="runs")
