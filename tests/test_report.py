"""`graspnerf report`: Table 1 and figures from hand-made eval runs (labels come from manifests)."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from graspnerf_cli.cli import app
from graspnerf_cli.common.errors import UsageError
from graspnerf_cli.common.runs import RunDir
from graspnerf_cli.grasping.evaluation.eval_manifest import RESULTS_FILE, EvalManifest, RecordResult, SceneResult
from graspnerf_cli.grasping.evaluation.eval_results import read_results, summarise
from graspnerf_cli.grasping.lineage import DatasetInfo, ModelLineage
from graspnerf_cli.grasping.search.config import OptimizeConfig
from graspnerf_cli.reporting import build_tables, load_eval_runs
from graspnerf_cli.reporting.table import to_csv, to_json, to_markdown

runner = CliRunner()
SET_OF = {"so": "single", "mo-A": "A", "mo-B": "B", "mo-C": "C"}


def _ds(object_set: str, split: str) -> DatasetInfo:
    task = "single" if object_set == "single" else "multi"
    return DatasetInfo(ref=f"x-{object_set}-{split}@v1", path="/nowhere", fingerprint="f" * 64, task=task,
                       set=object_set, split=split, scenes=3)  # fmt: skip


def make_eval_run(root: Path, name: str, *, task: str, head: str, backbone: str, errors: list[float],
                  method: str = "gradient", views: int = 3, trajectories: bool = True,
                  nms_mm: float = 0.0, polish_mm: float = 0.0) -> Path:  # fmt: skip
    """An eval run folder whose per-scene best-success errors are ``errors`` (mm) at every step;
    lowest-from-5 is half of that. The folder name says nothing about the configuration."""
    cfg = OptimizeConfig(method=method, views=views, candidates=16, nms_mm=nms_mm, polish_mm=polish_mm)
    quads = [[[0.5, 0.0, 0.05], [0.54, 0.0, 0.05], [0.54, 0.04, 0.05], [0.5, 0.04, 0.05]]]
    results = []
    rng = np.random.default_rng(len(name))
    for i, e in enumerate(errors):
        recs = {
            str(s): RecordResult(positions=[[0.5, 0.0, 0.05]] * 5, scores=[5.0, 4, 3, 2, 1],
                                 errors_mm=[e, e / 2, e, e, e], best_success_mm=e, lowest_from_5_mm=e / 2)
            for s in cfg.record
        }  # fmt: skip
        traj = np.cumsum(rng.normal(0, 0.01, size=(17, 5, 3)), axis=0) + [0.52, 0.02, 0.05]
        results.append(
            SceneResult(scene=i, episode=i, step=0, objects=1, records=recs, random_candidate_mm=100.0 + i,
                        evaluations=16 * 17, quads=quads,
                        trajectory=traj.tolist() if trajectories else None,
                        trajectory_scores=np.linspace(0, 5, 17)[:, None].repeat(5, 1).tolist() if trajectories else None)
        )  # fmt: skip
    grasp_set = "single" if head == "single-grasp" else "B"
    lineage = ModelLineage(path=f"/runs/{name}-model", fingerprint="a" * 64, backbone=backbone, head=head,
                           grasp_dataset=_ds(grasp_set, "train"))  # fmt: skip
    m = EvalManifest(graspnerf_version="0", fingerprint=name, created_utc="2024-01-01T00:00:00+00:00", model=lineage,
                     dataset=_ds(SET_OF[task], "test"), task_label=task, method=method, views=views, preset="smoke",
                     config=cfg, scenes=list(range(len(errors))), summary=summarise(results, cfg, [0.5] * len(results)), device="cpu",
                     wall_time_s=1.0)  # fmt: skip
    run = RunDir(root / name)
    run.path.mkdir(parents=True)
    (run.path / RESULTS_FILE).write_text("".join(r.model_dump_json() + "\n" for r in results))
    run.write_manifest(m)
    return run.path


@pytest.fixture()
def runs(tmp_path: Path) -> list[Path]:
    return [
        make_eval_run(tmp_path, "r1", task="so", head="single-grasp", backbone="no-NeRF", errors=[9.0, 11.0]),
        make_eval_run(tmp_path, "r2", task="so", head="single-grasp", backbone="multi-NeRF", errors=[2.0, 4.0]),
        make_eval_run(tmp_path, "r3", task="so", head="multi-grasp", backbone="multi-NeRF", errors=[5.0, 5.0]),
        make_eval_run(tmp_path, "r4", task="mo-B", head="multi-grasp", backbone="single-NeRF", errors=[30.0, 50.0]),
        make_eval_run(tmp_path, "r5", task="mo-B", head="multi-grasp", backbone="multi-NeRF", errors=[20.0, 20.0]),
        make_eval_run(
            tmp_path, "r6", task="mo-B", head="multi-grasp", backbone="multi-NeRF", errors=[70.0], method="random"
        ),  # fmt: skip
    ]


def test_cells_labels_bold_and_blanks(runs) -> None:
    tables = build_tables(load_eval_runs(runs))
    assert [(t.method, t.views, t.step) for t in tables] == [("gradient", 3, 16), ("random", 3, 16)]
    t = tables[0]
    assert t.cells[("best-success", "so", ("single-grasp", "no-NeRF"))] == pytest.approx(10.0)
    assert t.cells[("lowest-from-5", "so", ("single-grasp", "multi-NeRF"))] == pytest.approx(1.5)
    assert t.best_column("best-success", "so") == ("single-grasp", "multi-NeRF")
    assert t.best_column("best-success", "mo-B") == ("multi-grasp", "multi-NeRF")
    assert t.best_column("best-success", "mo-A") is None
    md = to_markdown(tables)
    so_line = next(line for line in md.splitlines() if line.startswith("| so |"))
    cells = [c.strip() for c in so_line.strip("|").split("|")]
    # task, 6 configurations, random candidate
    assert cells == ["so", "10.00", "", "**3.00**", "", "", "5.00", "100.50"]
    assert "| mo-A |" + "  |" * 7 in md  # a row with no runs is all blank
    assert "best-success" in md and "lowest-from-5" in md


def test_csv_and_json_are_well_formed(runs) -> None:
    tables = build_tables(load_eval_runs(runs))
    rows = list(csv.reader(io.StringIO(to_csv(tables))))
    assert rows[0][:5] == ["method", "views", "step", "block", "task"] and len(rows[0]) == 15
    assert rows[0][-3:] == ["nms_mm", "polish_mm", "scenes"]
    assert {(r[-3], r[-2], r[-1]) for r in rows[1:]} == {("0", "0", "test")}
    assert len(rows) == 1 + 2 * 2 * 4  # 2 tables x 2 blocks x 4 tasks
    assert all(len(r) == 15 for r in rows)
    mob = next(r for r in rows if r[:5] == ["gradient", "3", "16", "best-success", "mo-B"])
    assert mob[5:11] == ["", "", "", "", "40.00", "20.00"]
    doc = json.loads(to_json(tables))
    cell = doc[0]["blocks"]["best-success"]["mo-B"]["multi-grasp/multi-NeRF"]
    assert cell["mean_mm"] == pytest.approx(20.0) and cell["best"] is True and cell["stats"]["n"] == 2
    assert doc[0]["blocks"]["best-success"]["mo-A"]["single-grasp/no-NeRF"]["mean_mm"] is None


def test_runs_with_and_without_nms_make_two_tables(tmp_path: Path) -> None:
    plain = make_eval_run(tmp_path, "a", task="so", head="single-grasp", backbone="no-NeRF", errors=[1.0])
    nms = make_eval_run(tmp_path, "b", task="so", head="single-grasp", backbone="no-NeRF", errors=[3.0], nms_mm=10)
    tables = build_tables(load_eval_runs([tmp_path]))
    assert [t.nms_mm for t in tables] == [0.0, 10.0]
    assert "apart" not in tables[0].title and "at least 10 mm apart" in tables[1].title
    cell = ("best-success", "so", ("single-grasp", "no-NeRF"))
    assert tables[0].cells[cell] == pytest.approx(1.0) and tables[1].cells[cell] == pytest.approx(3.0)
    assert tables[1].sources[("so", ("single-grasp", "no-NeRF"))] == str(nms) != str(plain)
    assert [d["nms_mm"] for d in json.loads(to_json(tables))] == [0.0, 10.0]
    md = to_markdown(tables)
    assert md.count("### Table 1") == 2


def test_runs_with_and_without_the_polish_make_two_tables(tmp_path: Path) -> None:
    make_eval_run(tmp_path, "a", task="so", head="single-grasp", backbone="no-NeRF", errors=[2.0])
    make_eval_run(tmp_path, "b", task="so", head="single-grasp", backbone="no-NeRF", errors=[1.0], polish_mm=4)
    tables = build_tables(load_eval_runs([tmp_path]))  # one cell twice would be a UsageError
    assert [t.polish_mm for t in tables] == [0.0, 4.0]
    assert "polished" not in tables[0].title and "polished ±4 mm along d" in tables[1].title
    assert [d["polish_mm"] for d in json.loads(to_json(tables))] == [0.0, 4.0]


def test_two_runs_for_one_cell_is_an_error(tmp_path: Path) -> None:
    a = make_eval_run(tmp_path, "a", task="so", head="single-grasp", backbone="no-NeRF", errors=[1.0])
    b = make_eval_run(tmp_path, "b", task="so", head="single-grasp", backbone="no-NeRF", errors=[2.0])
    with pytest.raises(UsageError, match="same cell"):
        build_tables(load_eval_runs([a, b]))


def test_runs_that_differ_outside_the_key_make_one_table_each(tmp_path: Path) -> None:
    """A topic folder may hold one cell's run twice, for two models or two searches: one table each,
    titled by what tells them apart, instead of an error; a run of another cell goes with the runs that
    share its values."""
    make_eval_run(tmp_path, "a", task="so", head="multi-grasp", backbone="no-NeRF", errors=[1.0])
    b = make_eval_run(tmp_path, "b", task="so", head="multi-grasp", backbone="no-NeRF", errors=[2.0])
    other = make_eval_run(tmp_path, "c", task="mo-A", head="single-grasp", backbone="no-NeRF", errors=[4.0])
    doc = json.loads((b / "manifest.json").read_text())
    doc["config"]["candidates"] = 32
    (b / "manifest.json").write_text(json.dumps(doc))
    tables = build_tables(load_eval_runs([tmp_path]))
    assert [t.variant for t in tables] == ["candidates 16", "candidates 32"]
    cell = ("best-success", "so", ("multi-grasp", "no-NeRF"))
    assert [t.cells[cell] for t in tables] == pytest.approx([1.0, 2.0])
    assert "(candidates 32)" in tables[1].title and tables[1].sources[("so", ("multi-grasp", "no-NeRF"))] == str(b)
    assert ("mo-A", ("single-grasp", "no-NeRF")) in tables[0].sources and str(other) in tables[0].sources.values()
    doc["config"]["candidates"] = 16
    doc["model"]["fingerprint"] = "b" * 64
    (b / "manifest.json").write_text(json.dumps(doc))
    tables = build_tables(load_eval_runs([tmp_path]))
    assert [t.variant for t in tables] == ["model a-model", "model b-model"]  # c: a's fingerprint, a's table
    assert [d["variant"] for d in json.loads(to_json(tables))] == [t.variant for t in tables]


def test_cli_formats_and_figures(runs, tmp_path: Path) -> None:
    for fmt in ("table", "markdown", "csv", "json"):
        res = runner.invoke(app, ["report", *map(str, runs), "--format", fmt])
        assert res.exit_code == 0, res.output
        assert "so" in res.output
    res = runner.invoke(app, ["report", str(runs[0].parent), "--format", "json"])  # a folder of runs
    assert res.exit_code == 0 and json.loads(res.stdout)[0]["blocks"]["best-success"]["so"]
    figs = tmp_path / "figs"
    out_md = tmp_path / "report.md"
    res = runner.invoke(
        app, ["report", *map(str, runs), "--format", "markdown", "--out", str(out_md), "--figures", str(figs)]
    )
    assert res.exit_code == 0, res.output
    assert out_md.read_text().startswith("Report written ") and "\n### Table 1" in out_md.read_text()
    names = sorted(p.name for p in figs.iterdir())
    assert "errors-so-gradient.png" in names and "errors-mo-B-random.png" in names
    assert any(n.startswith("trajectories-so-") for n in names)
    assert not any(n.startswith(".") for n in names)  # no temporary files left
    for p in figs.iterdir():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_bad_inputs(tmp_path: Path) -> None:
    res = runner.invoke(app, ["report", str(tmp_path / "missing")])
    assert res.exit_code == 2 and "does not exist" in res.output
    (tmp_path / "empty").mkdir()
    res = runner.invoke(app, ["report", str(tmp_path / "empty")])
    assert res.exit_code == 2 and "no eval runs" in res.output
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "manifest.json").write_text(json.dumps({"kind": "eval"}))
    res = runner.invoke(app, ["report", str(bad)])
    assert res.exit_code == 2 and "manifest.json" in res.output


def _captured_figure(monkeypatch, draw):
    """Run ``draw()`` with figures.save_png capturing the matplotlib figure instead of closing it."""
    from graspnerf_cli.reporting import figures

    caught = []
    monkeypatch.setattr(figures, "save_png", lambda fig, path: caught.append(fig) or path)
    draw()
    return caught[0]


@pytest.mark.parametrize("errors", [[30.0, 60.0, 300.0], [1.0, 2.0, 4.0]], ids=["symlog", "linear"])
def test_error_figure_labels_every_axis_and_keeps_the_legend_off_the_boxes(tmp_path, monkeypatch, errors) -> None:
    from graspnerf_cli.reporting.figures import error_distribution_figure

    paths = [
        make_eval_run(tmp_path, "a", task="so", head="single-grasp", backbone="no-NeRF", errors=errors),
        make_eval_run(tmp_path, "b", task="so", head="single-grasp", backbone="no-NeRF", errors=errors, views=1),
    ]
    runs = load_eval_runs(paths)
    fig = _captured_figure(monkeypatch, lambda: error_distribution_figure("so", "gradient", runs, tmp_path / "e.png"))
    fig.canvas.draw()
    for ax in fig.axes:
        lo, hi = ax.get_ylim()
        shown = [t for t in ax.get_yticklabels() if t.get_text() and lo <= t.get_position()[1] <= hi]
        assert len(shown) >= 3, [t.get_text() for t in ax.get_yticklabels()]  # symlog once left a single label
        assert all("n = 3" in t.get_text() for t in ax.get_xticklabels())
        assert ax.get_legend() is None  # one figure legend above the panels instead
    assert len(fig.legends) == 1 and "after step 16" in [t.get_text() for t in fig.legends[0].get_texts()]


def test_trajectory_figure_shares_the_heatmap_orientation(tmp_path, monkeypatch) -> None:
    from graspnerf_cli.reporting.figures import trajectory_figure

    (run,) = load_eval_runs([make_eval_run(tmp_path, "t", task="so", head="single-grasp", backbone="no-NeRF",
                                           errors=[5.0])])  # fmt: skip
    res = read_results(run.path)[0]
    fig = _captured_figure(monkeypatch, lambda: trajectory_figure(run, res, tmp_path / "t.png"))
    top, side, _ = fig.axes
    assert top.get_xlabel() == "y (m)" and top.get_ylabel().startswith("x (m")
    assert top.yaxis_inverted()  # x grows downwards, as in `heatmap`
    assert side.get_xlabel() == "y (m)"
    assert "x-single-test@v1 scene 0" in fig._suptitle.get_text()


def test_validation_and_test_runs_of_one_model_make_two_tables(tmp_path) -> None:
    from graspnerf_cli.grasping.evaluation.eval_manifest import EvalManifest

    test_run = make_eval_run(tmp_path, "t", task="mo-B", head="multi-grasp", backbone="no-NeRF", errors=[2.0])
    val_run = make_eval_run(tmp_path, "v", task="mo-B", head="multi-grasp", backbone="no-NeRF", errors=[6.0])
    m = RunDir(val_run).load_manifest(EvalManifest)
    RunDir(val_run).write_manifest(m.model_copy(update={"dataset": m.dataset.model_copy(update={"ref": "x-B-val@v1"})}))
    tables = build_tables(load_eval_runs([test_run, val_run]))
    assert [t.scenes for t in tables] == ["test", "val"]
    assert [t.cells[("best-success", "mo-B", ("multi-grasp", "no-NeRF"))] for t in tables] == [2.0, 6.0]
    assert tables[1].title.endswith("val scenes (smoke: not a result)") and "scenes" not in tables[0].title


def test_figures_of_a_scene_not_in_the_runs_exit_2(runs, tmp_path: Path) -> None:
    figs = tmp_path / "figs"
    res = runner.invoke(app, ["report", *map(str, runs), "--figures", str(figs), "--scene", "999"])
    assert res.exit_code == 2, res.output
    assert "--scene 999 is not among the scenes with trajectories (0, 1)" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and res.stdout == ""  # before any table is printed
    assert not figs.exists() or not list(figs.iterdir())
    res = runner.invoke(app, ["report", *map(str, runs), "--figures", str(figs), "--scene", "1"])
    assert res.exit_code == 0 and any(p.name.endswith("-scene1.png") for p in figs.iterdir())
    no_traj = make_eval_run(tmp_path, "nt", task="so", head="single-grasp", backbone="no-NeRF", errors=[1.0],
                            trajectories=False)  # fmt: skip
    res = runner.invoke(app, ["report", str(no_traj), "--figures", str(tmp_path / "f2"), "--scene", "0"])
    assert res.exit_code == 2 and "no gradient run among these kept trajectories" in res.stderr


def test_a_model_is_named_by_its_run_folder_in_the_tables():
    from graspnerf_cli.grasping.lineage import ModelLineage

    def lineage(path):
        return ModelLineage.model_construct(path=path, fingerprint="0123456789abcdef", backbone="no-NeRF", head="x")

    assert lineage("runs/grasp/pm-e9").name == "pm-e9"
    assert lineage("runs/exp/e1-cnn-near/model").name == "e1-cnn-near"  # a folder called model: its parent
    assert lineage("C:\\runs\\a7").name == "a7"
    assert lineage("").name == "01234567"
