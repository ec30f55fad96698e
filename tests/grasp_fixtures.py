"""Fixtures shared by the transfer and heatmap tests: a smoke backbone and a smoke grasp model, made
with the real CLI on the session's fixture datasets. Both sit at fixed paths under the session's base
temp folder, so a second test module that asks for them finds the finished runs (skip-if-identical)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from graspnerf_cli.cli import app


def invoke(*args: str):
    """Run the CLI in-process; returns the click Result (exit_code, stdout, stderr)."""
    return CliRunner().invoke(app, [str(a) for a in args], catch_exceptions=False)


def json_out(result) -> dict:
    return json.loads(result.stdout)


@pytest.fixture(scope="session")
def smoke_backbone(tmp_path_factory: pytest.TempPathFactory, multi_dataset) -> Path:
    """`graspnerf pretrain --preset smoke` on the multi-B fixture (64x80 images)."""
    out = tmp_path_factory.getbasetemp() / "runs" / "backbone-smoke"
    res = invoke("pretrain", "--preset", "smoke", "--data", multi_dataset.path, "--out", out, "--json")
    assert res.exit_code == 0, res.output
    return out


@pytest.fixture(scope="session")
def smoke_grasp_model(tmp_path_factory: pytest.TempPathFactory, smoke_backbone: Path, single_dataset) -> Path:
    """`graspnerf transfer --preset smoke` on the single fixture with the smoke backbone frozen."""
    out = tmp_path_factory.getbasetemp() / "runs" / "grasp-smoke"
    res = invoke(
        "transfer",
        "--backbone",
        smoke_backbone,
        "--data",
        single_dataset.path,
        "--preset",
        "smoke",
        "--out",
        out,
        "--json",
    )
    assert res.exit_code == 0, res.output
    return out
