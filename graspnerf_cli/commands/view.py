"""`graspnerf view`: a 3-D rerun recording of a dataset scene or of an eval run's optimisation."""

from __future__ import annotations

from pathlib import Path

import typer

from ..common.cli_support import err_console, handle_errors, print_json
from ..common.errors import UsageError
from . import options

ANALYTICS_NOTE = (
    "note: rerun's viewer may ask to collect anonymous usage data; graspnerf never opts you in. "
    "`rerun analytics disable` turns it off."
)


@handle_errors
def view(
    data: str | None = typer.Option(None, "--data", help="Dataset REF whose scene to show (name, name@vK, folder)."),
    eval_run: Path | None = typer.Option(None, "--eval", help="Eval run folder: adds candidates and trajectories."),
    declutter_run: Path | None = typer.Option(
        None, "--declutter", help="Declutter run folder: plays one episode's executed grasps (--episode)."
    ),
    episode: int = typer.Option(0, "--episode", min=0, help="--declutter: the episode to play."),
    scene: int = typer.Option(0, "--scene", min=0, help="Scene index in the dataset (for --eval: an evaluated one)."),
    save: Path | None = typer.Option(
        None, "--save", help="Write the recording to FILE.rrd (open it later with `rerun FILE.rrd`)."
    ),
    spawn: bool = typer.Option(
        False, "--spawn", help="Open rerun's viewer on the recording (needs a display; otherwise use --save)."
    ),
    theta: bool = typer.Option(
        True, "--theta/--no-theta", help="--eval: load the run's model and colour the initial candidates by Θ."
    ),
    png: Path | None = typer.Option(
        None,
        "--png",
        help="Draw the same 3-D content with matplotlib into FILE.png (not a rerun screenshot); alone, no .rrd.",
    ),
    out: Path | None = typer.Option(None, "--out", help="Dataset store folder. Default: $GRASPNERF_DATASETS."),
    device: str = options.device("cpu", "Device for Θ with --eval: auto, cpu, cuda."),
    json_out: bool = options.json("Print the file and entity paths as JSON."),
) -> None:
    """Show a scene in 3-D with rerun: the three cameras with their images, the coloured point cloud
    fused from depth, the top faces and the demonstrated grasp; with --eval, the initial candidates
    (coloured by Θ) and the top five's trajectories on a `step` timeline you can scrub; with
    --declutter, one episode's executed grasps on an `attempt` timeline.

    Needs the optional extra: pip install -e '.\\[viz]'.
    Without --save, --spawn or --png the recording is saved as view-<ref>-scene<N>.rrd; --png alone
    writes the drawing only. --spawn needs a display (elsewhere: --save, then `rerun FILE.rrd`).
    The last line on stdout is the .rrd path (the .png path with --png alone).
    """
    from ..data.store import default_store
    from ..reporting import view3d

    if sum(x is not None for x in (data, eval_run, declutter_run)) != 1:
        raise UsageError(
            "give exactly one of --data, --eval or --declutter",
            hint="e.g. graspnerf view --data single-test --scene 0",
        )
    view3d.import_rerun()  # fail before any work when the extra is missing
    if spawn:
        view3d.check_display()  # rerun would drop every message on a machine without a display
    if declutter_run is not None:
        if png is not None:
            raise UsageError("--png draws a dataset or eval scene; a declutter episode is rerun-only")
        sc, ev = view3d.declutter_content(declutter_run, episode), None
        stem = f"view-{Path(declutter_run).name}-episode{episode}"
    elif eval_run is not None:
        sc, ev = view3d.eval_content(eval_run, scene, theta=theta, device=device)
        stem = f"view-{Path(eval_run).name}-scene{scene}"
    else:
        from ..data.reader import open_dataset

        with open_dataset(data, out if out is not None else default_store(), verify_bytes=True) as ds:
            sc, ev = view3d.scene_content(ds, scene), None
            stem = f"view-{ds.ref.replace('@', '-')}-scene{scene}"
    if save is None and not spawn and png is None:
        save = Path(f"{stem}.rrd")
    if spawn:
        err_console.print(ANALYTICS_NOTE, highlight=False)
    paths = view3d.write_recording(sc, ev, save=save, spawn=spawn) if save is not None or spawn else []
    if png is not None:
        view3d.draw_matplotlib(sc, ev, png)
        err_console.print(f"wrote {png} (matplotlib drawing, not a rerun screenshot)", highlight=False)
    if json_out:
        print_json({"rrd": str(save) if save else None, "png": str(png) if png else None, "entities": paths})
        return
    if paths:
        err_console.print(f"{len(paths)} entities: {sc.title}", highlight=False)
    if save is not None:
        err_console.print(f"open it with: rerun {save}", highlight=False)
        typer.echo(str(save))
    elif png is not None:
        typer.echo(str(png))


def register(app: typer.Typer) -> None:
    app.command("view")(view)
