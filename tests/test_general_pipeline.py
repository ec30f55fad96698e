"""pipelines/general.sh: the general model's recipe, with a stand-in CLI that records its calls.

The stages themselves are tested elsewhere; this checks the script's logic: one set R per colour mode,
a member per seed and length on each, one ensemble of all of them, four test tasks, resumable
trainings, the knobs that narrow the recipe, and that bad knobs and failing stages stop it."""

from __future__ import annotations

from pathlib import Path

from pipeline_fakes import calls_of, run_pipeline


def _arg(call: list[str], flag: str) -> str:
    return call[call.index(flag) + 1]


def _overrides(call: list[str]) -> list[str]:
    return [call[i + 1] for i, a in enumerate(call) if a == "--override"]


def test_the_measured_recipe_trains_eighteen_members_and_evaluates_their_mean(tmp_path: Path) -> None:
    rc, calls, _ = run_pipeline("general.sh", tmp_path)
    assert rc == 0
    gens = calls_of(calls, "gen-scenes")
    train_sets = [g for g in gens if _arg(g, "--set") == "R"]
    assert sorted(_arg(g, "--colors") for g in train_sets) == ["rgb", "rgb-grey"]
    assert all(_arg(g, "--episodes") == "60" and _arg(g, "--seed") == "2" for g in train_sets)
    assert all(_arg(g, "--split") == "train" for g in train_sets)
    assert sorted(_arg(g, "--name") for g in gens if _arg(g, "--split") == "test") == [
        "multi-A-test", "multi-B-test", "multi-C-test", "single-test",
    ]  # fmt: skip

    transfers = calls_of(calls, "transfer")
    assert len(transfers) == 18
    assert all(_arg(t, "--preset") == "cpu-general" and _arg(t, "--backbone") == "none" for t in transfers)
    assert all("--resume" in t and "--force" not in t for t in transfers)
    for colors in ("rgb", "rgb-grey"):
        mine = [t for t in transfers if _arg(t, "--data") == f"grasp-R-{colors}-train"]
        seeds = sorted(o for t in mine for o in _overrides(t) if o.startswith("seed="))
        assert seeds == ["seed=0"] * 2 + ["seed=1"] * 2 + ["seed=2"] * 2 + ["seed=3"] * 2 + ["seed=4"]
        assert sum("epochs=20" in _overrides(t) for t in mine) == 4
    outs = {_arg(t, "--out") for t in transfers}
    assert len(outs) == 18  # no member overwrites another

    (ensemble,) = calls_of(calls, "ensemble")
    members = {ensemble[i + 1] for i, a in enumerate(ensemble) if a == "--model"}
    assert members == outs
    general = _arg(ensemble, "--out")
    evals = calls_of(calls, "evaluate")
    assert sorted(_arg(e, "--data") for e in evals) == ["multi-A-test", "multi-B-test", "multi-C-test", "single-test"]
    assert all(_arg(e, "--model") == general and _arg(e, "--views") == "3" for e in evals)
    assert all(_arg(e, "--candidates") == "2048" and _arg(e, "--method") == "gradient" for e in evals)
    order = [c[0] for c in calls]
    assert max(i for i, c in enumerate(order) if c == "transfer") < order.index("ensemble") < order.index("evaluate")
    assert order[-1] == "report"


def test_knobs_narrow_the_recipe(tmp_path: Path) -> None:
    rc, calls, _ = run_pipeline(
        "general.sh", tmp_path, COLORS="rgb", SHORT_SEEDS="0 1", LONG_SEEDS="", CANDIDATES="4096",
        EVAL_SCENES="0,25", METHODS="gradient random", EVAL_ARGS="--nms-mm 10", FORCE="1",
    )  # fmt: skip
    assert rc == 0
    assert [_arg(g, "--colors") for g in calls_of(calls, "gen-scenes") if _arg(g, "--set") == "R"] == ["rgb"]
    transfers = calls_of(calls, "transfer")
    assert len(transfers) == 2 and not any("epochs=20" in _overrides(t) for t in transfers)
    assert all("--force" in t and "--resume" not in t for t in transfers)
    evals = calls_of(calls, "evaluate")
    assert sorted(_arg(e, "--method") for e in evals) == ["gradient"] * 4 + ["random"] * 4
    assert all(_arg(e, "--candidates") == "4096" and _arg(e, "--scenes") == "0,25" for e in evals)
    assert all(_arg(e, "--nms-mm") == "10" and "--force" in e for e in evals)


def test_jobs_trains_members_in_lanes_and_still_ensembles_after_all_of_them(tmp_path: Path) -> None:
    rc, calls, _ = run_pipeline("general.sh", tmp_path, JOBS="2")
    assert rc == 0
    order = [c[0] for c in calls]
    assert order.count("transfer") == 18
    assert max(i for i, c in enumerate(order) if c == "transfer") < order.index("ensemble")
    logs = sorted(p.name for p in (tmp_path / "home" / "logs").iterdir())
    assert len(logs) == 18 + 4 and "train-rgb-grey-e20-s3.log" in logs


def test_bad_knobs_are_usage_errors_before_anything_runs(tmp_path: Path) -> None:
    for i, (env, needle) in enumerate(
        [
            ({"COLORS": "rgb purple"}, "unknown colour mode 'purple'"),
            ({"SHORT_SEEDS": "0 x"}, "got 'x'"),
            ({"SHORT_SEEDS": "", "LONG_SEEDS": ""}, "both empty"),
            ({"COLORS": "rgb", "SHORT_SEEDS": "0", "LONG_SEEDS": ""}, "one member is not an ensemble"),
            ({"CANDIDATES": "many"}, "CANDIDATES must be a positive integer"),
            ({"METHODS": "gradient beam"}, "unknown method 'beam'"),
            ({"JOBS": "two"}, "JOBS must be a positive integer"),
        ]
    ):
        home = tmp_path / str(i)
        home.mkdir()
        rc, calls, err = run_pipeline("general.sh", home, **env)
        assert rc == 2 and calls == [], env
        assert needle in err, (env, err)


def test_a_failing_member_stops_the_script_before_the_ensemble(tmp_path: Path) -> None:
    rc, calls, _ = run_pipeline("general.sh", tmp_path, fail_on="seed=1 --resume", JOBS="2")
    assert rc == 3
    assert not calls_of(calls, "ensemble") and not calls_of(calls, "evaluate")
