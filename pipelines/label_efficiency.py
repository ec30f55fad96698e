"""Reprint the label-efficiency table and plot: NeRF-pretrained fused Θ against the same Θ from scratch.

    python pipelines/label_efficiency.py results/nerf-pretraining [--png docs/img/label-efficiency.png]

DIR holds exported runs (pipelines/export_results.sh): grasp models under DIR/models/, their eval runs
under DIR/eval/. Every number is read from the manifests: an eval run names its model by fingerprint,
and the model's manifest gives its backbone mode, seed and labelled episodes (``train_episodes``). For
each (mode, episodes) the mean over seeds of every task's best-success and lowest-from-5 (last recorded
step) and of their sum, and the spread (max - min) of the summed best-success. Only eval runs on the
test split are counted unless --split val.
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections import defaultdict
from pathlib import Path

from graspnerf_cli.reporting.table import ROWS as TASKS  # so, mo-A, mo-B, mo-C: the manifests' task labels
from graspnerf_cli.reporting.table import scene_set

MODE_LABEL = {"joint": "from scratch", "frozen": "NeRF, frozen", "finetuned": "NeRF, fine-tuned"}


def collect(root: Path, split: str) -> dict:
    models = {}
    for m in root.glob("models/*/manifest.json"):
        doc = json.loads(m.read_text())
        cfg = doc["config"]
        models[doc["fingerprint"]] = (doc["backbone_mode"], cfg.get("train_episodes"), cfg["seed"])
    cells: dict = defaultdict(lambda: defaultdict(dict))  # (mode, episodes) -> seed -> task -> (best, low)
    for e in root.glob("eval/**/manifest.json"):
        doc = json.loads(e.read_text())
        if doc.get("kind") != "eval" or doc["model"]["fingerprint"] not in models:
            continue
        task = doc["task_label"]
        if task not in TASKS or scene_set(doc["dataset"]["ref"]) != split:
            continue
        mode, eps, seed = models[doc["model"]["fingerprint"]]
        last = doc["summary"]["steps"][-1]
        cells[(mode, eps)][seed][task] = (last["best_success"]["mean_mm"], last["lowest_from_5"]["mean_mm"])
    return cells


def table(cells: dict) -> tuple[list[str], list[dict]]:
    rows = []
    # the tasks evaluated for every configuration (all four on the test split; fewer on validation)
    tasks = [t for t in TASKS if all(any(t in ts for ts in seeds.values()) for seeds in cells.values())]
    for (mode, eps), seeds in sorted(cells.items(), key=lambda kv: (kv[0][1] or 0, kv[0][0])):
        complete = {s: t for s, t in seeds.items() if all(k in t for k in tasks)}
        if not complete or not tasks:
            continue
        sums = [sum(t[k][0] for k in tasks) for t in complete.values()]
        row = {"mode": MODE_LABEL.get(mode, mode), "episodes": eps, "seeds": sorted(complete)}
        for task in tasks:
            row[task] = (
                statistics.mean(t[task][0] for t in complete.values()),
                statistics.mean(t[task][1] for t in complete.values()),
            )
        row["sum"] = statistics.mean(sums)
        row["spread"] = max(sums) - min(sums)
        row["sums"] = sums
        rows.append(row)
    lines = [
        "| labelled episodes | Θ | seeds | " + " | ".join(tasks) + " | sum (mean) | spread (max-min) |",
        "|---:|---|---|" + "---:|" * (len(tasks) + 2),
    ]
    for r in rows:
        cells_txt = " | ".join(f"{r[t][0]:.2f} / {r[t][1]:.2f}" for t in tasks)
        seeds = ",".join(str(s) for s in r["seeds"])
        lines.append(f"| {r['episodes']} | {r['mode']} | {seeds} | {cells_txt} | {r['sum']:.2f} | {r['spread']:.2f} |")
    return lines, rows


def plot(rows: list[dict], png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullLocator

    fig, ax = plt.subplots(figsize=(7.6, 4.2))
    for mode, colour in (
        ("from scratch", "tab:grey"),
        ("NeRF, fine-tuned", "tab:blue"),
        ("NeRF, frozen", "tab:orange"),
    ):
        rs = [r for r in rows if r["mode"] == mode]
        if not rs:
            continue
        x = [r["episodes"] for r in rs]
        ax.plot(x, [r["sum"] for r in rs], "-", color=colour, label=f"{mode} (mean of seeds)")
        for r in rs:  # every seed as a point: three seeds are too few for a box
            ax.plot([r["episodes"]] * len(r["sums"]), r["sums"], "o", color=colour, alpha=0.6, ms=4)
    ax.set_xscale("log")
    xs = sorted({r["episodes"] for r in rows})
    ax.xaxis.set_minor_locator(NullLocator())
    ax.set_xticks(xs, [str(v) for v in xs])
    ax.set_xlabel("labelled episodes of set B (5 scenes each)")
    ax.set_ylabel("best-success, summed over 4 tasks (mm)")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.plot([], [], "o", color="black", alpha=0.6, ms=4, label="one seed")
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    ax.set_title("fused Θ, NeRF-pretrained against from scratch (test scenes, 3 views)", fontsize=9)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=120)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("root", type=Path)
    ap.add_argument("--split", default="test", choices=["test", "val"])
    ap.add_argument("--png", type=Path)
    a = ap.parse_args()
    if not a.root.is_dir():
        raise SystemExit(f"error: {a.root} is not a folder")
    lines, rows = table(collect(a.root, a.split))
    print("\n".join(lines))
    if a.png is not None:
        plot(rows, a.png)
        print(a.png)


if __name__ == "__main__":
    main()
