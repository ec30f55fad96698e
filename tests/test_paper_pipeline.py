"""pipelines/paper.sh: the shape of the experiment matrix it runs, with a stand-in CLI that records its calls.

The real stages are tested elsewhere and run end to end in test_pipeline.py; what this checks is the
script's own logic: 6 training sets, 3 backbones x 2 heads, 4 tasks x 2 objectives, baselines, ONLY,
EVAL_SCENES, and that a failing stage stops the script."""

from __future__ import annotations

from pathlib import Path

from pipeline_fakes import calls_of as _of
from pipeline_fakes import run_pipeline


def _run(tmp_path: Path, fail_on: str = "", **env_extra: str) -> tuple[int, list[list[str]]]:
    rc, calls, _ = run_pipeline("paper.sh", tmp_path, fail_on, **env_extra)
    return rc, calls


def test_full_matrix_at_the_cpu_preset(tmp_path: Path) -> None:
    rc, calls = _run(tmp_path, PRESET="cpu")
    assert rc == 0
    assert len(_of(calls, "gen-scenes")) == 8  # 4 training sets of the paper's sizes + 4 test tasks
    assert len(_of(calls, "pretrain")) == 2
    transfers = _of(calls, "transfer")
    backbones = sorted(c[c.index("--backbone") + 1].rsplit("/", 1)[-1] for c in transfers)
    assert backbones == ["multi", "multi", "none", "none", "single", "single"]
    evals = _of(calls, "evaluate")
    gradient = [c for c in evals if "--method" not in c]
    assert len(gradient) == 6 * 4 * 2
    assert sorted({c[c.index("--views") + 1] for c in gradient}) == ["1", "3"]
    methods = sorted(c[c.index("--method") + 1] for c in evals if "--method" in c)
    assert methods == ["cem"] * 4 + ["random"] * 4
    assert all(c[c.index("--preset") + 1] == "cpu" for c in transfers + evals)
    assert not any("--scenes" in c for c in evals)
    assert _of(calls, "report")
    # an interrupted training continues from its checkpoint; evaluations skip finished runs themselves
    assert all("--resume" in c and "--force" not in c for c in _of(calls, "pretrain") + transfers)
    assert not any("--resume" in c or "--force" in c for c in evals)


def test_force_redoes_every_stage_instead_of_resuming(tmp_path: Path) -> None:
    rc, calls = _run(tmp_path, PRESET="cpu", FORCE="1")
    assert rc == 0
    runs = _of(calls, "pretrain") + _of(calls, "transfer") + _of(calls, "evaluate")
    assert runs and all("--force" in c and "--resume" not in c for c in runs)


def test_only_and_eval_scenes_narrow_the_matrix(tmp_path: Path) -> None:
    rc, calls = _run(tmp_path, PRESET="cpu", ONLY="multi-multi", EVAL_SCENES="0,25")
    assert rc == 0
    assert len(_of(calls, "transfer")) == 1
    evals = _of(calls, "evaluate")
    assert len(evals) == 4 * 2 + 8
    assert all(c[c.index("--scenes") + 1] == "0,25" for c in evals)


def test_a_failing_stage_stops_the_script(tmp_path: Path) -> None:
    rc, calls = _run(tmp_path, fail_on="nerf-multi-A-train --preset")
    assert rc == 3
    assert not _of(calls, "transfer") and not _of(calls, "report")


def test_unknown_preset_is_a_usage_error(tmp_path: Path) -> None:
    rc, calls = _run(tmp_path, PRESET="laptop")
    assert rc == 2 and calls == []


def test_jobs_runs_the_same_stages_in_lanes_with_their_logs(tmp_path: Path) -> None:
    (tmp_path / "one").mkdir()
    (tmp_path / "two").mkdir()
    rc1, seq = _run(tmp_path / "one", PRESET="cpu")
    rc2, par = _run(tmp_path / "two", PRESET="cpu", JOBS="2")
    assert rc1 == rc2 == 0

    def norm(calls, home):
        return sorted(tuple(a.replace(str(tmp_path / home), "HOME") for a in c) for c in calls)

    assert norm(par, "two") == norm(seq, "one")  # the same commands, in another order
    order = [c[0] for c in par]
    # no frozen transfer before both pretrains, no evaluation before every transfer, the report last
    first_frozen = min(
        i for i, c in enumerate(par) if c[0] == "transfer" and "none" not in c[c.index("--backbone") + 1]
    )
    assert max(i for i, c in enumerate(order) if c == "pretrain") < first_frozen
    assert max(i for i, c in enumerate(order) if c == "transfer") < order.index("evaluate")
    assert order[-2:] == ["report", "report"]
    logs = sorted(p.name for p in (tmp_path / "two" / "home" / "logs").iterdir())
    assert "pretrain-multi.log" in logs and "transfer-multi-multi.log" in logs and len(logs) == 2 + 6 + 56


def test_jobs_a_failing_lane_stops_the_script_and_bad_jobs_is_a_usage_error(tmp_path: Path) -> None:
    rc, calls = _run(tmp_path, fail_on="nerf-multi-A-train --preset", PRESET="cpu", JOBS="2")
    assert rc == 3
    assert not _of(calls, "evaluate") and not _of(calls, "report")
    (tmp_path / "bad").mkdir()
    rc, calls = _run(tmp_path / "bad", PRESET="cpu", JOBS="two")
    assert rc == 2 and not calls
