"""Helpers for the tests that drive the CLI in-process. (The smoke backbone and grasp-model fixtures
are in conftest.py, so tests ask for them by name without importing anything.)"""

from __future__ import annotations

import json

from typer.testing import CliRunner

from graspnerf_cli.cli import app


def invoke(*args: str):
    """Run the CLI in-process; returns the click Result (exit_code, stdout, stderr)."""
    return CliRunner().invoke(app, [str(a) for a in args], catch_exceptions=False)


def json_out(result) -> dict:
    return json.loads(result.stdout)


def smoke_transfer_args(backbone, data, out) -> list:
    """The `transfer` command that made ``smoke_grasp_model`` (a test re-runs it to see it skipped)."""
    return ["transfer", "--backbone", backbone, "--data", data, "--preset", "smoke", "--out", out, "--json"]


def interrupted_copy(run, part, keep: str):
    """A copy of a finished run as a kill would leave it: no manifest, no weights, one checkpoint ``keep``."""
    import shutil

    from graspnerf_cli.common.runs import RunDir

    shutil.copytree(run, part)
    (part / "manifest.json").unlink()
    (part / "weights.safetensors").unlink()
    for p in RunDir(part).checkpoint_paths():
        if p.name != keep:
            p.unlink()
    return part
