"""Export the JSON Schema of every manifest model into ``schemas/`` (`graspnerf schema`). Never by hand.

It lives with the command because it imports every stage's manifest models: in `common/` it would
import upward into every stage."""

from __future__ import annotations

import json
from pathlib import Path

from pydantic import BaseModel

from ..common.atomic import ensure_writable_dir, write_json_atomic, write_text_atomic
from ..common.outputs import check_output_folder


def manifest_models() -> dict[str, type[BaseModel]]:
    """Every pydantic model that is written to disk as a manifest or result, by schema file stem."""
    models: dict[str, type[BaseModel]] = {}
    # Each stage adds its models here (import inside, so the CLI stays fast to start).
    from ..data.manifest import DatasetManifest

    models["dataset_manifest"] = DatasetManifest
    from ..grasping.evaluation.eval_manifest import EvalManifest, SceneResult
    from ..grasping.search.output import GraspsOutput

    models["eval_manifest"] = EvalManifest
    models["eval_scene_result"] = SceneResult
    models["grasps_output"] = GraspsOutput
    from ..training.grasp_manifest import GraspModelManifest

    models["grasp_model_manifest"] = GraspModelManifest
    from ..training.backbone_manifest import BackboneManifest

    models["backbone_manifest"] = BackboneManifest
    from ..grasping.evaluation.declutter_manifest import AttemptRecord, DeclutterManifest

    models["declutter_manifest"] = DeclutterManifest
    models["declutter_attempt"] = AttemptRecord
    from ..baselines.pick_manifest import PickModelManifest

    models["pick_model_manifest"] = PickModelManifest
    from ..training.ensemble_manifest import EnsembleManifest

    models["ensemble_manifest"] = EnsembleManifest
    return models


def render_schemas() -> dict[str, str]:
    return {
        f"{name}.schema.json": json.dumps(model.model_json_schema(), indent=2, sort_keys=True) + "\n"
        for name, model in sorted(manifest_models().items())
    }


INDEX = "index.json"
"""Written beside the schemas: the files this export wrote. The next export deletes a schema that is no
longer produced only if this index lists it, so a user's own ``*.schema.json`` in the folder is kept."""


def _indexed(out_dir: Path) -> set[str]:
    try:
        data = json.loads((out_dir / INDEX).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return set()
    files = data.get("files") if isinstance(data, dict) else None
    return {f for f in files if isinstance(f, str) and "/" not in f} if isinstance(files, list) else set()


def export_schemas(out_dir: Path) -> list[Path]:
    out_dir = Path(out_dir)
    check_output_folder(out_dir, "--out")
    ensure_writable_dir(out_dir)
    written = []
    wanted = render_schemas()
    for name in sorted(_indexed(out_dir) - set(wanted)):
        stale = out_dir / name
        if name.endswith(".schema.json") and stale.is_file() and not stale.is_symlink():
            stale.unlink()
    for name, text in wanted.items():
        path = out_dir / name
        write_text_atomic(path, text)
        written.append(path)
    write_json_atomic(out_dir / INDEX, {"written_by": "graspnerf schema export", "files": sorted(wanted)})
    return written


def stale_schemas(out_dir: Path) -> list[str]:
    """Names of schema files that are missing, different from the code, or no longer produced."""
    wanted = render_schemas()
    problems = []
    for name, text in wanted.items():
        path = out_dir / name
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            problems.append(name)
    for existing in out_dir.glob("*.schema.json"):
        if existing.name not in wanted:
            problems.append(existing.name)
    return sorted(problems)
