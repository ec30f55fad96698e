"""Put a trained grasp model into the package as a shipped model (graspnerf_cli/models/<name>/).

    python pipelines/ship_model.py --run RUN --name general --description "..." \
        --eval EVAL_RUN [--eval EVAL_RUN ...] --made-with "graspnerf transfer ..." [--note "..."]

RUN is a finished `graspnerf transfer` run whose weights hold the whole network (joint or fine-tuned:
a frozen run's Ψ alone would need its backbone). Its manifest.json and weights.safetensors are copied;
paths in the manifest become dataset refs and folder names, since the machine's paths mean nothing
inside a package. card.json records the sha256 of both files (checked whenever the model is loaded),
the commands, the datasets, the commit, date and hardware, and the test numbers of the eval runs
(each an `evaluate` run of this RUN on one test task: its last recorded step).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import platform
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from graspnerf_cli.common.atomic import sha256_file  # noqa: E402
from graspnerf_cli.grasping.lineage import read_lineage  # noqa: E402
from graspnerf_cli.models.shipped import FILES, ShippedCard, shipped_dir  # noqa: E402

MAX_BYTES = 5 * 2**20


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _portable(manifest: dict) -> dict:
    """The manifest with every absolute path replaced by what it names (a dataset ref, a folder name)."""
    for key in ("dataset", "val_dataset"):
        if manifest.get(key):
            manifest[key]["path"] = manifest[key]["ref"]
    for link in manifest.get("datasets") or []:
        link["path"] = link["ref"]
    if manifest.get("backbone"):
        manifest["backbone"]["path"] = Path(manifest["backbone"]["path"]).name
    return manifest


def _test_numbers(eval_runs: list[Path], run_fingerprint: str) -> dict[str, dict[str, float]]:
    out = {}
    for e in eval_runs:
        m = json.loads((e / "manifest.json").read_text())
        if m["model"]["fingerprint"] != run_fingerprint:
            raise SystemExit(f"error: eval run {e} evaluated another model; pass eval runs of --run")
        last = m["summary"]["steps"][-1]
        out[m["dataset"]["ref"].split("@")[0]] = {
            "best_success_mm": round(last["best_success"]["mean_mm"], 3),
            "lowest_from_5_mm": round(last["lowest_from_5"]["mean_mm"], 3),
            "mean_abs_height_mm": round(last["best_height_abs_mm"], 3),
            "scenes": last["best_success"]["n"],
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, required=True)
    ap.add_argument("--name", default="general")
    ap.add_argument("--description", required=True)
    ap.add_argument("--eval", type=Path, action="append", default=[])
    ap.add_argument("--made-with", action="append", default=[])
    ap.add_argument("--note", default="")
    a = ap.parse_args()
    manifest = json.loads((a.run / "manifest.json").read_text())
    if manifest.get("kind") != "grasp_model" or manifest.get("weights_contents") != "full":
        raise SystemExit("error: --run must be a finished transfer run with full weights (joint or fine-tuned)")
    size = (a.run / "weights.safetensors").stat().st_size
    if size > MAX_BYTES:
        raise SystemExit(f"error: weights are {size / 2**20:.1f} MiB; a shipped model is at most 5 MiB")
    lineage = read_lineage(a.run).model_dump(mode="json")  # needs the run's datasets (and backbone) in place
    for d in [lineage["grasp_dataset"], *lineage["grasp_datasets"], *lineage["backbone_datasets"]]:
        d["path"] = d["ref"]
    lineage["path"] = a.name  # where it is read from is decided on load
    if lineage.get("backbone_run"):
        lineage["backbone_run"]["path"] = Path(lineage["backbone_run"]["path"]).name
    dest = shipped_dir(a.name)
    tmp = dest.with_name(f".{a.name}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    (tmp / "manifest.json").write_text(json.dumps(_portable(manifest), indent=1) + "\n")
    shutil.copyfile(a.run / "weights.safetensors", tmp / "weights.safetensors")
    datasets = [d["ref"] for d in (manifest.get("datasets") or [manifest["dataset"]])]
    if manifest.get("backbone"):
        datasets += [f"{r} (backbone)" for r in manifest["backbone"].get("datasets", [])]
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    card = ShippedCard(
        name=a.name,
        description=a.description,
        sha256={f: sha256_file(tmp / f) for f in FILES},
        made_with=a.made_with,
        datasets=datasets,
        commit=commit,
        date=dt.date.today().isoformat(),
        hardware=f"{_cpu()}, {manifest['config']['precision']}",
        test=_test_numbers(a.eval, manifest["fingerprint"]),
        note=a.note,
        lineage=lineage,
    )
    (tmp / "card.json").write_text(card.model_dump_json(indent=1) + "\n")
    shutil.rmtree(dest, ignore_errors=True)
    tmp.rename(dest)
    print(dest)


if __name__ == "__main__":
    main()
