"""`graspnerf render`: PNG grid of ground truth vs render and the PSNR of each (source, target) pair."""

import json

import cv2
from typer.testing import CliRunner

from graspnerf_cli.cli import app

runner = CliRunner()


def test_render_writes_grid_and_psnrs(multi_dataset, smoke_backbone, tmp_path):
    out = smoke_backbone  # `pretrain --preset smoke` on the multi-B fixture (conftest.py)
    png = tmp_path / "grid.png"
    r = runner.invoke(
        app,
        ["render", "--model", str(out), "--data", str(multi_dataset.path), "--scene", "7", "--png", str(png), "--json"],
    )
    assert r.exit_code == 0, r.output
    res = json.loads(r.stdout[r.stdout.index("{") :])
    assert len(res["pairs"]) == 6 and {p["source"] for p in res["pairs"]} == {"front", "left", "right"}
    assert all(p["source"] != p["target"] and 0 < p["psnr"] < 60 for p in res["pairs"])
    img = cv2.imread(str(png))
    k = round(240 / 80)  # tiles upscaled to about 240 px wide, each under a 26 px label
    assert img.shape[1] == 5 * 80 * k and img.shape[0] > 3 * (64 * k + 26)
    bad = runner.invoke(app, ["render", "--model", str(out), "--data", str(multi_dataset.path), "--scene", "99"])
    assert bad.exit_code == 2 and "out of range" in bad.output


def test_help():
    for cmd in ("pretrain", "render"):
        r = runner.invoke(app, [cmd, "--help"])
        assert r.exit_code == 0 and "--data" in r.output
