"""Every kind of run folder, in one table: ``manifest.json``'s ``kind``, the stage (command) that
writes it, its manifest class, the loader that makes a grasp model of it (for the kinds that are
one), and its entry in `graspnerf runs list`.

The manifest classes and loaders live in the stages above `common/` (training/, baselines/,
grasping/), so the table names them as ``"module:attribute"`` and the layer that uses one imports
it with `resolve`: inference/load.py the loaders, the schema export the classes. common/ imports
none of them. tests/test_run_kinds.py checks that every name resolves to a class whose ``kind`` is
its row's and that no loader sits above inference/.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

Entry = tuple[str, dict[str, Any]]
"""A run's `runs list` entry: its lineage in words, and its key metric ``{"name": ..., "value": ...}``."""


@dataclass(frozen=True)
class RunKind:
    kind: str
    """``manifest.json``'s ``kind``."""
    stage: str
    """The command that writes it (named in messages: "re-run `graspnerf <stage> --force`")."""
    listed_as: str
    """Its name in `graspnerf runs list`; the table's order is the listing's."""
    manifest: str
    """Its manifest class, ``"module:Class"``."""
    loader: str | None
    """``"module:function"`` (run_dir, device) -> (model in eval mode, manifest) when optimize,
    evaluate, declutter and heatmap take the run as ``--model``; None otherwise."""
    entry: Callable[[dict[str, Any]], Entry]
    """The manifest's JSON -> its `runs list` lineage and key metric."""
    metric_text: str
    """How `runs list` prints the key metric's value (a format string)."""


def resolve(name: str) -> Any:
    """The object a ``"module:attribute"`` name of the table stands for (importing its module)."""
    module, attribute = name.split(":")
    return getattr(importlib.import_module(module), attribute)


def _ref(link: dict[str, Any]) -> str:
    return str(link.get("ref", link.get("path", "?")))


def _backbone_entry(m: dict[str, Any]) -> Entry:
    names = ", ".join(Path(d.get("path", "?")).name if "ref" not in d else d["ref"] for d in m.get("datasets", []))
    return f"data {names}", {"name": "heldout_psnr_db", "value": (m.get("metrics") or {}).get("heldout_psnr")}


def _grasp_entry(m: dict[str, Any]) -> Entry:
    bb = (m.get("backbone") or {}).get("path")
    lineage = f"backbone {Path(bb).name if bb else 'none'}, data {_ref(m.get('dataset') or {})}"
    return lineage, {"name": "heldout_top1", "value": (m.get("heldout") or {}).get("top1")}


def _ensemble_entry(m: dict[str, Any]) -> Entry:
    members = m.get("members") or []
    names = ", ".join(Path(str(x.get("path", "?"))).name for x in members)
    return f"mean Θ of {len(members)} grasp models: {names}", {"name": "members", "value": len(members)}


def _pick_entry(m: dict[str, Any]) -> Entry:
    lineage = f"transporter, data {_ref(m.get('dataset') or {})}, {m.get('demos')} demos"
    return lineage, {"name": "train_top1_mm", "value": m.get("train_top1_mm")}


def _eval_entry(m: dict[str, Any]) -> Entry:
    model = m.get("model") or {}
    lineage = (
        f"model {Path(model.get('path', '?')).name} ({model.get('head')} / {model.get('backbone')}), "
        f"data {(m.get('dataset') or {}).get('ref')}, {m.get('method')} {m.get('views')}v"
    )
    steps = (m.get("summary") or {}).get("steps") or [{}]
    return lineage, {"name": "best_success_mean_mm", "value": (steps[-1].get("best_success") or {}).get("mean_mm")}


def _declutter_entry(m: dict[str, Any]) -> Entry:
    model = m.get("model") or {}
    name = Path(model["path"]).name if model.get("path") else "oracle"
    lineage = (
        f"model {name}, set {m.get('object_set')}, {m.get('method')} {m.get('views')}v, {m.get('episodes')} episodes"
    )
    return lineage, {"name": "grasp_success_rate", "value": (m.get("summary") or {}).get("grasp_success_rate")}


RUN_KINDS: tuple[RunKind, ...] = (
    RunKind("backbone", "pretrain", "nerf", "graspnerf_cli.training.backbone_manifest:BackboneManifest",
            None, _backbone_entry, "{:.2f} dB PSNR"),
    RunKind("grasp_model", "transfer", "grasp", "graspnerf_cli.training.grasp_manifest:GraspModelManifest",
            "graspnerf_cli.training.grasp_manifest:load_transfer_run", _grasp_entry, "top-1 {:.1%}"),
    RunKind("grasp_ensemble", "ensemble", "ensemble", "graspnerf_cli.training.ensemble_manifest:EnsembleManifest",
            "graspnerf_cli.training.ensemble_manifest:load_ensemble_run", _ensemble_entry, "{} members"),
    RunKind("pick_model", "train-baseline", "pick", "graspnerf_cli.baselines.pick_manifest:PickModelManifest",
            "graspnerf_cli.baselines.pick_manifest:load_pick_model", _pick_entry, "{:.1f} mm argmax-to-demo (train)"),
    RunKind("eval", "evaluate", "eval", "graspnerf_cli.grasping.evaluation.eval_manifest:EvalManifest",
            None, _eval_entry, "{:.1f} mm best-success"),
    RunKind("declutter", "declutter", "declutter", "graspnerf_cli.grasping.evaluation.declutter_manifest:DeclutterManifest",
            None, _declutter_entry, "GSR {:.1%}"),
)  # fmt: skip
BY_KIND: dict[str, RunKind] = {k.kind: k for k in RUN_KINDS}
GRASP_MODEL_KINDS: tuple[str, ...] = tuple(k.kind for k in RUN_KINDS if k.loader is not None)
"""The kinds a later stage takes as ``--model``."""


def stage_of(kind: str | None) -> str:
    """The stage that writes runs of ``kind`` (the kind itself when it is none of the table's)."""
    known = BY_KIND.get(str(kind))
    return known.stage if known is not None else str(kind)
