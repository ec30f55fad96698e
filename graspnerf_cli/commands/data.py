"""`graspnerf gen-scenes` and `graspnerf datasets list|show|verify`: options -> graspnerf_cli.data."""

from __future__ import annotations

import re
from enum import Enum
from pathlib import Path

import typer

from ..common.cli_support import console, err_console, handle_errors, interactive, print_json
from ..common.errors import UsageError
from . import options

datasets_app = typer.Typer(help="List, inspect and verify the versioned scene datasets.", no_args_is_help=True)


class SetChoice(str, Enum):
    single = "single"
    A = "A"
    B = "B"
    C = "C"
    R = "R"


class SplitChoice(str, Enum):
    train = "train"
    test = "test"


class RendererChoice(str, Enum):
    tiny = "tiny"
    egl = "egl"


class ColorChoice(str, Enum):
    # sim.random_objects.COLOR_MODES spelled out: importing graspnerf_cli.sim here would load pybullet at startup
    rgb = "rgb"
    hsv = "hsv"
    rgb_grey = "rgb-grey"


_OUT_HELP = "Dataset store folder. Default: $GRASPNERF_DATASETS, else ./datasets."


REF_ARGUMENT = typer.Argument(..., help="name@vK, name (latest version) or a version folder path.")


def _store(out: Path | None) -> Path:
    from ..data.store import default_store

    return out if out is not None else default_store()


def parse_image_size(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m:
        raise UsageError(f"--image-size {text!r} is not HxW", hint="e.g. --image-size 128x160")
    return int(m.group(1)), int(m.group(2))


def default_name(object_set: str, split: str) -> str:
    """single-train / single-test for the single set, multi-<set>-<split> for A, B, C and R."""
    return f"single-{split}" if object_set == "single" else f"multi-{object_set}-{split}"


def parse_range_cm(text: str, flag: str) -> tuple[float, float]:
    """'4-8' (centimetres) -> (0.04, 0.08) metres."""
    m = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*-\s*(\d+(?:\.\d+)?)\s*", text)
    if not m:
        raise UsageError(f"{flag} {text!r} is not MIN-MAX in centimetres", hint=f"e.g. {flag} 4-8")
    lo, hi = float(m.group(1)), float(m.group(2))
    if lo > hi:
        raise UsageError(f"{flag} {text!r}: the minimum exceeds the maximum")
    return round(lo / 100, 6), round(hi / 100, 6)


def build_config(
    object_set: str,
    episodes: int,
    split: str,
    seed: int,
    name: str | None,
    shard_size: int,
    image_size: str,
    renderer: str,
    size_cm: str | None = None,
    height_cm: str | None = None,
    colors: str | None = None,
):
    """The GenerationConfig of the gen-scenes options; bad values raise UsageError naming the option."""
    import pydantic

    from ..data.manifest import MAX_EPISODES, GenerationConfig
    from ..data.store import check_name
    from ..sim import SimConfig

    if episodes <= 0:
        raise UsageError(f"--episodes must be positive, got {episodes}", hint="e.g. --episodes 20")
    if episodes > MAX_EPISODES:
        raise UsageError(f"--episodes {episodes} exceeds the maximum {MAX_EPISODES}")
    if shard_size <= 0:
        raise UsageError(f"--shard-size must be positive, got {shard_size}")
    if not 0 <= seed < 1 << 40:
        raise UsageError(f"--seed must be in [0, 2^40), got {seed}")
    task = "single" if object_set == "single" else "multi"
    extra = {}
    if object_set == "R":
        from ..sim.config import RandomObjects

        spec = {}
        if size_cm is not None:
            spec["extent_m"] = parse_range_cm(size_cm, "--size-cm")
        if height_cm is not None:
            spec["height_m"] = parse_range_cm(height_cm, "--height-cm")
        if colors is not None:
            spec["colors"] = colors
        try:
            extra["random_objects"] = RandomObjects(**spec)
        except pydantic.ValidationError as exc:
            raise UsageError(f"--size-cm/--height-cm/--colors: {_msg(exc)}") from exc
    elif size_cm is not None or height_cm is not None or colors is not None:
        raise UsageError(
            "--size-cm, --height-cm and --colors only apply to --set R",
            hint="the catalogue sets have fixed sizes and colours",
        )
    try:
        sim = SimConfig(
            task=task, object_set=object_set, image_size=parse_image_size(image_size), renderer=renderer, **extra
        )
    except pydantic.ValidationError as exc:
        raise UsageError(f"--set {object_set}: {_msg(exc)}") from exc
    name = check_name(default_name(object_set, split) if name is None else name)
    return GenerationConfig(
        name=name, task=task, set=object_set, split=split, seed=seed, episodes=episodes, shard_size=shard_size, sim=sim
    )


def _msg(exc) -> str:
    return str(exc.errors()[0]["msg"]).removeprefix("Value error, ")


@handle_errors
def gen_scenes(
    object_set: SetChoice = typer.Option(
        ..., "--set", help="Object set (single -> single-object task; R: procedurally randomised objects)."
    ),
    episodes: int = typer.Option(..., "--episodes", help="Episodes to simulate (multi: 5 scenes each)."),
    split: SplitChoice = typer.Option(SplitChoice.train, "--split", help="Split; it salts the episode seeds."),
    seed: int = typer.Option(0, "--seed", help="Base seed; train and test episode seeds never overlap."),
    name: str | None = typer.Option(
        None, "--name", help="Dataset name. Default: single-<split> or multi-<set>-<split>, e.g. multi-B-train."
    ),
    out: Path | None = typer.Option(None, "--out", help=_OUT_HELP),
    workers: int = typer.Option(1, "--workers", help="Worker processes (the shards are byte-identical for any K)."),
    shard_size: int = typer.Option(50, "--shard-size", help="Scenes per shard."),
    image_size: str = typer.Option("128x160", "--image-size", help="Image size HxW, multiples of 16."),
    renderer: RendererChoice = typer.Option(
        RendererChoice.tiny, "--renderer", help="pybullet renderer: tiny (CPU TinyRenderer) or egl."
    ),
    size_cm: str | None = typer.Option(
        None, "--size-cm", help="--set R only: footprint bounding-box sides MIN-MAX in cm (default 4-8)."
    ),
    height_cm: str | None = typer.Option(
        None, "--height-cm", help="--set R only: object heights MIN-MAX in cm (default 1-10)."
    ),
    colors: ColorChoice | None = typer.Option(
        None,
        "--colors",
        help="--set R only: object colours uniform in the RGB cube (rgb, the default) or in hue, saturation "
        "and value (hsv: as many dark colours as bright ones), or rgb with a quarter of them grey, white to black "
        "(rgb-grey).",
    ),
    json_out: bool = options.json("Print a JSON summary instead of the ref."),
) -> None:
    """Simulate scenes and write a new immutable dataset version OUT/NAME/vK (or reuse an identical one).

    The last line on stdout is the ref, e.g. multi-B-train@v1."""
    from ..data.writer import generate_dataset

    if workers < 1:
        raise UsageError(f"--workers must be >= 1, got {workers}")
    cfg = build_config(
        object_set.value,
        episodes,
        split.value,
        seed,
        name,
        shard_size,
        image_size,
        renderer.value,
        size_cm,
        height_cm,
        colors.value if colors is not None else None,
    )
    store = _store(out)
    if interactive() and not json_out:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

        with Progress(
            "[progress.description]{task.description}",
            BarColumn(),
            MofNCompleteColumn(),
            TimeRemainingColumn(),
            console=err_console,
        ) as bar:
            task = bar.add_task(cfg.name, total=cfg.total_scenes)
            result = generate_dataset(cfg, store, workers=workers, progress=lambda n: bar.advance(task, n))
    else:
        result = generate_dataset(cfg, store, workers=workers)
    if json_out:
        print_json(result.summary())
        return
    if result.reused:
        err_console.print(f"identical config: reusing existing {result.ref} at {result.ref.path} (nothing generated)")
    else:
        resumed = f", {result.resumed_shards} shard(s) kept from an interrupted run" if result.resumed_shards else ""
        err_console.print(
            f"wrote {result.manifest.totals.scenes} scenes in {len(result.manifest.shards)} shard(s) to "
            f"{result.ref.path} in {result.seconds:.1f} s{resumed}"
        )
    typer.echo(str(result.ref))


@datasets_app.command("list")
@handle_errors
def list_cmd(
    out: Path | None = typer.Option(None, "--out", help=_OUT_HELP),
    json_out: bool = options.json("Print JSON rows instead of a table."),
) -> None:
    """List every complete dataset version in the store."""
    from rich.table import Table

    from ..data.show import store_listing

    store = _store(out)
    rows = store_listing(store)
    if json_out:
        print_json(rows)
        return
    if not rows:
        err_console.print(f"no datasets in {store} (create one with `graspnerf gen-scenes`)")
        return
    table = Table(title=f"datasets in {store}")
    for col in ("ref", "task", "set", "split", "scenes", "size"):
        table.add_column(col, justify="right" if col in ("scenes", "size") else "left")
    for r in rows:
        if "error" in r:
            table.add_row(r["ref"], "[red]invalid manifest[/]", "", "", "", "")
        else:
            table.add_row(r["ref"], r["task"], r["set"], r["split"], str(r["scenes"]), f"{r['bytes'] / 1e6:.1f} MB")
    console.print(table)


@datasets_app.command("show")
@handle_errors
def show_cmd(
    ref: str = REF_ARGUMENT,  # type: ignore[assignment]
    out: Path | None = typer.Option(None, "--out", help=_OUT_HELP),
    scene: int | None = typer.Option(None, "--scene", min=0, help="Also summarise scene I (0-based)."),
    png: Path | None = typer.Option(None, "--png", help="Write the three camera images of --scene (default 0) here."),
    json_out: bool = options.json("Print JSON instead of tables."),
) -> None:
    """Summarise a dataset version; with --png, draw one scene (mask tinted, grasp marked)."""
    from rich.table import Table

    from ..data.reader import open_dataset
    from ..data.show import dataset_summary, scene_summary, write_scene_png

    with open_dataset(ref, _store(out)) as ds:
        info = dataset_summary(ds)
        if scene is not None or png is not None:
            info["scene_info"] = scene_summary(ds, scene or 0)
        if png is not None:
            h, w = write_scene_png(ds, scene or 0, png)
            info["png"] = {"path": str(png), "height": h, "width": w}
    if json_out:
        print_json(info)
        return
    table = Table(title=info["ref"], show_header=False)
    for key, value in info.items():
        if key not in ("scene_info", "png"):
            table.add_row(key, str(value))
    console.print(table)
    if "scene_info" in info:
        s = info["scene_info"]
        console.print(
            f"scene {s['scene']}: episode {s['episode']} step {s['step']}, {s['obj_count']} object(s), "
            f"grasp on slot {s['grasp_object']} at {s['grasp_x']}"
        )
        for o in s["objects"]:
            console.print(f"  slot {o['slot']}: {o['name']} at {o['position']} yaw {o['yaw']}")
    if png is not None:
        err_console.print(f"wrote {info['png']['width']}x{info['png']['height']} px:", highlight=False)
        typer.echo(str(png))  # the last line on stdout is the file written


@datasets_app.command("export-observation")
@handle_errors
def export_observation_cmd(
    ref: str = REF_ARGUMENT,  # type: ignore[assignment]
    scene: int = typer.Option(..., "--scene", min=0, help="Scene index (0-based)."),
    out: Path = typer.Option(..., "--out", help="The observation folder to write (must not exist)."),
    store: Path | None = typer.Option(None, "--store", help=_OUT_HELP),
) -> None:
    """Write one scene as a camera user would give it: front/left/right.png and cameras.json.

    `graspnerf optimize --observation DIR` reads such a folder (docs/OBSERVATION.md)."""
    from ..data.reader import open_dataset
    from ..grasping.search.observation import write_observation

    if out.exists():
        raise UsageError(f"--out {out} already exists", hint="choose a new folder")
    with open_dataset(ref, _store(store), verify_bytes=True) as ds:
        if scene >= len(ds):
            raise UsageError(f"--scene {scene} is out of range", hint=f"{ds.ref} has scenes 0..{len(ds) - 1}")
        sc = ds[scene]
        ws = ds.workspace
        names = ("front", "left", "right")[: sc.rgb.shape[0]]
        folder = write_observation(out, sc.rgb, sc.intrinsics, sc.extrinsics, (ws.low, ws.high), names)
    err_console.print(f"wrote scene {scene} of {ds.ref} as an observation:", highlight=False)
    typer.echo(str(folder))  # the last line on stdout is the folder written


@datasets_app.command("verify")
@handle_errors
def verify_cmd(
    ref: str = REF_ARGUMENT,  # type: ignore[assignment]
    out: Path | None = typer.Option(None, "--out", help=_OUT_HELP),
    json_out: bool = options.json("Print a JSON report."),
) -> None:
    """Check every shard's size, sha256 and structure against the manifest (exit 3: corrupt, 2: invalid)."""
    from ..data.verify import verify_dataset

    report = verify_dataset(ref, _store(out))
    if json_out:
        print_json(
            {
                "ref": str(report.ref),
                "ok": report.ok,
                "shards": [{"file": s.file, "ok": s.ok, "problems": list(s.problems)} for s in report.shards],
            }
        )
    else:
        for s in report.shards:
            if not s.ok:
                err_console.print(f"[red]BAD[/] {s.file}: {'; '.join(s.problems)}", highlight=False)
    report.raise_if_bad()
    if not json_out:
        console.print(
            f"{report.ref}: {len(report.shards)} shard(s), {report.manifest.totals.scenes} scenes: all OK",
            highlight=False,
        )


def register(app: typer.Typer) -> None:
    app.command("gen-scenes")(gen_scenes)
    app.add_typer(datasets_app, name="datasets")
