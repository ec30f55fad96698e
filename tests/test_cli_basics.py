"""The CLI as a user meets it: every command has --help, errors exit with the right code."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from graspnerf_cli import __version__
from graspnerf_cli.cli import app
from graspnerf_cli.commands.schema_export import export_schemas, manifest_models, stale_schemas

runner = CliRunner()
REPO = Path(__file__).resolve().parents[1]


def _command_paths() -> list[list[str]]:
    root = typer.main.get_command(app)
    paths: list[list[str]] = [[]]

    def walk(cmd, prefix: list[str]) -> None:
        # typer ships its own copy of click, whose groups are no instances of the installed one's
        if getattr(cmd, "commands", None) is not None:
            for name, sub in cmd.commands.items():
                paths.append(prefix + [name])
                walk(sub, prefix + [name])

    walk(root, [])
    return paths


@pytest.mark.parametrize("path", _command_paths(), ids=lambda p: " ".join(p) or "graspnerf")
def test_every_command_has_help(path: list[str]) -> None:
    result = runner.invoke(app, [*path, "--help"])
    assert result.exit_code == 0, result.output
    assert "Usage" in result.output


def test_version() -> None:
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0
    assert result.output == f"graspnerf {__version__}\n"


def test_the_version_is_the_release_pyproject_and_changelog_name() -> None:
    pyproject = (REPO / "pyproject.toml").read_text()
    assert re.search(r'^version = "([^"]+)"$', pyproject, re.M).group(1) == __version__ == "0.2.0"
    changelog = (REPO / "CHANGELOG.md").read_text()
    assert f"## [{__version__}] - " in changelog
    assert changelog.index("## [Unreleased]") < changelog.index(f"## [{__version__}]")


def test_unknown_command_is_a_usage_error() -> None:
    result = runner.invoke(app, ["no-such-command"])
    assert result.exit_code == 2


def test_committed_schemas_match_the_models() -> None:
    assert stale_schemas(REPO / "schemas") == [], "run `graspnerf schema export` and commit schemas/"


def test_schema_export_writes_every_model(tmp_path: Path) -> None:
    written = export_schemas(tmp_path)
    assert {p.name for p in written} == {f"{name}.schema.json" for name in manifest_models()}
    assert stale_schemas(tmp_path) == []
    (tmp_path / "orphan.schema.json").write_text("{}")
    assert "orphan.schema.json" in stale_schemas(tmp_path)
    result = runner.invoke(app, ["schema", "check", "--out", str(tmp_path)])
    assert result.exit_code == 2
    assert "out of date" in result.output


def test_importing_the_cli_loads_no_torch_timm_or_pybullet() -> None:
    """The command line starts fast: torch, timm and pybullet load inside the commands that need them."""
    import subprocess
    import sys

    code = (
        "import sys, typer, graspnerf_cli.cli as cli; typer.main.get_command(cli.app); "
        "print(','.join(m for m in ('torch', 'timm', 'pybullet') if m in sys.modules))"
    )
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "", f"importing graspnerf_cli.cli loaded {proc.stdout.strip()}"
