"""Run a pipelines/*.sh script against a stand-in CLI that records its calls (and can fail on one)."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def run_pipeline(script: str, tmp_path: Path, fail_on: str = "", **env_extra: str) -> tuple[int, list[list[str]], str]:
    """(exit code, the recorded calls split into words, stderr) of ``bash pipelines/<script>``."""
    log = tmp_path / "calls.txt"
    fake = tmp_path / "fake-graspnerf"
    fake.write_text(
        f'#!/usr/bin/env bash\necho "$*" >> {log}\nif [[ -n "{fail_on}" && "$*" == *"{fail_on}"* ]]; then exit 3; fi\n'
    )
    fake.chmod(0o755)
    env = {**os.environ, "GRASPNERF": str(fake), "GRASPNERF_HOME": str(tmp_path / "home"), **env_extra}
    proc = subprocess.run(
        ["bash", str(REPO / "pipelines" / script)], env=env, cwd=tmp_path, capture_output=True, text=True
    )
    calls = [line.split() for line in log.read_text().splitlines()] if log.exists() else []
    return proc.returncode, calls, proc.stderr


def calls_of(calls: list[list[str]], command: str) -> list[list[str]]:
    return [c for c in calls if c[0] == command]
