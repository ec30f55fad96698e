"""`graspnerf optimize`: best grasps for dataset scenes or for an observation from a real robot."""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Sequence
from pathlib import Path

from ...common.atomic import fingerprint
from ...common.errors import UsageError
from ...common.outputs import check_output_file
from ..lineage import read_lineage
from .checks import check_views
from .config import OptimizeConfig
from .observation import load_observation
from .output import GraspsOutput, existing_fingerprint, scene_grasps, write_output


def optimize_grasps(
    model_dir: Path,
    cfg: OptimizeConfig,
    *,
    data_ref: str | None = None,
    scenes: Sequence[int] | None = None,
    observation: Sequence[Path] | None = None,
    out: Path | None = None,
    force: bool = False,
    device: str = "auto",
    store: Path | None = None,
    log: Callable[[str], None] = print,
    png: Path | None = None,
    assume_order: bool = False,
    rescale_k: bool = False,
) -> tuple[GraspsOutput, str]:
    """Returns (output, 'skip' | 'fresh'); writes ``out`` (JSON, or HDF5 for *.h5) if given, and with
    ``png`` the top five of an observation (or of one dataset scene) drawn on its images.
    ``assume_order`` and ``rescale_k``: as `load_observation` takes them."""
    from ...data import open_dataset

    if (data_ref is None) == (not observation):
        raise UsageError("give either --data or --observation", hint="see `graspnerf optimize --help`")
    if png is not None and data_ref is not None and (scenes is None or len(scenes) != 1):
        raise UsageError("--png draws one scene", hint="give --observation, or --data with --scenes N")
    lineage = read_lineage(model_dir)
    model_link = {"path": lineage.path, "fingerprint": lineage.fingerprint}
    obs = None
    if observation:
        obs = load_observation(
            list(observation), image_size=_model_image_size(Path(model_dir)), log=log,
            assume_order=assume_order, rescale_k=rescale_k,
        )  # fmt: skip
        source, key = _observation_key(obs, cfg)
    ds = open_dataset(data_ref, store=store, verify_bytes=True) if data_ref is not None else None
    try:
        if ds is not None:
            chosen = list(range(len(ds))) if scenes is None else list(scenes)
            bad = [s for s in chosen if not 0 <= s < len(ds)]
            if bad:
                raise UsageError(f"--scenes {bad[0]} is outside the dataset's 0..{len(ds) - 1}")
            source = {"dataset": str(ds.ref), "fingerprint": ds.fingerprint}
            key = {"dataset": ds.fingerprint, "scenes": chosen}
            check_views(cfg, ds[chosen[0]].rgb.shape[0], f"dataset {ds.ref}")
        fp = fingerprint({"model": lineage.fingerprint, "source": key, "config": cfg.model_dump(mode="json")})
        if out is not None:
            check_output_file(out, "--out")  # before any work; write_output checks again as it writes
        if out is not None and not force and existing_fingerprint(out) == fp:
            log(f"optimize: {out} is up to date (same model, input and config); skipped (--force redoes it)")
            output = _read(out)
            _overlay(png, obs, ds, chosen if ds is not None else None, output)
            return output, "skip"
        from ...common.torch_utils import pick_device
        from ...inference.load import load_grasp_model  # torch: only once there is work

        model, _ = load_grasp_model(Path(model_dir), pick_device(device))
        results = _optimise(model, obs, ds, chosen if ds is not None else [], cfg, log)
        output = GraspsOutput(fingerprint=fp, model=model_link, source=source, config=cfg, scenes=results)
        _overlay(png, obs, ds, chosen if ds is not None else None, output)
    finally:
        if ds is not None:
            ds.close()
    if out is not None:
        write_output(out, output)
    return output, "fresh"


def _observation_key(obs, cfg: OptimizeConfig) -> tuple[dict, dict]:
    """An observation's source (its files) and what its fingerprint covers: the images' bytes and the
    calibration decide the result, not the file names. It needs the objective's views and a workspace."""
    check_views(cfg, obs.views, "--observation")
    if obs.workspace is None:
        raise UsageError(
            "the camera file gives no workspace", hint='add "workspace": {"low": [...], "high": [...]} to it'
        )
    key = {
        "rgb": hashlib.sha256(obs.rgb.tobytes()).hexdigest(),
        "intrinsics": obs.intrinsics.tolist(),
        "extrinsics": obs.extrinsics.tolist(),
        "workspace": [w.tolist() for w in obs.workspace],
    }
    return {"observation": list(obs.sources)}, key


def _optimise(model, obs, ds, chosen: list[int], cfg: OptimizeConfig, log: Callable[[str], None]) -> list:
    """The grasps of the observation, or of each chosen dataset scene (seed + scene index)."""
    from .predict import optimize_observation  # torch: only once there is work

    if obs is not None:
        res = optimize_observation(model, obs.rgb, obs.intrinsics, obs.extrinsics, obs.workspace, cfg, seed=cfg.seed)
        return [scene_grasps(None, res, cfg)]
    results = []
    for n, i in enumerate(chosen, 1):
        sc = ds[i]
        res = optimize_observation(
            model, sc.rgb, sc.intrinsics, sc.extrinsics, ds.workspace, cfg, seed=cfg.seed + i, depth=sc.depth
        )
        results.append(scene_grasps(i, res, cfg))
        log(f"optimize: scene {n}/{len(chosen)} (#{i}) best x = {results[-1].best.x}")
    return results


def _overlay(png: Path | None, obs, ds, chosen: list[int] | None, output: GraspsOutput) -> None:
    """``--png``: the last record's top grasps drawn on the images they were found from."""
    if png is None:
        return
    from .overlay import write_grasp_overlay

    top = output.scenes[0].top
    if obs is not None:
        write_grasp_overlay(png, obs.rgb, obs.intrinsics, obs.extrinsics, top)
    else:
        scene = ds[chosen[0]]
        write_grasp_overlay(png, scene.rgb, scene.intrinsics, scene.extrinsics, top)


def _model_image_size(model_dir: Path) -> tuple[int, int] | None:
    """The image size (H, W) the grasp model was trained at, from its manifest."""
    import json

    try:
        size = json.loads((model_dir / "manifest.json").read_text(encoding="utf-8"))["model"]["image_size"]
        return int(size[0]), int(size[1])
    except (OSError, KeyError, TypeError, ValueError, IndexError):
        return None


def _read(path: Path) -> GraspsOutput:
    from .output import is_hdf5

    if not is_hdf5(path):
        return GraspsOutput.model_validate_json(Path(path).read_text(encoding="utf-8"))
    import json

    import h5py

    from .output import Grasp, SceneGrasps

    with h5py.File(path, "r") as f:
        header = json.loads(f.attrs["header"])
        pos, score, scene, d = f["positions"][()], f["scores"][()], f["scene"][()], f["direction"][()].tolist()
    steps = [str(s) for s in header["config"]["record"]]
    scenes = []
    for si in range(pos.shape[0]):
        recs = {
            s: [Grasp(x=pos[si, r, k].tolist(), d=d, score=float(score[si, r, k])) for k in range(pos.shape[2])]
            for r, s in enumerate(steps)
        }
        scenes.append(
            SceneGrasps(scene=None if scene[si] < 0 else int(scene[si]), records=recs, best=recs[steps[-1]][0])
        )
    return GraspsOutput(**header, scenes=scenes)
