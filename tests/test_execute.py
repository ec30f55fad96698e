"""Executed suction grasps (`graspnerf execute`) and clutter removal (`graspnerf declutter`), against the
geometry of real fixture scenes and the real pybullet."""

from __future__ import annotations

import json

import numpy as np
import pytest
from grasp_fixtures import invoke

from graspnerf_cli.grasping.evaluation.execute_scene import execute_on_scene
from graspnerf_cli.sim import CATALOG, Simulator
from graspnerf_cli.sim.execute import execute_grasp
from graspnerf_cli.sim.gripper import GripperConfig
from graspnerf_cli.sim.physics import PhysicsScene, scene_placements
from graspnerf_cli.sim.tasks import Placement

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.fixture(scope="module")
def sim(multi_dataset):
    with Simulator(multi_dataset.manifest.config.sim) as s:
        yield s


def face_centres(placement: Placement) -> np.ndarray:
    """(F, 3) centre of every top-face rectangle of a placement."""
    return placement.face_corners().mean(axis=1)


def footprint_distance(xy: np.ndarray, placement: Placement) -> float:
    """Distance in x-y from a point to the footprint of a placement (0 inside)."""
    local = placement.to_local(np.asarray(xy, dtype=np.float64))
    r = CATALOG[placement.shape].rect_array
    dx = np.maximum(np.maximum(r[:, 0] - local[0], local[0] - r[:, 2]), 0.0)
    dy = np.maximum(np.maximum(r[:, 1] - local[1], local[1] - r[:, 3]), 0.0)
    return float(np.hypot(dx, dy).min())


def test_rebuilt_scene_renders_the_stored_images(multi_dataset, sim):
    # Dynamic bodies (mass, friction) from the stored poses, through the same render path: identical pixels.
    for i in range(len(multi_dataset)):
        scene = multi_dataset[i]
        rgb = PhysicsScene(sim, scene_placements(scene)).render_rgb()
        assert rgb.shape == scene.rgb.shape
        np.testing.assert_array_equal(rgb, scene.rgb, err_msg=f"scene {i}")


def test_top_face_centres_succeed_and_lift_that_object(multi_dataset, sim):
    scene = multi_dataset[0]
    placements = scene_placements(scene)
    assert len(placements) == 5
    for slot, pl in enumerate(placements):
        for centre in face_centres(pl):
            out = execute_grasp(PhysicsScene(sim, placements), centre)
            assert out.success, (slot, CATALOG[pl.shape].name, out)
            assert out.reason is None and out.object_slot == slot
            assert out.rise >= 0.05
            assert out.contact_point[2] == pytest.approx(CATALOG[pl.shape].height, abs=1e-3)


def test_one_cm_above_the_face_succeeds_through_the_guarded_move(multi_dataset, sim):
    placements = scene_placements(multi_dataset[0])
    for slot, pl in enumerate(placements):
        x = face_centres(pl)[0] + [0.0, 0.0, 0.01]
        out = execute_grasp(PhysicsScene(sim, placements), x)
        assert out.success and out.object_slot == slot, out
        # it travelled the 10 cm pre-grasp distance, then 1 cm more to the face
        assert out.travel == pytest.approx(0.11, abs=1e-3)


def test_three_cm_outside_every_object_fails(multi_dataset, sim):
    placements = scene_placements(multi_dataset[0])
    ws = multi_dataset.manifest.config.sim.workspace
    grid = np.stack(np.meshgrid(np.linspace(ws.low[0], ws.high[0], 21), np.linspace(ws.low[1], ws.high[1], 21)), -1)
    far = [xy for xy in grid.reshape(-1, 2) if min(footprint_distance(xy, pl) for pl in placements) >= 0.03]
    assert len(far) >= 3
    top = max(CATALOG[pl.shape].height for pl in placements)
    for xy in far[:: max(1, len(far) // 4)]:
        for z in (top, 0.01):
            out = execute_grasp(PhysicsScene(sim, placements), [xy[0], xy[1], z])
            assert not out.success
            assert out.reason in ("no_contact", "table_contact"), out
            assert (out.reason == "table_contact") == (z - 0.02 <= 0.0), out


def test_beside_an_object_at_mid_height_from_above_fails(sim):
    # A green square (5 x 5 cm, 7 cm high), yaw 0: its +x side face is the plane x = 0.525.
    pl = Placement(1, 0.5, 0.0, 0.0)
    radius = GripperConfig().cup_radius
    expected = {
        0.003: "edge_contact",  # the rim lands on the face's edge, the cup's centre is off it: no seal
        radius + 1e-4: "side_contact",  # the cup slides down the side face and touches it sideways
        0.015: "no_contact",  # clear of the object: 2 cm past x is still 1.5 cm above the table
    }
    for gap, reason in expected.items():
        out = execute_grasp(PhysicsScene(sim, [pl]), [0.525 + gap, 0.0, 0.035])
        assert not out.success and out.reason == reason, (gap, out)
    side = execute_grasp(PhysicsScene(sim, [pl]), [0.525 + radius + 1e-4, 0.0, 0.035])
    assert side.normal_angle_deg > 20.0


def test_an_unheld_object_falls_and_weak_suction_drops(sim):
    pl = Placement(1, 0.5, 0.0, 0.0)
    scene = PhysicsScene(sim, [pl])
    z0 = scene.com_height(scene.bodies[0].body)
    out = execute_grasp(scene, [0.5, 0.0, 0.07])
    assert out.success
    assert scene.com_height(scene.bodies[0].body) > z0 + 0.05  # released at the top of the lift
    scene.step(1.0)
    assert scene.com_height(scene.bodies[0].body) == pytest.approx(z0, abs=2e-3)  # fell back onto the table
    weak = execute_grasp(PhysicsScene(sim, [pl]), [0.5, 0.0, 0.07], cfg=GripperConfig(suction_force=0.05))
    assert not weak.success and weak.reason == "dropped" and weak.rise < 0.05


def test_execute_is_deterministic_and_cli_json_matches(multi_dataset, dataset_store):
    scene = multi_dataset[0]
    pl = scene_placements(scene)[2]
    x = face_centres(pl)[0]
    a = execute_on_scene(multi_dataset.ref, 0, x, store=dataset_store)
    b = execute_on_scene(multi_dataset.ref, 0, x, store=dataset_store)
    assert a == b and a["success"] and a["object_slot"] == 2 and a["object_shape"] == pl.shape
    res = invoke("execute", "--data", multi_dataset.path, "--scene", 0, "--grasp", *x, "--json")
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["success"] is True and doc["object_name"] == CATALOG[pl.shape].name
    assert doc["contact_point"] == pytest.approx(a["contact_point"])
    miss = invoke("execute", "--data", multi_dataset.path, "--scene", 0, "--grasp", 0.3, 0.2, 0.12)
    assert miss.exit_code == 0 and "no contact" in miss.stdout


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--scene", "10"], "outside the dataset"),
        (["--scene", "-1"], "outside the dataset"),
        (["--scene", "0", "--direction", "0", "0", "0"], "zero vector"),
        (["--scene", "0", "--direction", "0", "0", "-2"], "not 1"),
    ],
)
def test_execute_bad_input_exits_2(multi_dataset, extra, message):
    res = invoke("execute", "--data", multi_dataset.path, "--grasp", 0.5, 0.0, 0.05, *extra)
    assert res.exit_code == 2
    assert message in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_oracle_clears_a_smoke_episode(tmp_path, make_generation_config):
    from graspnerf_cli.data import generate_dataset, open_dataset
    from graspnerf_cli.grasping.evaluation.declutter import read_attempts
    from graspnerf_cli.grasping.evaluation.declutter_manifest import DeclutterManifest

    out = tmp_path / "oracle"
    res = invoke(
        "declutter",
        "--method",
        "oracle",
        "--set",
        "B",
        "--episodes",
        1,
        "--image-size",
        "64x80",
        "--out",
        out,
        "--json",
    )
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["run"] == str(out)  # --json carries the run folder
    m = DeclutterManifest.model_validate_json((out / "manifest.json").read_text())
    s = m.summary
    assert s.grasp_success_rate == 1.0 and s.declutter_rate == 1.0
    assert (s.objects_spawned, s.objects_removed, s.attempts, s.attempts_per_object) == (5, 5, 5, 1.0)
    attempts = read_attempts(out)
    assert [a.objects_left for a in attempts] == [5, 4, 3, 2, 1]
    assert all(a.outcome.success and a.translation_error_mm < 1e-6 for a in attempts)
    # A face centre of set B (every part at least 2 cm wide) holds the 7.5 mm cup: every attempt seals
    # geometrically, and the metric agrees with the simulation on all of them.
    assert all(a.seals for a in attempts)
    assert s.seal_counts == {"sealed_success": 5, "sealed_failure": 0, "unsealed_success": 0, "unsealed_failure": 0}
    assert s.seal_agreement == 1.0
    assert m.model is None and m.config is None and m.method == "oracle"
    # The episode is test episode 0 of gen-scenes --set B --split test --seed 0: the same objects and poses.
    gen = generate_dataset(make_generation_config("B", 1, split="test"), tmp_path / "store")
    with open_dataset(str(gen.ref), store=tmp_path / "store") as ds:
        stored = scene_placements(ds[0])
    assert m.episode_seeds == [_test_seed(0, 0)]
    assert sorted(a.object_shape for a in attempts) == sorted(p.shape for p in stored)
    # Same inputs again: skipped, not redone.
    again = invoke(
        "declutter", "--method", "oracle", "--set", "B", "--episodes", 1, "--image-size", "64x80", "--out", out
    )
    assert again.exit_code == 0 and "skipped" in again.stdout
    assert again.stdout.strip().splitlines()[-1] == str(out)  # the last line on stdout is the run folder


def _test_seed(seed: int, episode: int) -> int:
    from graspnerf_cli.data import episode_seed

    return episode_seed("test", seed, episode)


def test_declutter_spawns_the_test_split_objects(tmp_path, make_generation_config):
    from graspnerf_cli.data import generate_dataset, open_dataset
    from graspnerf_cli.sim import SimConfig
    from graspnerf_cli.sim.tasks import sample_episode

    gen = generate_dataset(make_generation_config("A", 2, split="test", seed=3), tmp_path / "store")
    cfg = SimConfig.for_set("A", image_size=(64, 80))
    with open_dataset(str(gen.ref), store=tmp_path / "store") as ds:
        for e in range(2):
            first = ds[5 * e]
            spawned = sample_episode(cfg, _test_seed(3, e), e)[0].placements
            stored = scene_placements(first)
            assert [p.shape for p in spawned] == [p.shape for p in stored]
            np.testing.assert_allclose(
                [(p.x, p.y, p.yaw) for p in spawned], [(p.x, p.y, p.yaw) for p in stored], atol=1e-6
            )


def test_declutter_with_a_model(smoke_grasp_model, tmp_path):
    from graspnerf_cli.grasping.evaluation.declutter import read_attempts

    # The smoke model was trained on 64x80 images; the simulator's default is 128x160.
    bad = invoke("declutter", "--model", smoke_grasp_model, "--set", "single", "--episodes", 1, "--out", tmp_path / "x")
    assert bad.exit_code == 2 and "64x80" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()  # refused before the run folder was made
    # Without --model the shipped general model runs, and one log line says so.
    no_model = invoke("declutter", "--set", "single", "--episodes", 1, "--preset", "smoke", "--out", tmp_path / "y")
    assert no_model.exit_code == 0, no_model.output
    assert "shipped 'general' model" in no_model.stderr
    doc = json.loads((tmp_path / "y" / "manifest.json").read_text())
    assert doc["model"]["path"].endswith("models/general")
    out = tmp_path / "random"
    res = invoke(
        "declutter", "--model", smoke_grasp_model, "--set", "single", "--episodes", 2, "--method", "random",
        "--image-size", "64x80", "--preset", "smoke", "--out", out, "--json",
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    attempts = read_attempts(out)
    s = doc["summary"]
    assert s["attempts"] == len(attempts) >= 2
    assert s["grasp_success_rate"] == pytest.approx(sum(a.outcome.success for a in attempts) / len(attempts))
    assert doc["model"]["path"] == str(smoke_grasp_model) and doc["config"]["method"] == "random"
    # An episode ends when the table is clear or after two failures in a row.
    for e in range(2):
        ep = [a for a in attempts if a.episode == e]
        ok = [a.outcome.success for a in ep]
        assert ok[-1] or ok[-2:] == [False, False]
        assert all(a.score is not None and a.seed is not None for a in ep)


def test_report_prints_the_declutter_table_next_to_table_1(tmp_path):
    from test_report import make_eval_run

    runs = tmp_path / "runs"
    res = invoke(
        "declutter", "--method", "oracle", "--set", "single", "--episodes", 2, "--image-size", "64x80",
        "--out", runs / "declutter-oracle",
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    alone = invoke("report", runs / "declutter-oracle", "--format", "markdown")
    assert alone.exit_code == 0, alone.output
    assert "| so | oracle | oracle | 3 | 2 | 100.0 % | 100.0 % | 1.00 |" in alone.stdout
    make_eval_run(runs / "eval", "e1", task="so", head="single-grasp", backbone="single-NeRF", errors=[3.0, 5.0])
    both = invoke("report", runs, "--format", "json")
    assert both.exit_code == 0, both.output
    doc = json.loads(both.stdout)
    assert doc["table1"][0]["blocks"]["best-success"]["so"]["single-grasp/single-NeRF"]["mean_mm"] == 4.0
    (row,) = doc["declutter"]
    assert (row["task"], row["method"], row["GSR"], row["DR"], row["objects_spawned"]) == ("so", "oracle", 1.0, 1.0, 2)
    rich = invoke("report", runs)
    assert rich.exit_code == 0 and "Table 1" in rich.stdout and "GSR" in rich.stdout
    figs = invoke("report", runs / "declutter-oracle", "--figures", tmp_path / "figs")
    assert figs.exit_code == 0, figs.output
    png = tmp_path / "figs" / "declutter-success-vs-error.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    empty = tmp_path / "empty"
    empty.mkdir()
    assert invoke("report", empty).exit_code == 2


def test_success_by_error_bins():
    from graspnerf_cli.reporting.declutter import success_by_error

    cells = success_by_error([0.0, 1.0, 3.0, 60.0, 70.0], [True, False, True, False, False])
    assert cells[0] == ("0–2", 2, 0.5)
    assert cells[1] == ("2–5", 1, 1.0)
    assert cells[2] == ("5–10", 0, None)
    assert cells[-1] == ("≥50", 2, 0.0)
