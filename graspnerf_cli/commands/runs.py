"""`graspnerf runs list`: every finished run under the runs folder, with its lineage and key metric."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import typer

from ..common.cli_support import console, err_console, handle_errors, print_json
from ..common.errors import UsageError
from . import options

runs_app = typer.Typer(
    help="List the finished runs (pretrain, transfer, ensemble, train-baseline, evaluate, declutter).",
    no_args_is_help=True,
)
KINDS = {
    "backbone": "nerf",
    "grasp_model": "grasp",
    "grasp_ensemble": "ensemble",
    "pick_model": "pick",
    "eval": "eval",
    "declutter": "declutter",
}
"""Every run kind a stage writes (manifest.json's ``kind``) -> its name in the listing, in listing order."""
PIPELINE_RUNS = (Path("quickstart-out/runs"), Path("general-out/runs"))
"""Where the pipelines put their runs: listed when no runs folder is given and ./runs does not exist."""


def _age(seconds: float) -> str:
    for unit, size in (("d", 86400), ("h", 3600), ("min", 60)):
        if seconds >= size:
            return f"{seconds / size:.0f} {unit}"
    return f"{seconds:.0f} s"


def _row(path: Path, root: Path, m: dict[str, Any], now: float) -> dict[str, Any] | None:
    kind = KINDS.get(str(m.get("kind")))
    if kind is None:
        return None
    if kind == "nerf":
        lineage = "data " + ", ".join(Path(d.get("path", "?")).name if "ref" not in d else d["ref"]
                                      for d in m.get("datasets", []))  # fmt: skip
        psnr = (m.get("metrics") or {}).get("heldout_psnr")
        metric = {"name": "heldout_psnr_db", "value": psnr}
    elif kind == "grasp":
        bb = (m.get("backbone") or {}).get("path")
        ds = m.get("dataset") or {}
        lineage = f"backbone {Path(bb).name if bb else 'none'}, data {ds.get('ref', ds.get('path', '?'))}"
        metric = {"name": "heldout_top1", "value": (m.get("heldout") or {}).get("top1")}
    elif kind == "ensemble":
        members = m.get("members") or []
        names = ", ".join(Path(str(x.get("path", "?"))).name for x in members)
        lineage = f"mean Θ of {len(members)} grasp models: {names}"
        metric = {"name": "members", "value": len(members)}
    elif kind == "declutter":
        model = m.get("model") or {}
        name = Path(model["path"]).name if model.get("path") else "oracle"
        lineage = f"model {name}, set {m.get('object_set')}, {m.get('method')} {m.get('views')}v, {m.get('episodes')} episodes"
        metric = {"name": "grasp_success_rate", "value": (m.get("summary") or {}).get("grasp_success_rate")}
    elif kind == "pick":  # train-baseline transporter
        ds = m.get("dataset") or {}
        lineage = f"transporter, data {ds.get('ref', ds.get('path', '?'))}, {m.get('demos')} demos"
        metric = {"name": "train_top1_mm", "value": m.get("train_top1_mm")}
    else:
        model = m.get("model") or {}
        lineage = (
            f"model {Path(model.get('path', '?')).name} ({model.get('head')} / {model.get('backbone')}), "
            f"data {(m.get('dataset') or {}).get('ref')}, {m.get('method')} {m.get('views')}v"
        )
        steps = (m.get("summary") or {}).get("steps") or [{}]
        metric = {"name": "best_success_mean_mm", "value": (steps[-1].get("best_success") or {}).get("mean_mm")}
    age = now - (path / "manifest.json").stat().st_mtime
    return {"kind": kind, "name": str(path.relative_to(root)), "path": str(path), "lineage": lineage,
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
        except (OSError, json.JSONDecodeError):
            continue
        row = _row(mf.parent, root, m, now) if isinstance(m, dict) else None
        if row is not None:
            rows.append(row)
    order = list(KINDS.values())
    return sorted(rows, key=lambda r: (order.index(r["kind"]), r["name"]))


def _fmt_metric(metric: dict[str, Any]) -> str:
    v = metric["value"]
    if v is None:
        return "n/a"
    return {"heldout_psnr_db": f"{v:.2f} dB PSNR", "heldout_top1": f"top-1 {v:.1%}",
            "best_success_mean_mm": f"{v:.1f} mm best-success",
            "train_top1_mm": f"{v:.1f} mm argmax-to-demo (train)", "members": f"{v} members",
            "grasp_success_rate": f"GSR {v:.1%}"}[metric["name"]]  # fmt: skip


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
        table.add_row(r["kind"], r["name"], r["lineage"], _fmt_metric(r["metric"]), _age(r["age_s"]))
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
