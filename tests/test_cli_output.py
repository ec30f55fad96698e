"""What a user sees around the results: help text, the last stdout line, `runs list`, quiet imports."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import typer
from typer.testing import CliRunner

from graspnerf_cli.cli import EXAMPLES, app

runner = CliRunner()
REPO = Path(__file__).resolve().parents[1]


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}


def test_flags_show_no_value_type_and_every_command_has_an_example() -> None:
    res = runner.invoke(app, ["pretrain", "--help"], terminal_width=200)
    force = next(line for line in res.output.splitlines() if "--force" in line)
    assert "<bool>" not in force and "--preset" in res.output
    root = typer.main.get_command(app)
    for path in EXAMPLES:
        res = runner.invoke(app, [*path.split(), "--help"], terminal_width=200)
        assert res.exit_code == 0 and "Example" in res.output, path
    listed = set()
    for name, cmd in root.commands.items():
        subs = getattr(cmd, "commands", None)
        listed |= {f"{name} {s}" for s in subs} if subs else {name}
    assert listed == set(EXAMPLES), listed ^ set(EXAMPLES)


def test_shell_completion_is_on() -> None:
    res = runner.invoke(app, ["--help"], terminal_width=200)
    assert "--install-completion" in res.output


def test_importing_the_simulator_prints_nothing() -> None:
    proc = subprocess.run([sys.executable, "-c", "import graspnerf_cli.sim.world; print('ok')"], capture_output=True,
                          text=True, env=_env(), check=True)  # fmt: skip
    assert proc.stdout == "ok\n" and "build time" not in proc.stderr


def test_progress_follows_stderr_not_stdout(monkeypatch) -> None:
    from graspnerf_cli.common import cli_support

    monkeypatch.setattr(sys.stdout, "isatty", lambda: False, raising=False)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    assert cli_support.interactive()  # `gen-scenes > ref.txt` still shows its bar


def _fake_runs(root: Path) -> None:
    def write(rel: str, manifest: dict) -> None:
        (root / rel).mkdir(parents=True)
        (root / rel / "manifest.json").write_text(json.dumps(manifest))

    write("nerf/a-very-long-backbone-run-name-that-would-wrap-at-eighty-columns", {
        "kind": "backbone", "datasets": [{"ref": "single-train@v1"}], "metrics": {"heldout_psnr": 24.5}})  # fmt: skip
    write("grasp/g", {"kind": "grasp_model", "backbone": None, "dataset": {"ref": "single-train@v1"},
                      "heldout": {"top1": 0.25}})  # fmt: skip
    write("eval/e", {"kind": "eval", "model": {"path": "/r/grasp/g", "head": "single-grasp", "backbone": "no-NeRF"},
                     "dataset": {"ref": "single-test@v1"}, "method": "gradient", "views": 3,
                     "summary": {"steps": [{"best_success": {"mean_mm": 9.5}}]}})  # fmt: skip
    write("ensemble/x2", {"kind": "grasp_ensemble", "members": [{"path": "/r/grasp/g"}, {"path": "/r/grasp/h"}]})
    write("declutter/d", {"kind": "declutter", "model": {"path": "/r/grasp/g"}, "object_set": "B",
                          "method": "gradient", "views": 3, "episodes": 2,
                          "summary": {"grasp_success_rate": 0.8}})  # fmt: skip
    write("eval/e/checkpoints/x", {"kind": "eval"})  # not a run
    (root / "other").mkdir()
    (root / "other" / "manifest.json").write_text("{not json")


def test_runs_list_json_and_the_env_var(tmp_path, monkeypatch) -> None:
    _fake_runs(tmp_path)
    monkeypatch.setenv("GRASPNERF_RUNS", str(tmp_path))
    res = runner.invoke(app, ["runs", "list", "--json"])
    assert res.exit_code == 0, res.output
    rows = json.loads(res.stdout)
    assert [(r["kind"], r["name"]) for r in rows] == [
        ("nerf", "nerf/a-very-long-backbone-run-name-that-would-wrap-at-eighty-columns"),
        ("grasp", "grasp/g"),
        ("ensemble", "ensemble/x2"),
        ("eval", "eval/e"),
        ("declutter", "declutter/d"),
    ]
    assert [r["metric"]["value"] for r in rows] == [24.5, 0.25, 2, 9.5, 0.8]
    assert "single-test@v1" in rows[3]["lineage"] and rows[0]["age_s"] >= 0
    assert "g, h" in rows[2]["lineage"] and "set B" in rows[4]["lineage"]
    monkeypatch.setenv("GRASPNERF_RUNS", str(tmp_path / "missing"))
    res = runner.invoke(app, ["runs", "list"])
    assert res.exit_code == 2 and "GRASPNERF_RUNS" in res.stderr


def test_runs_list_skips_a_manifest_that_is_not_utf8(tmp_path, monkeypatch) -> None:
    _fake_runs(tmp_path)
    bad = tmp_path / "grasp" / "x"
    bad.mkdir(parents=True)
    (bad / "manifest.json").write_bytes(b"\xff\xfe{")
    monkeypatch.setenv("GRASPNERF_RUNS", str(tmp_path))
    res = runner.invoke(app, ["runs", "list", "--json"])
    assert res.exit_code == 0, res.output
    assert "grasp/x" not in [r["name"] for r in json.loads(res.stdout)]


def test_runs_list_finds_the_pipelines_runs(tmp_path, monkeypatch) -> None:
    monkeypatch.delenv("GRASPNERF_RUNS", raising=False)
    monkeypatch.chdir(tmp_path)
    res = runner.invoke(app, ["runs", "list"])
    assert res.exit_code == 2, res.output
    assert "looked in runs, quickstart-out/runs, general-out/runs" in res.stderr
    _fake_runs(tmp_path / "quickstart-out" / "runs")
    _fake_runs(tmp_path / "general-out" / "runs")
    res = runner.invoke(app, ["runs", "list", "--json"])
    assert res.exit_code == 0, res.output
    assert "listing quickstart-out/runs and general-out/runs" in res.stderr
    paths = [r["path"] for r in json.loads(res.stdout)]
    assert len(paths) == 10 and sum(p.startswith("general-out") for p in paths) == 5
    (tmp_path / "runs").mkdir()  # ./runs, when it exists, is the default
    res = runner.invoke(app, ["runs", "list", "--json"])
    assert res.exit_code == 0 and json.loads(res.stdout) == []


def test_piped_tables_do_not_wrap(tmp_path) -> None:
    _fake_runs(tmp_path)
    proc = subprocess.run([sys.executable, "-m", "graspnerf_cli", "runs", "list", "--dir", str(tmp_path)],
                          capture_output=True, text=True, env=_env(), check=True)  # fmt: skip
    assert "a-very-long-backbone-run-name-that-would-wrap-at-eighty-columns" in proc.stdout
    assert "24.50 dB PSNR" in proc.stdout
