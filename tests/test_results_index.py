"""results/INDEX.md: every reprint command it names works on the committed results, and every folder
it names exists. `graspnerf report DIR` runs in-process; label_efficiency.py as a subprocess."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from grasp_fixtures import invoke

ROOT = Path(__file__).resolve().parents[1]
INDEX = ROOT / "results" / "INDEX.md"


def _commands() -> list[str]:
    text = INDEX.read_text(encoding="utf-8")
    return sorted(
        {c for c in re.findall(r"`([^`]+)`", text) if c.startswith(("graspnerf report ", "python pipelines/"))}
    )


def _folders() -> list[str]:
    rows = [ln.split("|") for ln in INDEX.read_text(encoding="utf-8").splitlines() if ln.startswith("| ")]
    return sorted({f for r in rows[1:] if len(r) > 2 for f in re.findall(r"`([^`]+/)`", r[2]) if "<" not in f})


def test_index_names_commands_and_folders() -> None:
    cmds = _commands()
    assert len([c for c in cmds if c.startswith("graspnerf report ")]) >= 15
    for c in cmds:
        assert "<" not in c, f"INDEX.md command with a placeholder: {c}"
    for f in _folders():
        assert (ROOT / "results" / f).is_dir(), f"INDEX.md names results/{f}, which does not exist"


@pytest.mark.parametrize("command", [c for c in _commands() if c.startswith("graspnerf report ")])
def test_every_report_command_in_the_index_exits_0(command: str, monkeypatch) -> None:
    monkeypatch.chdir(ROOT)
    args = shlex.split(command)[2:]
    res = invoke("report", *args, "--format", "markdown")
    assert res.exit_code == 0, f"{command}: {res.output[-500:]}"
    assert "### Table 1" in res.stdout or "GSR" in res.stdout, command


def test_the_label_efficiency_command_in_the_index_runs() -> None:
    (cmd,) = [c for c in _commands() if c.startswith("python pipelines/label_efficiency.py") and "--png" not in c]
    done = subprocess.run([sys.executable, *shlex.split(cmd)[1:]], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-500:]
    assert "frozen" in done.stdout.lower() or "fine-tuned" in done.stdout.lower(), done.stdout[:500]


def test_the_whole_results_folder_reports() -> None:
    """Any topic folder, and results/ as a whole, print their tables (no cell filled twice unnamed)."""
    res = invoke("report", ROOT / "results", "--format", "csv")
    assert res.exit_code == 0, res.output[-500:]
