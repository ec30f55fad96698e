"""pipelines/quickstart.sh at PRESET=smoke: from nothing to a well-formed report; a re-run skips every stage."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
STAGE_DONE = re.compile(r"skipp|reusing|up to date|nothing generated", re.IGNORECASE)


def _run(home: Path) -> str:
    env = {**os.environ, "PRESET": "smoke", "GRASPNERF_HOME": str(home),
           "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}  # fmt: skip
    proc = subprocess.run(["bash", str(REPO / "pipelines" / "quickstart.sh")], env=env, cwd=home,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=900)  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-5000:]
    return proc.stdout


def _stages(log: str) -> dict[str, str]:
    parts = re.split(r"^== (.+)$", log, flags=re.MULTILINE)
    return {parts[i]: parts[i + 1] for i in range(1, len(parts) - 1, 2)}


def test_quickstart_smoke_then_rerun_skips(tmp_path: Path) -> None:
    _run(tmp_path)
    report = (tmp_path / "report.md").read_text()
    header, _, body = report.partition("\n")
    assert header.startswith("Report written ") and " at commit " in header  # provenance first
    assert "### Table 1" in body and "**best-success**" in body and "**lowest-from-5**" in body
    assert "smoke: not a result" in body  # the quickstart's smoke-preset tables say what they are
    from graspnerf_cli.reporting.seal import TITLE as SEAL_TITLE

    table1, _, seals = report.partition(SEAL_TITLE)
    so = [line for line in table1.splitlines() if line.startswith("| so |")]
    assert len(so) == 4  # gradient and random tables x two blocks
    assert seals and "seal rate" in seals  # the seal rates of the same eval runs follow Table 1
    cells = [c.strip().strip("*") for c in so[0].strip("|").split("|")]
    # single-grasp no-NeRF and single-NeRF, and the fused multi-grasp no-NeRF model, are filled
    assert len(cells) == 8 and all(float(cells[k]) > 0 for k in (1, 2, 4))
    assert [cells[k] for k in (3, 5, 6)] == ["", "", ""]  # the columns it does not train are blank
    assert any(p.name.startswith("trajectories-") for p in (tmp_path / "figures").iterdir())

    rerun = _stages(_run(tmp_path))
    work = {name: text for name, text in rerun.items() if name != "report"}
    assert len(work) >= 6
    for name, text in work.items():
        assert STAGE_DONE.search(text), f"stage '{name}' did work on a re-run:\n{text}"
    assert (tmp_path / "report.md").read_text() == report
