"""Compressed per-run files (common/jsonl.py, pipelines/compress_results.py): a run whose results.jsonl
is results.jsonl.gz reads and reports as its plain original; a damaged .gz is corrupt data (exit 3)."""

from __future__ import annotations

import gzip
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from grasp_fixtures import invoke
from test_report import make_eval_run

from graspnerf_cli.common.errors import DataCorruptionError
from graspnerf_cli.common.jsonl import gzip_bytes, read_jsonl_lines, write_gzip
from graspnerf_cli.grasping.evaluation.eval_manifest import RESULTS_FILE
from graspnerf_cli.reporting.runs import read_eval_results

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture()
def plain_and_gz(tmp_path: Path) -> tuple[Path, Path]:
    plain = make_eval_run(tmp_path / "plain", "so-run", task="so", head="multi-grasp", backbone="no-NeRF",
                          errors=[1.5, 2.25, 7.0])  # fmt: skip
    gz = tmp_path / "gz" / "so-run"
    shutil.copytree(plain, gz)
    write_gzip(gz / RESULTS_FILE)
    (gz / RESULTS_FILE).unlink()
    return plain, gz


def test_gzip_is_reproducible() -> None:
    data = b'{"scene":0}\n' * 100
    assert gzip_bytes(data) == gzip_bytes(data)  # no mtime, no file name in the header
    assert gzip.decompress(gzip_bytes(data)) == data
    assert gzip_bytes(data)[4:8] == b"\0\0\0\0"  # mtime 0


def test_a_gz_run_reads_and_reports_as_its_plain_original(plain_and_gz, tmp_path: Path) -> None:
    plain, gz = plain_and_gz
    assert not (gz / RESULTS_FILE).exists() and (gz / (RESULTS_FILE + ".gz")).is_file()
    assert read_eval_results(gz) == read_eval_results(plain)
    for fmt in ("markdown", "json", "csv"):
        a = invoke("report", plain, "--format", fmt)
        b = invoke("report", gz, "--format", fmt)
        assert a.exit_code == 0 and b.exit_code == 0, b.output
        assert b.stdout.replace(str(gz), str(plain)) == a.stdout
    figs = invoke("report", gz, "--figures", tmp_path / "figs", "--format", "csv")
    assert figs.exit_code == 0, figs.output
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == [
        "errors-so-gradient.png",
        "trajectories-so-multi-grasp-no-NeRF-scene0.png",
    ]


@pytest.mark.parametrize("damage", ["truncated", "not-gzip", "not-utf8"])
def test_a_damaged_gz_is_corrupt_data(plain_and_gz, tmp_path: Path, damage: str) -> None:
    _, gz = plain_and_gz
    f = gz / (RESULTS_FILE + ".gz")
    data = f.read_bytes()
    f.write_bytes(
        {"truncated": data[: len(data) // 2], "not-gzip": b"{not gzip}\n", "not-utf8": gzip_bytes(b"\xff\xfe\n")}[
            damage
        ]
    )
    with pytest.raises(DataCorruptionError):
        read_jsonl_lines(gz / RESULTS_FILE)
    res = invoke("report", gz, "--figures", tmp_path / "figs")
    assert res.exit_code == 3, res.output
    err = res.stderr.strip().splitlines()
    assert len(err) == 1 and "results.jsonl.gz" in err[0] and "Traceback" not in res.output


def test_compress_results_keeps_the_tables_and_the_first_trajectory(plain_and_gz, tmp_path: Path) -> None:
    plain, _ = plain_and_gz
    out = tmp_path / "committed"
    shutil.copytree(plain.parent, out)
    done = subprocess.run(
        [sys.executable, str(ROOT / "pipelines" / "compress_results.py"), str(out), "--compact",
         "--trajectories", "first"], capture_output=True, text=True)  # fmt: skip
    assert done.returncode == 0, done.stderr
    run = out / plain.name
    assert not list(out.rglob("*.jsonl")) and (run / (RESULTS_FILE + ".gz")).is_file()
    again = gzip_bytes(gzip.decompress((run / (RESULTS_FILE + ".gz")).read_bytes()))
    assert again == (run / (RESULTS_FILE + ".gz")).read_bytes()
    before, after = read_eval_results(plain), read_eval_results(run)
    assert [r.trajectory is not None for r in after] == [True, False, False]
    for a, b in zip(before, after, strict=True):
        assert b.records.keys() == a.records.keys()
        for k in a.records:
            assert b.records[k].best_success_mm == pytest.approx(a.records[k].best_success_mm, rel=1e-6)
            assert np.allclose(b.records[k].positions, a.records[k].positions, rtol=1e-6, atol=0)
    a = invoke("report", plain, "--format", "json")
    b = invoke("report", run, "--format", "json")
    assert b.exit_code == 0 and json.loads(b.stdout.replace(str(run), str(plain))) == json.loads(a.stdout)
