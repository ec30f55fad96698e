"""Clutter-removal results for the report: one row per declutter run (task, grasp model, method) with
the grasp success rate (GSR) and declutter rate (DR), printed next to Table 1."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pydantic

from ..common.errors import GraspNerfError, ValidationError
from ..common.jsonl import read_jsonl_text
from ..common.runs import MANIFEST, RunDir
from ..grasping.evaluation.declutter_manifest import AttemptRecord, DeclutterManifest
from . import listing
from .table import ROWS

METHOD_ORDER = {"gradient": 0, "cem": 1, "random": 2, "oracle": 3}
HEADER = (
    "task", "grasp model", "method", "views", "episodes", "GSR", "DR", "attempts/object", "edge contacts",
    "seal agreement", "s/attempt",
)  # fmt: skip


@dataclass(frozen=True)
class DeclutterRun:
    path: Path
    manifest: DeclutterManifest


REDO_HINT = "re-run `graspnerf declutter` with the same options and --force"


def load_attempts(path: Path, manifest: DeclutterManifest) -> list[AttemptRecord]:
    """The attempts of a declutter run, checked: a missing, unreadable or corrupt attempts file, or one
    holding another number of attempts than the manifest counts, is a ValidationError (exit 2) naming it."""
    f = Path(path) / manifest.attempts_file
    hint = REDO_HINT
    try:
        text = read_jsonl_text(f, hint=hint)
    except FileNotFoundError as exc:
        raise ValidationError(f"declutter run {path} has no {manifest.attempts_file}", hint=hint) from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise ValidationError(f"cannot read {f}: {exc}", hint=hint) from exc
    out = []
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            out.append(AttemptRecord.model_validate_json(line))
        except pydantic.ValidationError as exc:
            err = exc.errors()[0]
            where = ".".join(str(x) for x in err["loc"]) or "the line"
            raise ValidationError(f"{f} line {n} is not an attempt record ({where}: {err['msg']})", hint=hint) from exc
    if len(out) != manifest.summary.attempts:
        raise ValidationError(
            f"{f} holds {len(out)} attempt(s) but the manifest counts {manifest.summary.attempts}", hint=hint
        )
    return out


def _kind(path: Path) -> str | None:
    run = RunDir(path)
    if not run.is_complete():
        return None
    try:
        return run.read_manifest_json().get("kind")
    except GraspNerfError:  # unreadable: not a declutter run; the eval-run loader reports it
        return None


def split_runs(paths: list[Path]) -> tuple[list[Path], list[DeclutterRun]]:
    """(paths to hand to the eval-run loader, declutter runs found). A folder holding both kinds is kept
    for the eval loader too; a folder holding neither is passed on so that its error names it."""
    eval_paths: list[Path] = []
    runs: list[DeclutterRun] = []
    for p in map(Path, paths):
        if (p / MANIFEST).is_file():
            found = [p] if _kind(p) == "declutter" else []
            holds_eval = not found
        else:
            manifests = sorted(m.parent for m in p.rglob(MANIFEST)) if p.is_dir() else []
            found = [m for m in manifests if _kind(m) == "declutter"]
            holds_eval = any(_kind(m) == "eval" for m in manifests) or not found
        runs += [DeclutterRun(f, RunDir(f).load_manifest(DeclutterManifest)) for f in found]  # type: ignore[arg-type]
        if holds_eval:
            eval_paths.append(p)
    return eval_paths, runs


def rows(runs: list[DeclutterRun]) -> list[dict]:
    def key(r: DeclutterRun):
        m = r.manifest
        task = ROWS.index(m.task_label) if m.task_label in ROWS else len(ROWS)
        return task, r.manifest.model_label, METHOD_ORDER.get(m.method, 9), -m.views, str(r.path)

    out = []
    for r in sorted(runs, key=key):
        m, s = r.manifest, r.manifest.summary
        out.append(
            {
                "task": m.task_label,
                "grasp model": r.manifest.model_label,
                "method": m.method_label,
                "views": m.views,
                "episodes": m.episodes,
                "GSR": s.grasp_success_rate,
                "DR": s.declutter_rate,
                "attempts/object": s.attempts_per_object,
                "edge contacts": s.failures.get("edge_contact", 0) / s.attempts if s.attempts else None,
                "seal agreement": s.seal_agreement,
                "s/attempt": s.seconds_per_attempt,
                "successes": s.successes,
                "attempts": s.attempts,
                "objects_removed": s.objects_removed,
                "objects_spawned": s.objects_spawned,
                "run": str(r.path),
            }
        )
    return out


def _cell(key: str, v) -> str:
    if v is None:
        return "-"
    if key in ("GSR", "DR", "edge contacts", "seal agreement"):
        return f"{100 * v:.1f} %"
    if key in ("attempts/object", "s/attempt"):
        return f"{v:.2f}"
    return str(v)


TITLE = "Clutter removal: grasp success rate (GSR) and declutter rate (DR), executed grasps in pybullet"


def to_markdown(runs: list[DeclutterRun]) -> str:
    return listing.to_markdown(TITLE, HEADER, rows(runs), _cell)


def to_csv(runs: list[DeclutterRun]) -> str:
    return listing.to_csv(HEADER, rows(runs))


def to_json(runs: list[DeclutterRun]) -> list[dict]:
    return rows(runs)


def to_rich(runs: list[DeclutterRun]):
    return listing.to_rich(TITLE, HEADER, rows(runs), _cell)


def render(runs: list[DeclutterRun], fmt: str):
    """A string (markdown, csv, json) or a rich Table (table)."""
    if fmt == "json":
        return json.dumps(to_json(runs), indent=2) + "\n"
    return {"markdown": to_markdown, "csv": to_csv, "table": to_rich}[fmt](runs)


ERROR_BINS_MM = (0.0, 2.0, 5.0, 10.0, 20.0, 50.0, float("inf"))


def success_by_error(errors_mm, success, bins=ERROR_BINS_MM) -> list[tuple[str, int, float | None]]:
    """(bin label, attempts in the bin, success rate or None) for each error bin."""
    e, ok = np.asarray(errors_mm, dtype=np.float64), np.asarray(success, dtype=bool)
    out = []
    for lo, hi in zip(bins[:-1], bins[1:], strict=True):
        inside = (e >= lo) & (e < hi)
        label = f"≥{lo:g}" if hi == float("inf") else f"{lo:g}–{hi:g}"
        out.append((label, int(inside.sum()), float(ok[inside].mean()) if inside.any() else None))
    return out


def success_figure(runs: list[DeclutterRun], out: Path) -> Path:
    """declutter-success-vs-error.png: success rate of the executed grasps in each bin of the translation
    error and of the x-y error at the moment of the attempt. The bins are categories, so each run is a
    set of bars (gid ``bar``; none where a bin is empty), each labelled with its bin's attempts n."""
    from .figures import pyplot, save_png

    plt = pyplot()
    names = [c[0] for c in success_by_error([], [])]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8), sharey=True)
    width = 0.8 / max(len(runs), 1)
    colors = plt.get_cmap("tab10")
    for k, r in enumerate(runs):
        attempts = load_attempts(r.path, r.manifest)
        ok = [a.outcome.success for a in attempts]
        label = f"{r.manifest.task_label} {r.manifest.model_label} {r.manifest.method_label} ({len(attempts)} attempts)"
        for ax, errors in zip(
            axes, ([a.translation_error_mm for a in attempts], [a.xy_error_mm for a in attempts]), strict=True
        ):
            cells = success_by_error(errors, ok)
            xs = [i - 0.4 + width * (k + 0.5) for i, (_, n, _) in enumerate(cells) if n]
            rates = [rate for _, n, rate in cells if n]
            counts = [n for _, n, _ in cells if n]
            bars = ax.bar(xs, rates, width=width * 0.92, color=colors(k % 10), label=label if ax is axes[0] else None)
            for bar in bars:
                bar.set_gid("bar")
            for x, rate, n in zip(xs, rates, counts, strict=True):
                ax.text(x, rate + 0.02, f"n={n}", ha="center", va="bottom", fontsize=7)
    for ax, what in zip(axes, ("translation error (mm)", "x-y error (mm)"), strict=True):
        ax.set_xticks(range(len(names)), names)
        ax.set_xlabel(what)
        ax.set_ylim(0, 1.15)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("grasp success rate (n: attempts in the bin)")
    fig.legend(loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=min(len(runs), 2) or 1, fontsize=8, frameon=False)
    fig.suptitle("Executed grasps: success against the error of the grasp position")
    fig.tight_layout()
    return save_png(fig, Path(out) / "declutter-success-vs-error.png")
