"""Figures from eval runs (matplotlib, Agg backend; PNGs written atomically).

- errors-<task>-<method>.png: error distributions per configuration (head × backbone) after each
  recorded step, for the 1-view and 3-views objectives and both metrics (the paper's Fig. 5 / 6).
- trajectories-<task>-<config>-scene<k>.png: the optimisation trajectories of the final top five
  of one scene, seen from above and from the side, and their score progression (the paper's Fig. 4).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..common.errors import UsageError
from ..common.outputs import output_path
from ..grasping.evaluation.eval_manifest import SceneResult
from .runs import EvalRun, read_eval_results
from .table import COLUMNS, PICK_COLUMNS, ROWS, has_steps

METRICS = (("best_success_mm", "best-success"), ("lowest_from_5_mm", "lowest-from-5"))


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display); every figure module of reporting/ draws with it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_png(fig, path: Path) -> Path:
    """Write ``fig`` to ``path`` as PNG through the --figures output check, close it, return ``path``."""
    with output_path(path, "--figures") as tmp:
        fig.savefig(tmp, format="png", dpi=120, bbox_inches="tight")
    pyplot().close(fig)
    return path


def _config_label(run: EvalRun) -> str:
    head, backbone = run.column
    nms, pol = run.manifest.config.nms_mm, run.manifest.config.polish_mm
    return f"{head}\n{backbone}" + (f"\npolish {pol:g} mm" if pol else "") + (f"\nNMS {nms:g} mm" if nms else "")


def _config_order(run: EvalRun) -> int:
    order = COLUMNS + PICK_COLUMNS
    return order.index(run.column) if run.column in order else len(order)


SYMLOG_TICKS = (0, 1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000)


def _error_axis(ax, top: float, low: float = 0.0) -> bool:
    """Linear from 0 for short tails; symlog (linear below 10 mm) for long ones, with labelled ticks
    at 1-2-5 steps: matplotlib's own symlog ticks are decades only, which left a panel whose data lay
    between 20 and 300 mm with a single label."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator

    if top > 100:  # long tails (a missed object is ~100 mm off): log beyond 10 mm
        ax.set_yscale("symlog", linthresh=10)
        bottom = max((t for t in SYMLOG_TICKS if t <= 0.7 * low), default=0)  # no empty decades below the data
        ax.yaxis.set_major_locator(FixedLocator([t for t in SYMLOG_TICKS if bottom <= t <= top * 1.5]))
        ax.yaxis.set_minor_locator(NullLocator())
        ax.set_ylim(bottom=bottom, top=top * 1.5)
    else:
        ax.set_ylim(bottom=0, top=max(top * 1.15, 1.0))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    return top > 100


STRIP_BELOW = 5  # groups with fewer scenes are drawn as their points (a strip plot), not as a box


def _steps_drawn(run: EvalRun) -> tuple[int, ...]:
    """The recorded steps a figure shows for a run: all of them, or only the last for a method without
    steps (random search records the same top five at every step)."""
    record = tuple(run.manifest.config.record)
    return record if has_steps(run.manifest.method) else record[-1:]


def error_distribution_figure(task: str, method: str, runs: list[EvalRun], out: Path) -> Path:
    """Per-scene errors: rows = metrics, columns = objectives, groups = configurations, one entry per
    recorded step (one only for a method without steps). A group of at least 5 scenes is a box plot; a
    smaller one shows its points (strip plot, gid ``strip``) with their median as a black bar, since a
    box of 2 points draws quartiles that do not exist. Every group's label gives its number of scenes n;
    one legend (the recorded steps) sits above the panels, clear of the data."""
    plt = pyplot()
    views = sorted({r.manifest.views for r in runs})
    fig, axes = plt.subplots(len(METRICS), len(views), figsize=(4.5 * len(views) + 2, 7.5), squeeze=False)
    all_steps: list[int] = []
    any_box = any_strip = False
    stepless = not all(has_steps(r.manifest.method) for r in runs)
    for j, v in enumerate(views):
        members = sorted((r for r in runs if r.manifest.views == v), key=_config_order)
        for i, (key, name) in enumerate(METRICS):
            ax = axes[i, j]
            data, positions, colors, ticks, labels = [], [], [], [], []
            steps = _steps_drawn(members[0]) if members else ()
            all_steps = list(steps) if len(steps) > len(all_steps) else all_steps
            cmap = plt.get_cmap("viridis", max(len(all_steps), 1) + 1)
            for c, run in enumerate(members):
                results = read_eval_results(run.path)
                for s_i, s in enumerate(_steps_drawn(run)):
                    data.append([getattr(r.records[str(s)], key) for r in results])
                    positions.append(c * (len(steps) + 1) + s_i)
                    colors.append(cmap(s_i))
                ticks.append(c * (len(steps) + 1) + (len(steps) - 1) / 2)
                labels.append(f"{_config_label(run)}\nn = {len(results)}")
            boxes = [k for k, d in enumerate(data) if len(d) >= STRIP_BELOW]
            if boxes:
                any_box = True
                box = ax.boxplot([data[k] for k in boxes], positions=[positions[k] for k in boxes], widths=0.8,
                                 patch_artist=True, showfliers=True, manage_ticks=False)  # fmt: skip
                for patch, k in zip(box["boxes"], boxes, strict=True):
                    patch.set_facecolor(colors[k])
                    patch.set_gid("box")
                for med in box["medians"]:
                    med.set_color("black")
            rng = np.random.default_rng(0)
            for k, d in enumerate(data):
                if len(d) >= STRIP_BELOW or not d:
                    continue
                any_strip = True
                xs = positions[k] + rng.uniform(-0.18, 0.18, size=len(d))
                pts = ax.scatter(xs, d, s=28, color=colors[k], edgecolors="black", linewidths=0.6, zorder=3)
                pts.set_gid("strip")
                ax.plot([positions[k] - 0.35, positions[k] + 0.35], [np.median(d)] * 2, color="black", lw=1.5)
            if data:
                ax.set_xticks(ticks, labels, fontsize=7)
                ax.set_xlim(min(positions) - 0.8, max(positions) + 0.8)
            logy = _error_axis(
                ax, max((max(d) for d in data if d), default=0.0), min((min(d) for d in data if d), default=0.0)
            )
            ax.set_ylabel(f"{name} error (mm{', log scale' if logy else ''})")
            ax.set_title(f"{task}, {'1-view' if v == 1 else '3-views'} objective, {name}", fontsize=9)
            ax.grid(axis="y", alpha=0.3)
    if all_steps:
        cmap = plt.get_cmap("viridis", len(all_steps) + 1)
        handles = [plt.Rectangle((0, 0), 1, 1, color=cmap(k)) for k in range(len(all_steps))]
        names = ["one search (no steps)"] if stepless else [f"after step {s}" for s in all_steps]
        handles.append(plt.Line2D([], [], color="black"))
        parts = (["box: quartiles, whiskers 1.5 IQR"] if any_box else []) + (
            [f"points: each scene (n < {STRIP_BELOW})"] if any_strip else []
        )
        names.append("median (" + "; ".join(parts) + ")")
        fig.legend(handles, names, loc="upper center", bbox_to_anchor=(0.5, 0.95), ncol=len(handles), fontsize=8,
                   frameon=False)  # fmt: skip
    sources = sorted({r.manifest.dataset.ref for r in runs})
    fig.suptitle(f"Per-scene translation error, task {task} ({', '.join(sources)}), method {method}")
    fig.tight_layout(rect=(0, 0, 1, 0.92))
    return save_png(fig, out)


def _draw_quads(ax, quads: np.ndarray, axes: tuple[int, int]) -> None:
    for q in quads:
        loop = np.vstack([q, q[:1]])
        ax.fill(loop[:, axes[0]], loop[:, axes[1]], color="tab:red", alpha=0.25, lw=0)
        ax.plot(loop[:, axes[0]], loop[:, axes[1]], color="tab:red", lw=0.8)


def _demonstrated_grasp(run: EvalRun, scene: int) -> np.ndarray | None:
    """The scene's demonstrated grasp from the dataset the run names (None when it is gone or changed)."""
    from ..common.errors import GraspNerfError
    from ..data import open_dataset

    try:
        with open_dataset(run.manifest.dataset.path) as ds:
            if ds.fingerprint != run.manifest.dataset.fingerprint or not 0 <= scene < len(ds):
                return None
            sc = ds[scene]
            return np.asarray(sc.grasp_x, dtype=np.float64) if int(sc.grasp_object) >= 0 else None
    except (GraspNerfError, OSError):
        return None


def trajectory_figure(run: EvalRun, result: SceneResult, out: Path) -> Path:
    """Fig. 4: top five's paths seen from above and from the front, and their Θ after every step.

    Both views are drawn as `graspnerf heatmap` draws the table: as the front camera sees it, y to the
    right and x (away from the robot) downwards; the side view shares the horizontal y axis."""
    plt = pyplot()
    traj = np.asarray(result.trajectory)  # (S+1, k, 3)
    scores = np.asarray(result.trajectory_scores)  # (S+1, k)
    quads = np.asarray(result.quads)
    grasp = _demonstrated_grasp(run, result.scene)
    fig, (top, side, prog) = plt.subplots(1, 3, figsize=(15, 5))
    _draw_quads(top, quads, (1, 0))
    for q in quads:  # side view: each face is a segment at its height
        top_z = q[:, 2].mean()
        side.plot([q[:, 1].min(), q[:, 1].max()], [top_z, top_z], color="tab:red", lw=2, alpha=0.6)
    cols = plt.get_cmap("tab10")
    for k in range(traj.shape[1]):
        c = cols(k)
        top.plot(traj[:, k, 1], traj[:, k, 0], "-o", ms=2.5, color=c, label=f"top {k + 1} (final rank)")
        top.plot(traj[0, k, 1], traj[0, k, 0], "x", color=c, ms=8, mew=2)
        side.plot(traj[:, k, 1], traj[:, k, 2], "-o", ms=2.5, color=c)
        side.plot(traj[0, k, 1], traj[0, k, 2], "x", color=c, ms=8, mew=2)
        prog.plot(np.arange(len(scores)), scores[:, k], "-o", ms=3, color=c, label=f"top {k + 1}")
    if grasp is not None:
        for ax, (a, b) in ((top, (1, 0)), (side, (1, 2))):
            ax.plot(grasp[a], grasp[b], "*", ms=16, mfc="magenta", mec="black", zorder=5)
    top.invert_yaxis()  # x grows downwards, as in the heat map
    top.set(xlabel="y (m)", ylabel="x (m, away from the robot)", title="seen from above", aspect="equal")
    side.set(xlabel="y (m)", ylabel="z (m, above the table)", title="seen from the front")
    prog.set(xlabel="optimisation step", ylabel="Σ_i Θ (sum of Ψ logits; higher = likelier success)",
             title="score of the final top five")  # fmt: skip
    proxies = [
        plt.Line2D([], [], color="gray", marker="x", ls="none", ms=8, mew=2, label="start (step 0)"),
        plt.Rectangle((0, 0), 1, 1, color="tab:red", alpha=0.35, label="top faces (ground truth)"),
    ]
    if grasp is not None:
        proxies.append(plt.Line2D([], [], marker="*", ms=14, mfc="magenta", mec="black", ls="none",
                                  label="demonstrated grasp"))  # fmt: skip
    handles, _ = top.get_legend_handles_labels()
    below = {"loc": "upper center", "bbox_to_anchor": (0.5, -0.13), "fontsize": 7, "frameon": False}
    top.legend(handles=handles + proxies, ncol=2, **below)  # below the axes: never over the paths
    side.legend(handles=proxies, ncol=1, **below)
    prog.legend(ncol=3, **below)
    for ax in (top, side, prog):
        ax.grid(alpha=0.3)
    head, backbone = run.column
    fig.suptitle(
        f"Optimisation trajectories: {run.manifest.dataset.ref} scene {result.scene}; model {head} / {backbone} "
        f"({Path(run.manifest.model.path).name}), {run.manifest.views}-view(s) objective"
    )
    fig.tight_layout()
    return save_png(fig, out)


def slug(text: str) -> str:
    """``text`` as a file-name part: anything but letters, digits, '-' and '_' becomes '-'."""
    return "".join(ch if ch.isalnum() or ch in "-_" else "-" for ch in text).strip("-")


def trajectory_source(runs: list[EvalRun], scene: int | None = None) -> tuple[EvalRun, SceneResult] | None:
    """The run and scene the trajectory figure (Fig. 4) draws: the first gradient run (preferring
    3-views) that kept trajectories, at ``scene`` when given. None when no run kept any; a ``scene`` that
    no such run holds is a usage error (exit 2) naming the scenes there are."""
    grads = sorted(
        (r for r in runs if r.manifest.method == "gradient"), key=lambda r: (-r.manifest.views, _config_order(r))
    )
    kept: set[int] = set()
    for r in grads:
        results = [x for x in read_eval_results(r.path) if x.trajectory is not None]
        kept |= {x.scene for x in results}
        if scene is not None:
            results = [x for x in results if x.scene == scene]
        if results:
            return r, results[0]
    if scene is None:
        return None
    if not kept:
        raise UsageError(
            f"--scene {scene}: no gradient run among these kept trajectories, so there is no trajectory figure",
            hint="leave out --scene, or pass a gradient eval run",
        )
    shown = ", ".join(str(s) for s in sorted(kept)[:12]) + (", ..." if len(kept) > 12 else "")
    raise UsageError(f"--scene {scene} is not among the scenes with trajectories ({shown})", hint="pick one of them")


def write_figures(runs: list[EvalRun], out_dir: Path, *, scene: int | None = None) -> list[Path]:
    """Every error-distribution figure the runs allow, and one trajectory figure (`trajectory_source`)."""
    out_dir = Path(out_dir)
    source = trajectory_source(runs, scene)  # a --scene that is not there fails before any file is written
    written = []
    by_task: dict[tuple[str, str], list[EvalRun]] = {}
    for r in runs:
        by_task.setdefault((r.manifest.task_label, r.manifest.method), []).append(r)
    for (task, method), members in sorted(
        by_task.items(), key=lambda kv: (ROWS.index(kv[0][0]) if kv[0][0] in ROWS else 9, kv[0][1])
    ):
        written.append(error_distribution_figure(task, method, members, out_dir / f"errors-{task}-{method}.png"))
    if source is not None:
        r, res = source
        name = f"trajectories-{r.manifest.task_label}-{slug(r.column[0])}-{slug(r.column[1])}-scene{res.scene}.png"
        written.append(trajectory_figure(r, res, out_dir / name))
    return written
