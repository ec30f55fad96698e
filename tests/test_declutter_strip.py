"""The episode strip of `graspnerf report --figures` for declutter runs (reporting/episode_strip.py):
the episode replayed in the real pybullet from the run's seeds and checked against its attempts.jsonl."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest
from grasp_fixtures import invoke

from graspnerf_cli.reporting.declutter import split_runs
from graspnerf_cli.reporting.episode_strip import replay_episode, strip_figure

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.fixture(scope="module")
def oracle_run(tmp_path_factory):
    """The oracle on one mo-B episode (five objects, five attempts) at 64x80."""
    out = tmp_path_factory.mktemp("strip") / "oracle-B"
    res = invoke(
        "declutter", "--method", "oracle", "--set", "B", "--episodes", 1, "--image-size", "64x80", "--out", out
    )
    assert res.exit_code == 0, res.output
    return out


@pytest.fixture(scope="module")
def weak_run(tmp_path_factory):
    """The oracle with a suction too weak to hold anything: every grasp is dropped (physics to replay)."""
    from graspnerf_cli.grasping.evaluation.declutter import DeclutterRequest, declutter
    from graspnerf_cli.grasping.search.config import OptimizeConfig
    from graspnerf_cli.sim.gripper import GripperConfig

    out = tmp_path_factory.mktemp("strip") / "weak-single"
    declutter(DeclutterRequest(None, "single", 1, "oracle", OptimizeConfig(), image_size=(64, 80), out=out,
                               gripper=GripperConfig(suction_force=0.01), log=lambda s: None))  # fmt: skip
    return out


def _run(path):
    (run,) = split_runs([path])[1]
    return run


def _attempts(path) -> list[dict]:
    return [json.loads(x) for x in (path / "attempts.jsonl").read_text().splitlines() if x]


def _cv2_pixel(x, K, E) -> np.ndarray:
    rvec, _ = cv2.Rodrigues(E[:3, :3])
    uv, _ = cv2.projectPoints(np.asarray([x], dtype=np.float64), rvec, E[:3, 3], K, None)
    return uv.reshape(2)


def test_the_replay_follows_the_record_and_the_strip_marks_each_grasp(oracle_run):
    run = _run(oracle_run)
    recorded = _attempts(oracle_run)
    replay = replay_episode(run, 0)
    assert len(replay.attempts) == len(recorded) == 5
    assert replay.first_difference is None, [a.differences for a in replay.attempts]
    want = [a["outcome"]["object_slot"] for a in recorded if a["outcome"]["success"]]
    assert replay.replayed_removals == replay.recorded_removals == want
    assert sorted(want) == [0, 1, 2, 3, 4] and replay.final_left == 0
    # Each image is the scene before its attempt: fewer objects (fewer non-table pixels) every time.
    table = replay.final_rgb[0, 0]
    busy = [int((a.rgb != table).any(axis=-1).sum()) for a in replay.attempts]
    assert busy == sorted(busy, reverse=True) and len(set(busy)) == 5
    assert not (replay.final_rgb != table).any()

    fig = strip_figure(replay)
    axes = fig.axes
    assert len(axes) == 5 + 1  # one panel per attempt and the final table
    cam = replay.camera
    for ax, a in zip(axes, recorded, strict=False):
        (ring,) = [ln for ln in ax.get_lines() if ln.get_gid() == "grasp"]
        uv = np.array([ring.get_xdata()[0], ring.get_ydata()[0]], dtype=np.float64)
        np.testing.assert_allclose(uv, _cv2_pixel(a["x"], cam.K, cam.extrinsics), atol=1e-6)
        assert ring.get_markeredgecolor() == "lime"
        title = ax.get_title()
        assert f"attempt {a['attempt']}: lifted {a['outcome']['object_name']}" in title
        assert f"error {a['translation_error_mm']:.1f} mm" in title
        assert 0 <= uv[0] < cam.width and 0 <= uv[1] < cam.height
    assert "0 object(s) left" in axes[-1].get_title()
    assert "every attempt matches the record" in fig.texts[0].get_text()
    from graspnerf_cli.reporting.figures import pyplot

    pyplot().close(fig)


def test_failed_grasps_replay_their_physics_and_are_drawn_red(weak_run):
    run = _run(weak_run)
    recorded = _attempts(weak_run)
    assert [a["outcome"]["reason"] for a in recorded] == ["dropped", "dropped"]  # two failures end it
    replay = replay_episode(run, 0)
    assert replay.first_difference is None, [a.differences for a in replay.attempts]
    assert [a.replayed.rise for a in replay.attempts] == pytest.approx([a["outcome"]["rise"] for a in recorded])
    assert replay.replayed_removals == [] and replay.final_left == 1
    fig = strip_figure(replay)
    assert len(fig.axes) == 3
    for ax in fig.axes[:2]:
        (ring,) = [ln for ln in ax.get_lines() if ln.get_gid() == "grasp"]
        assert ring.get_markeredgecolor() == "red" and "failed: dropped" in ax.get_title()
    from graspnerf_cli.reporting.figures import pyplot

    pyplot().close(fig)


def test_report_figures_write_the_strip_png(oracle_run, tmp_path):
    figs = tmp_path / "figs"
    res = invoke("report", oracle_run, "--figures", figs, "--format", "csv")
    assert res.exit_code == 0, res.output
    png = figs / "declutter-episode-oracle-B-episode0.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"wrote {png}" in res.stderr and "warning" not in res.stderr
    assert not [p for p in figs.iterdir() if p.suffix != ".png"]  # no temporary file left
    far = invoke("report", oracle_run, "--figures", figs, "--episode", 1)
    assert far.exit_code == 2 and "--episode 1" in far.stderr and len(far.stderr.strip().splitlines()) == 1


def test_a_replay_that_differs_from_the_record_is_said_not_hidden(oracle_run, tmp_path):
    run_dir = tmp_path / "tampered"
    shutil.copytree(oracle_run, run_dir)
    lines = _attempts(run_dir)
    lines[2]["x"] = [lines[2]["x"][0], lines[2]["x"][1] + 0.25, lines[2]["x"][2]]  # beside every object
    (run_dir / "attempts.jsonl").write_text("".join(json.dumps(a) + "\n" for a in lines))
    replay = replay_episode(_run(run_dir), 0)
    assert replay.first_difference == 2
    assert any("outcome" in d and "recorded lifted" in d for d in replay.attempts[2].differences)
    assert replay.replayed_removals != replay.recorded_removals
    assert replay.final_left == 0  # the record's removals are followed, so later panels stay comparable
    fig = strip_figure(replay)
    notes = [ax.get_xlabel() for ax in fig.axes]
    assert "REPLAY DIFFERS" in notes[2] and "no_contact" in notes[2] and not notes[1] and not notes[-1]
    assert "REPLAY DIFFERS FROM THE RECORD from attempt 2" in fig.texts[0].get_text()
    res = invoke("report", run_dir, "--figures", tmp_path / "figs", "--format", "csv")
    assert res.exit_code == 0, res.output
    assert "differs from its record at attempt 2" in res.stderr


@pytest.mark.parametrize("damage", ["missing", "garbage", "field", "truncated", "renumbered"])
def test_a_missing_or_corrupt_attempts_file_exits_2(oracle_run, tmp_path, damage):
    run_dir = tmp_path / "damaged"
    shutil.copytree(oracle_run, run_dir)
    f = run_dir / "attempts.jsonl"
    lines = f.read_text().splitlines(keepends=True)
    if damage == "missing":
        f.unlink()
    elif damage == "garbage":
        f.write_text("".join(lines[:2]) + "{not json\n" + "".join(lines[3:]))
    elif damage == "field":
        f.write_text(lines[0].replace('"objects_left":', '"objects_lef":') + "".join(lines[1:]))
    elif damage == "truncated":
        f.write_text("".join(lines[:-1]))
    else:  # the right count, but attempt 1 twice and no attempt 3
        f.write_text("".join(lines[:3]) + lines[3].replace('"attempt":3,', '"attempt":1,') + "".join(lines[4:]))
    res = invoke("report", run_dir, "--figures", tmp_path / "figs")
    assert res.exit_code == 2, res.output
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.output
    want = {
        "missing": "has no attempts.jsonl",
        "garbage": "line 3",
        "field": "line 1",
        "truncated": "holds 4",
        "renumbered": "episode 0 has attempts [0, 1, 1, 2, 4]",
    }[damage]
    assert want in res.stderr
    assert not (tmp_path / "figs" / "declutter-episode-damaged-episode0.png").exists()


def test_a_run_rendered_with_egl_replays_here(oracle_run, tmp_path):
    """A run made with the EGL renderer replays with the CPU renderer (the same scene; no EGL loaded)."""
    run_dir = tmp_path / "egl"
    shutil.copytree(oracle_run, run_dir)
    m = json.loads((run_dir / "manifest.json").read_text())
    m["sim"]["renderer"] = "egl"
    (run_dir / "manifest.json").write_text(json.dumps(m))
    replay = replay_episode(_run(run_dir), 0)
    assert replay.first_difference is None and len(replay.attempts) == 5


def test_a_run_with_compressed_attempts_reports_and_draws_the_same(oracle_run, tmp_path):
    from graspnerf_cli.common.jsonl import write_gzip

    run_dir = tmp_path / "oracle-B"
    shutil.copytree(oracle_run, run_dir)
    write_gzip(run_dir / "attempts.jsonl")
    (run_dir / "attempts.jsonl").unlink()
    plain = invoke("report", oracle_run, "--format", "csv")
    res = invoke("report", run_dir, "--figures", tmp_path / "figs", "--format", "csv")
    assert res.exit_code == 0, res.output
    assert res.stdout.replace(str(run_dir), str(oracle_run)) == plain.stdout
    assert (tmp_path / "figs" / "declutter-episode-oracle-B-episode0.png").is_file()


def test_success_by_error_is_bars_with_their_counts(oracle_run, weak_run, tmp_path, monkeypatch):
    from graspnerf_cli.reporting import declutter as report

    caught = []
    monkeypatch.setattr("graspnerf_cli.reporting.figures.save_png", lambda fig, path: caught.append(fig) or path)
    runs = [_run(oracle_run), _run(weak_run)]
    report.success_figure(runs, tmp_path)
    (fig,) = caught
    left, right = fig.axes
    assert not left.get_lines() and not right.get_lines()  # categorical bins: no joining lines
    bars = [p for p in left.patches if p.get_gid() == "bar"]
    attempts = [report.load_attempts(r.path, r.manifest) for r in runs]
    cells = [report.success_by_error([a.translation_error_mm for a in at], [a.outcome.success for a in at])
             for at in attempts]  # fmt: skip
    assert len(bars) == sum(1 for c in cells for _, n, _ in c if n)
    counts = sorted(int(t.get_text()[2:]) for t in left.texts)
    assert counts == sorted(n for c in cells for _, n, _ in c if n)
    assert sum(counts) == sum(len(a) for a in attempts)
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    for ax in fig.axes:
        assert not fig.legends[0].get_window_extent(r).overlaps(ax.get_window_extent(r))
