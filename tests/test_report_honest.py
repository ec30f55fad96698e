"""Figures and logs that never mislead: strip plots for few scenes, no steps for a method without
steps, legends clear of the data, bars with counts for categorical bins, whole log lines when piped,
and a report that says where its numbers come from."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from test_report import _captured_figure, make_eval_run
from typer.testing import CliRunner

from graspnerf_cli.cli import app
from graspnerf_cli.reporting import build_tables, load_eval_runs
from graspnerf_cli.reporting.table import SMOKE_NOTE

runner = CliRunner()


def _gids(fig, gid: str) -> list:
    return [a for ax in fig.axes for a in ax.get_children() if a.get_gid() == gid]


def _legends_clear_of_axes(fig) -> None:
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    assert legends
    for leg in legends:
        box = leg.get_window_extent(r)
        for ax in fig.axes:
            assert not box.overlaps(ax.get_window_extent(r)), (leg.get_texts()[0].get_text(), ax.get_title())


@pytest.mark.parametrize(("n", "strip"), [(2, True), (4, True), (5, False)])
def test_few_scenes_are_points_and_many_a_box(tmp_path, monkeypatch, n, strip) -> None:
    from graspnerf_cli.reporting.figures import error_distribution_figure

    run = make_eval_run(tmp_path, "a", task="so", head="single-grasp", backbone="no-NeRF",
                        errors=[1.0 + i for i in range(n)])  # fmt: skip
    runs = load_eval_runs([run])
    fig = _captured_figure(monkeypatch, lambda: error_distribution_figure("so", "gradient", runs, tmp_path / "e.png"))
    strips, boxes = _gids(fig, "strip"), _gids(fig, "box")
    if strip:
        assert len(strips) == 2 * 3 and not boxes  # 2 metrics x 3 steps, every scene a point
        assert all(len(s.get_offsets()) == n for s in strips)
    else:
        assert len(boxes) == 2 * 3 and not strips
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any(("points: each scene" in t) == strip for t in legend if t.startswith("median"))
    _legends_clear_of_axes(fig)


def test_random_search_has_no_step_columns(tmp_path, monkeypatch) -> None:
    from graspnerf_cli.reporting.figures import error_distribution_figure
    from graspnerf_cli.reporting.seal import rows

    run = make_eval_run(tmp_path, "r", task="mo-B", head="multi-grasp", backbone="multi-NeRF", errors=[7.0, 9.0],
                        method="random")  # fmt: skip
    runs = load_eval_runs([run])
    fig = _captured_figure(monkeypatch, lambda: error_distribution_figure("mo-B", "random", runs, tmp_path / "e.png"))
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "one search (no steps)" in legend and not any("after step" in t for t in legend)
    assert len(_gids(fig, "strip")) == 2  # one group per metric, not one per recorded step
    (table,) = build_tables(runs)
    assert "step" not in table.title
    res = runner.invoke(app, ["report", str(run), "--format", "csv"])
    assert res.exit_code == 0
    grad = make_eval_run(tmp_path, "g", task="so", head="single-grasp", backbone="no-NeRF", errors=[1.0])
    tables = build_tables(load_eval_runs([grad]))
    assert "after step 16" in tables[0].title
    assert all(r["step"] is None for r in rows(build_tables(runs)))


def test_trajectory_figure_legends_sit_outside_the_axes(tmp_path, monkeypatch) -> None:
    from graspnerf_cli.grasping.evaluation.eval_results import read_results
    from graspnerf_cli.reporting.figures import trajectory_figure

    (run,) = load_eval_runs([make_eval_run(tmp_path, "t", task="so", head="single-grasp", backbone="no-NeRF",
                                           errors=[5.0])])  # fmt: skip
    res = read_results(run.path)[0]
    fig = _captured_figure(monkeypatch, lambda: trajectory_figure(run, res, tmp_path / "t.png"))
    _legends_clear_of_axes(fig)


def test_report_markdown_states_where_its_numbers_come_from(tmp_path) -> None:
    run = make_eval_run(tmp_path, "a", task="so", head="single-grasp", backbone="no-NeRF", errors=[3.0, 4.0])
    out = tmp_path / "report.md"
    res = runner.invoke(app, ["report", str(run), "--format", "markdown", "--out", str(out)])
    assert res.exit_code == 0, res.output
    text = out.read_text()
    assert res.stdout == text
    head = text.splitlines()[0]
    assert "by graspnerf" in head and "at commit" in head and "Report written 2" in head
    assert (
        f"### Table 1: mean translation error (mm), gradient, 3-views objective, after step 16 ({SMOKE_NOTE})" in text
    )
    assert "preset smoke; scenes per task: so 2; 3-view(s) objective; runs made 2024-01-01" in text


def test_a_table_of_cpu_runs_is_not_marked_smoke(tmp_path) -> None:
    import json

    run = make_eval_run(tmp_path, "a", task="so", head="single-grasp", backbone="no-NeRF", errors=[3.0])
    m = json.loads((run / "manifest.json").read_text())
    m["preset"] = "cpu"
    (run / "manifest.json").write_text(json.dumps(m))
    (table,) = build_tables(load_eval_runs([run]))
    assert SMOKE_NOTE not in table.title and table.provenance.presets == ("cpu",)


def test_a_piped_log_line_is_never_wrapped() -> None:
    line = "declutter: " + "word " * 28 + "end"  # 154 characters, spaces to break at
    code = "from graspnerf_cli.common.cli_support import err_console, console\n" \
           f"err_console.print({line!r}, highlight=False)\nconsole.print({line!r}, highlight=False)\n"  # fmt: skip
    got = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=Path(__file__).parent.parent)  # fmt: skip
    assert got.stderr.splitlines() == [line] and got.stdout.splitlines() == [line]
