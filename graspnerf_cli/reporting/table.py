"""The paper's Table 1 from eval runs: mean translation error (mm) per task × (grasp head × backbone).

Rows are the tasks so, mo-A, mo-B, mo-C; the column groups are single-grasp and multi-grasp, each
split into no-NeRF, single-NeRF and multi-NeRF, then the columns of a fused NeRF backbone where a run
fills them (e.g. multi-grasp × fused multi-NeRF), then the Transporter (RGB-D) baseline's group, split
by the task it was trained on (single-grasp, multi-grasp data); a best-success block and a lowest-from-5 block; the
best (lowest) of each row is bold; cells without a run are blank. Labels come from the manifests.
One table is built per (method, objective, `--nms-mm`, `--polish-mm`, scene set); where runs of one
such group would fill a cell twice, the group is split by what tells those runs apart (the model, the
dataset version, a config field such as `--candidates`) and each part is a table titled by it. The
cells are at the last recorded step.
Each cell also keeps its run's seal rates, which `reporting.seal` lists run by run.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
from dataclasses import dataclass, field

from ..common.errors import UsageError
from .runs import EvalRun

ROWS = ("so", "mo-A", "mo-B", "mo-C")
HEADS = ("single-grasp", "multi-grasp")
BACKBONES = ("no-NeRF", "single-NeRF", "multi-NeRF")
COLUMNS = tuple((h, b) for h in HEADS for b in BACKBONES)
FUSED_COLUMNS = tuple((h, f"fused {b}") for h in HEADS for b in BACKBONES[1:])
"""Θ transferred from a fused NeRF (conditioned on all views at once); shown only when some eval run fills it."""
PICK_HEAD = "Transporter (RGB-D)"  # grasping/lineage.py: the baseline that sees depth, by training task
PICK_COLUMNS = tuple((PICK_HEAD, h) for h in HEADS)
"""The Transporter baseline's column group; shown only when some eval run fills it."""
BLOCKS = ("best-success", "lowest-from-5")
STEPLESS_METHODS = ("random",)
"""Methods whose recorded steps are one search (all records equal): their tables and figures show no step."""
SMOKE_PRESET = "smoke"
SMOKE_NOTE = "smoke: not a result"


def has_steps(method: str) -> bool:
    return method not in STEPLESS_METHODS


@dataclass(frozen=True)
class Provenance:
    """Where a table's numbers come from: the runs' presets, scenes per task, objective, graspnerf
    versions and creation dates."""

    presets: tuple[str, ...]
    scenes: dict[str, str]  # task row -> scenes evaluated per run ("50", or "20-50" when runs differ)
    views: int
    versions: tuple[str, ...]
    dates: tuple[str, str]  # first and last run's creation date (UTC, YYYY-MM-DD)

    @property
    def smoke(self) -> bool:
        return SMOKE_PRESET in self.presets

    def line(self) -> str:
        scenes = ", ".join(f"{row} {n}" for row, n in self.scenes.items())
        first, last = self.dates
        when = first if first == last else f"{first} to {last}"
        return (
            f"preset {', '.join(self.presets)}; scenes per task: {scenes}; {self.views}-view(s) objective; "
            f"runs made {when} by graspnerf {', '.join(self.versions)}"
        )

    @classmethod
    def of(cls, runs: list[EvalRun], views: int) -> Provenance:
        scenes: dict[str, str] = {}
        for row in ROWS:
            counts = sorted({len(r.manifest.scenes) for r in runs if r.manifest.task_label == row})
            if counts:
                scenes[row] = str(counts[0]) if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"
        dates = sorted(r.manifest.created_utc[:10] for r in runs)
        return cls(
            presets=tuple(sorted({r.manifest.preset for r in runs})),
            scenes=scenes,
            views=views,
            versions=tuple(sorted({r.manifest.graspnerf_version for r in runs})),
            dates=(dates[0], dates[-1]) if dates else ("?", "?"),
        )


def code_commit() -> str:
    """The commit of the graspnerf code running now (``git rev-parse``; "+modified" when the checkout
    differs from it), or "unknown" outside a git checkout."""
    import subprocess
    from pathlib import Path

    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=here, capture_output=True, text=True,
                              timeout=10)  # fmt: skip
        if head.returncode != 0:
            return "unknown (not a git checkout)"
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", str(here.parent)],
                               cwd=here, capture_output=True, text=True, timeout=30)  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return "unknown (git not available)"
    return head.stdout.strip() + ("+modified" if dirty.stdout.strip() else "")


def report_header(tables: list[Table1]) -> str:
    """The markdown lines that open a report: the code's version and commit, and the day it was written."""
    import datetime as dt

    from .. import __version__

    today = dt.datetime.now(dt.timezone.utc).date().isoformat()
    smoke = any(t.provenance is not None and t.provenance.smoke for t in tables)
    lines = [f"Report written {today} by graspnerf {__version__} at commit {code_commit()}."]
    if smoke:
        lines.append(f"Tables marked *{SMOKE_NOTE}* come from `--preset smoke` runs: they prove the wiring only.")
    return "\n".join(lines) + "\n\n"


@dataclass
class Table1:
    """``cells[(block, row, column)]`` = mean mm; ``uniform[row]`` = mean mm of a random candidate."""

    method: str
    views: int
    step: int
    nms_mm: float = 0.0  # the top five's minimum spacing (`--nms-mm`); 0: the paper's top five
    polish_mm: float = 0.0  # the final line search's half-width along d (`--polish-mm`); 0: none, the paper
    scenes: str = "test"  # which scene set of each task (`scene_set`): one table per set
    variant: str = ""  # what sets this table's runs apart from another table's of the same group
    cells: dict[tuple[str, str, tuple[str, str]], float] = field(default_factory=dict)
    stats: dict[tuple[str, str, tuple[str, str]], dict] = field(default_factory=dict)
    sources: dict[tuple[str, tuple[str, str]], str] = field(default_factory=dict)
    uniform: dict[str, float] = field(default_factory=dict)
    columns: tuple[tuple[str, str], ...] = COLUMNS
    # (row, column) -> (seal rate of the top-1, share of scenes with a seal among the top five); runs
    # evaluated before the seal metric existed have none
    seal: dict[tuple[str, tuple[str, str]], tuple[float, float | None]] = field(default_factory=dict)
    provenance: Provenance | None = None

    @property
    def title(self) -> str:
        view = "1-view" if self.views == 1 else "3-views"
        nms = f", top five at least {self.nms_mm:g} mm apart" if self.nms_mm else ""
        pol = f", polished ±{self.polish_mm:g} mm along d" if self.polish_mm else ""
        on = "" if self.scenes == "test" else f", {self.scenes} scenes"
        variant = f" ({self.variant})" if self.variant else ""
        at = f", after step {self.step}" if has_steps(self.method) else ""
        smoke = f" ({SMOKE_NOTE})" if self.provenance is not None and self.provenance.smoke else ""
        return (
            f"Table 1: mean translation error (mm), {self.method}, {view} objective{at}{pol}{nms}{on}{variant}{smoke}"
        )

    def best_column(self, block: str, row: str) -> tuple[str, str] | None:
        vals = {c: self.cells[(block, row, c)] for c in self.columns if (block, row, c) in self.cells}
        return min(vals, key=vals.get) if vals else None


def scene_set(dataset_ref: str) -> str:
    """The scene set of a task's dataset: the last dash-separated part of its name ('multi-A-val' ->
    'val', 'single-test' -> 'test', 'multi-B-val2' -> 'val2'), so validation and test runs of one
    model make two tables instead of filling one cell twice."""
    return dataset_ref.split("@")[0].rsplit("-", 1)[-1]


def _features(r: EvalRun) -> dict[str, str]:
    """What a run's table could be told apart by, besides the group key: model, dataset version, config."""
    m = r.manifest
    out = {"model": m.model.fingerprint, "data": m.dataset.ref}
    for k, v in sorted(m.config.model_dump(mode="json").items()):
        if k not in ("method", "views", "nms_mm", "polish_mm"):
            out[k] = json.dumps(v, sort_keys=True)
    return out


def _cell(r: EvalRun) -> tuple[str, tuple[str, str]]:
    return r.manifest.task_label, r.column


def _split_variants(members: list[EvalRun]) -> list[tuple[str, list[EvalRun]]]:
    """The group as one part, or, where two runs would fill one cell, one part per value of the fields
    in which such runs differ; each part is (its label, its runs)."""
    by_cell: dict[tuple[str, tuple[str, str]], list[EvalRun]] = {}
    for r in members:
        by_cell.setdefault(_cell(r), []).append(r)
    feats = {id(r): _features(r) for r in members}
    fields: list[str] = []
    for runs in by_cell.values():
        if len(runs) < 2:
            continue
        differ = [k for k in feats[id(runs[0])] if len({feats[id(r)][k] for r in runs}) > 1]
        if not differ and len({r.path.parent for r in runs}) == len(runs):
            differ = ["folder"]  # the same evaluation repeated (e.g. two quickstart runs): one table per folder
        fields += [k for k in differ if k not in fields]
    if not fields:
        return [("", members)]
    parents = [r.path.parent.parts for r in members]
    common = 0
    while all(len(p) > common and p[common] == parents[0][common] for p in parents):
        common += 1
    names: dict[str, str] = {}  # model fingerprint -> short name, unique within the group
    for r in members:
        label = r.manifest.model.name
        taken = {v for f, v in names.items() if f != r.manifest.model.fingerprint}
        names.setdefault(
            r.manifest.model.fingerprint, label if label not in taken else f"{label} {r.manifest.model.fingerprint[:8]}"
        )
    order = ["model", "data"] + sorted(f for f in fields if f not in ("model", "data", "folder")) + ["folder"]
    parts: dict[str, list[EvalRun]] = {}
    for r in members:
        f = feats[id(r)]
        bits = []
        for k in order:
            if k not in fields:
                continue
            if k == "model":
                bits.append(f"model {names[r.manifest.model.fingerprint]}")
            elif k == "data":
                bits.append(f"data {r.manifest.dataset.ref}")
            elif k == "folder":
                bits.append(f"folder {'/'.join(r.path.parent.parts[common:]) or r.path.parent.name}")
            else:
                bits.append(f"{k} {json.loads(f[k])}")
        parts.setdefault(", ".join(bits), []).append(r)
    if len(parts) == 1:
        return sorted(parts.items())  # nothing told them apart: _fill names the two runs
    out = []
    for label, part in sorted(parts.items()):  # a part may still fill a cell twice: split it by what is left
        out += [(", ".join(x for x in (label, sub) if x), runs) for sub, runs in _split_variants(part)]
    return out


def build_tables(runs: list[EvalRun], step: int | None = None) -> list[Table1]:
    """Group runs by (method, views, NMS radius, polish, scene set); split a group whose runs would fill
    one cell twice by what tells them apart; fill each table's cells. Two runs that differ in nothing
    that a table shows, for one cell, are an error."""
    groups: dict[tuple[str, int, float, float, str], list[EvalRun]] = {}
    for r in runs:
        c = r.manifest.config
        key = (r.manifest.method, r.manifest.views, c.nms_mm, c.polish_mm, scene_set(r.manifest.dataset.ref))
        groups.setdefault(key, []).append(r)
    order = {"gradient": 0, "cem": 1, "random": 2}
    columns = COLUMNS + tuple(c for c in FUSED_COLUMNS + PICK_COLUMNS if any(r.column == c for r in runs))
    tables = []
    ranked = sorted(
        groups.items(),
        key=lambda kv: (kv[0][4] != "test", kv[0][4], order.get(kv[0][0], 9), -kv[0][1], kv[0][3], kv[0][2]),
    )
    for (method, views, nms_mm, polish_mm, scenes), group in ranked:
        for variant, members in _split_variants(group):
            tables.append(
                _fill(
                    Table1(
                        method=method,
                        views=views,
                        step=0,
                        nms_mm=nms_mm,
                        polish_mm=polish_mm,
                        scenes=scenes,
                        variant=variant,
                        columns=columns,
                    ),
                    members,
                    step,
                )
            )
    return tables


def _fill(t: Table1, members: list[EvalRun], step: int | None) -> Table1:
    at = step if step is not None else min(r.manifest.config.record[-1] for r in members)
    t.step = at
    uniform: dict[str, list[float]] = {}
    for r in members:
        m = r.manifest
        row, col = _cell(r)
        if col not in t.columns or row not in ROWS:
            continue  # e.g. a mixed-NeRF backbone: not a Table 1 column (the json output keeps it)
        if (row, col) in t.sources:
            nms, pol = t.nms_mm, t.polish_mm
            raise UsageError(
                f"two eval runs fill the same cell ({row}, {col[0]}/{col[1]}, {t.method}, {t.views}-view"
                f"{f', NMS {nms:g} mm' if nms else ''}{f', polish {pol:g} mm' if pol else ''}) and differ in nothing "
                f"a table is keyed by: {t.sources[(row, col)]} and {r.path}",
                hint="pass only one of them",
            )
        by_step = {s.step: s for s in m.summary.steps}
        if at not in by_step:
            raise UsageError(f"eval run {r.path} has no record at step {at}", hint="choose --step among its records")
        s = by_step[at]
        for block, stats in (("best-success", s.best_success), ("lowest-from-5", s.lowest_from_5)):
            t.cells[(block, row, col)] = stats.mean_mm
            t.stats[(block, row, col)] = stats.model_dump()
        t.sources[(row, col)] = str(r.path)
        if s.seal_rate is not None:
            t.seal[(row, col)] = (s.seal_rate, s.seal_rate_of_5)
        uniform.setdefault(row, []).append(m.summary.random_candidate.mean_mm)
    t.uniform = {row: sum(v) / len(v) for row, v in uniform.items()}
    t.provenance = Provenance.of(members, t.views)
    return t


def _fmt(v: float | None) -> str:
    return "" if v is None else f"{v:.2f}"


def _rows(t: Table1, block: str):
    for row in ROWS:
        best = t.best_column(block, row)
        yield row, [(t.cells.get((block, row, c)), c == best) for c in t.columns]


def to_markdown(tables: list[Table1]) -> str:
    out = []
    for t in tables:
        header = "| task | " + " | ".join(f"{h} {b}" for h, b in t.columns) + " | random candidate |"
        sep = "|---|" + "---:|" * (len(t.columns) + 1)
        out.append(f"### {t.title}\n")
        if t.provenance is not None:
            out.append(f"{t.provenance.line()}\n")
        for block in BLOCKS:
            out += [f"**{block}**\n", header, sep]
            for row, cells in _rows(t, block):
                vals = [f"**{_fmt(v)}**" if best and v is not None else _fmt(v) for v, best in cells]
                out.append(f"| {row} | " + " | ".join(vals) + f" | {_fmt(t.uniform.get(row))} |")
            out.append("")
    return "\n".join(out).rstrip() + "\n"


def to_csv(tables: list[Table1]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    columns = tables[0].columns if tables else COLUMNS  # build_tables gives every table the same columns
    head = ["method", "views", "step", "block", "task", *[f"{h}/{b}" for h, b in columns]]
    w.writerow([*head, "random_candidate", "nms_mm", "polish_mm", "scenes"])
    for t in tables:
        for block in BLOCKS:
            for row, cells in _rows(t, block):
                w.writerow(
                    [
                        t.method,
                        t.views,
                        t.step,
                        block,
                        row,
                        *[_fmt(v) for v, _ in cells],
                        _fmt(t.uniform.get(row)),
                        f"{t.nms_mm:g}",
                        f"{t.polish_mm:g}",
                        t.scenes,
                    ]
                )
    return buf.getvalue()


def to_json(tables: list[Table1]) -> str:
    doc = []
    for t in tables:
        blocks = {}
        for block in BLOCKS:
            blocks[block] = {
                row: {
                    f"{h}/{b}": {
                        "mean_mm": t.cells.get((block, row, (h, b))),
                        "best": (h, b) == t.best_column(block, row),
                        "stats": t.stats.get((block, row, (h, b))),
                        "run": t.sources.get((row, (h, b))),
                        "seal_rate": t.seal.get((row, (h, b)), (None, None))[0],
                        "seal_rate_of_5": t.seal.get((row, (h, b)), (None, None))[1],
                    }
                    for h, b in t.columns
                }
                for row in ROWS
            }
        doc.append(
            {
                "method": t.method,
                "views": t.views,
                "step": t.step,
                "nms_mm": t.nms_mm,
                "polish_mm": t.polish_mm,
                "scenes": t.scenes,
                "variant": t.variant,
                "blocks": blocks,
                "random_candidate_mm": {row: t.uniform.get(row) for row in ROWS},
                "provenance": None if t.provenance is None else dataclasses.asdict(t.provenance),
            }
        )
    return json.dumps(doc, indent=2) + "\n"


def to_rich(tables: list[Table1]):
    """rich renderables, one Table per (method, objective) and block."""
    from rich.table import Table

    rendered = []
    for t in tables:
        for block in BLOCKS:
            sub = f"\n{t.provenance.line()}" if t.provenance is not None else ""
            rt = Table(title=f"{t.title}: {block}{sub}", title_justify="left")
            rt.add_column("task")
            for h, b in t.columns:
                rt.add_column(f"{h}\n{b}", justify="right")
            rt.add_column("random\ncandidate", justify="right", style="dim")
            for row, cells in _rows(t, block):
                vals = [f"[bold]{_fmt(v)}[/bold]" if best and v is not None else _fmt(v) for v, best in cells]
                rt.add_row(row, *vals, _fmt(t.uniform.get(row)))
            rendered.append(rt)
    return rendered


def render(tables: list[Table1], fmt: str) -> str | list:
    if fmt == "markdown":
        return to_markdown(tables)
    if fmt == "csv":
        return to_csv(tables)
    if fmt == "json":
        return to_json(tables)
    if fmt == "table":
        return to_rich(tables)
    raise UsageError(f"unknown --format {fmt!r}", hint="use table, markdown, csv or json")
