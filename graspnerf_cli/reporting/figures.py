"""Figures from eval runs (matplotlib, Agg backend; PNGs written atomically).

- errors-<task>-<method>.png: error distributions per configuration (head × backbone) after each
  recorded step, for the 1-view and 3-views objectives and both metrics (the paper's Fig. 5 / 6).
- trajectories-<task>-<config>-scene<k>.png: the optimisation trajectories of the final top five
  of one scene, seen from above and from the side, and their score progression (the paper's Fig. 4).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..common.atomic import atomic_path
from ..grasping.eval_manifest import SceneResult
from ..grasping.evaluate import read_results
from .runs import EvalRun
from .table import COLUMNS, ROWS

METRICS = (("best_success_mm", "best-success"), ("lowest_from_5_mm", "lowest-from-5"))


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=120, bbox_inches="tight")
    _plt().close(fig)
    return path


def _config_label(run: EvalRun) -> str:
    head, backbone = run.column
    return f"{head}\n{backbone}"


def _config_order(run: EvalRun) -> int:
    return COLUMNS.index(run.column) if run.column in COLUMNS else len(COLUMNS)


def error_distribution_figure(task: str, method: str, runs: list[EvalRun], out: Path) -> Path:
    """Box plots of per-scene errors: rows = metrics, columns = objectives, groups = configurations."""
    plt = _plt()
    views = sorted({r.manifest.views for r in runs})
    fig, axes = plt.subplots(len(METRICS), len(views), figsize=(4.5 * len(views) + 2, 7), squeeze=False)
    for j, v in enumerate(views):
        members = sorted((r for r in runs if r.manifest.views == v), key=_config_order)
        for i, (key, name) in enumerate(METRICS):
            ax = axes[i, j]
            data, positions, colors, ticks, labels = [], [], [], [], []
            steps = members[0].manifest.config.record if members else ()
            cmap = plt.get_cmap("viridis", max(len(steps), 1) + 1)
            for c, run in enumerate(members):
                results = read_results(run.path)
                for s_i, s in enumerate(run.manifest.config.record):
                    data.append([getattr(r.records[str(s)], key) for r in results])
                    positions.append(c * (len(steps) + 1) + s_i)
                    colors.append(cmap(s_i))
                ticks.append(c * (len(steps) + 1) + (len(steps) - 1) / 2)
                labels.append(_config_label(run))
            if data:
                box = ax.boxplot(data, positions=positions, widths=0.8, patch_artist=True, showfliers=True)
                for patch, col in zip(box["boxes"], colors, strict=True):
                    patch.set_facecolor(col)
                ax.set_xticks(ticks, labels, fontsize=7)
                handles = [plt.Rectangle((0, 0), 1, 1, color=cmap(k)) for k in range(len(steps))]
                ax.legend(handles, [f"step {s}" for s in steps], fontsize=7, loc="upper right")
            top = max((max(d) for d in data if d), default=0.0)
            if top > 100:  # long tails (a missed object is ~100 mm off): log beyond 10 mm
                ax.set_yscale("symlog", linthresh=10)
            else:
                ax.set_ylim(bottom=0)
            ax.set_ylabel(f"{name} error (mm)")
            ax.set_title(f"{task}, {'1-view' if v == 1 else '3-views'}, {name}", fontsize=9)
            ax.grid(axis="y", alpha=0.3)
    fig.suptitle(f"Error distribution per configuration ({method}), task {task}")
    return _save(fig, out)


def _draw_quads(ax, quads: np.ndarray, axes: tuple[int, int]) -> None:
    for q in quads:
        loop = np.vstack([q, q[:1]])
        ax.fill(loop[:, axes[0]], loop[:, axes[1]], color="tab:red", alpha=0.25, lw=0)
        ax.plot(loop[:, axes[0]], loop[:, axes[1]], color="tab:red", lw=0.8)


def trajectory_figure(run: EvalRun, result: SceneResult, out: Path) -> Path:
    """Fig. 4: top five's paths (top view, side view) and their Θ after every step."""
    plt = _plt()
    traj = np.asarray(result.trajectory)  # (S+1, k, 3)
    scores = np.asarray(result.trajectory_scores)  # (S+1, k)
    quads = np.asarray(result.quads)
    fig, (top, side, prog) = plt.subplots(1, 3, figsize=(15, 4.5))
    _draw_quads(top, quads, (0, 1))
    for q in quads:  # side view: each face is a segment at its height
        top_z = q[:, 2].mean()
        side.plot([q[:, 0].min(), q[:, 0].max()], [top_z, top_z], color="tab:red", lw=2, alpha=0.6)
    cols = plt.get_cmap("tab10")
    for k in range(traj.shape[1]):
        c = cols(k)
        top.plot(traj[:, k, 0], traj[:, k, 1], "-o", ms=2.5, color=c, label=f"#{k + 1}")
        top.plot(traj[0, k, 0], traj[0, k, 1], "x", color=c, ms=7)
        side.plot(traj[:, k, 0], traj[:, k, 2], "-o", ms=2.5, color=c)
        prog.plot(np.arange(len(scores)), scores[:, k], "-o", ms=3, color=c, label=f"#{k + 1}")
    ws_note = f"{run.manifest.dataset.ref} scene {result.scene}"
    top.set(xlabel="x (m)", ylabel="y (m)", title=f"top view ({ws_note})", aspect="equal")
    side.set(xlabel="x (m)", ylabel="z (m)", title="side view")
    prog.set(xlabel="optimisation step", ylabel="Θ (sum over views)", title="score of the final top five")
    top.legend(fontsize=7)
    for ax in (top, side, prog):
        ax.grid(alpha=0.3)
    head, backbone = run.column
    fig.suptitle(f"Optimisation trajectories, {head} / {backbone}, {run.manifest.views}-view(s); x = start")
    return _save(fig, out)


def _slug(text: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "-" for ch in text).strip("-")


def write_figures(runs: list[EvalRun], out_dir: Path, *, scene: int | None = None) -> list[Path]:
    """Every error-distribution figure the runs allow, and one trajectory figure."""
    out_dir = Path(out_dir)
    written = []
    by_task: dict[tuple[str, str], list[EvalRun]] = {}
    for r in runs:
        by_task.setdefault((r.manifest.task_label, r.manifest.method), []).append(r)
    for (task, method), members in sorted(
        by_task.items(), key=lambda kv: (ROWS.index(kv[0][0]) if kv[0][0] in ROWS else 9, kv[0][1])
    ):
        written.append(error_distribution_figure(task, method, members, out_dir / f"errors-{task}-{method}.png"))
    # Fig. 4: the first gradient run (preferring 3-views) that kept trajectories.
    grads = sorted(
        (r for r in runs if r.manifest.method == "gradient"), key=lambda r: (-r.manifest.views, _config_order(r))
    )
    for r in grads:
        results = [x for x in read_results(r.path) if x.trajectory is not None]
        if scene is not None:
            results = [x for x in results if x.scene == scene]
        if results:
            res = results[0]
            name = (
                f"trajectories-{r.manifest.task_label}-{_slug(r.column[0])}-{_slug(r.column[1])}-scene{res.scene}.png"
            )
            written.append(trajectory_figure(r, res, out_dir / name))
            break
    return written
