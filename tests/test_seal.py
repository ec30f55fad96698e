"""The seal metric: a suction cup sent straight down seals when its disc lies entirely on one top face.
Checked against shapely, against `execute` in pybullet on an analytic scene, and through evaluate's
records, its summary and the report's seal-rate column."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from typer.testing import CliRunner

from graspnerf_cli.cli import app
from graspnerf_cli.common.faces import clearance, face_centre
from graspnerf_cli.grasping.evaluation.eval_results import scene_result, summarise
from graspnerf_cli.grasping.evaluation.metrics import scene_faces, scene_quads, seals
from graspnerf_cli.grasping.search.result import OptimizationResult, TopK
from graspnerf_cli.sim import CATALOG, SimConfig, Simulator
from graspnerf_cli.sim.catalog import MAX_FACES, MAX_OBJECTS
from graspnerf_cli.sim.execute import execute_grasp
from graspnerf_cli.sim.gripper import GripperConfig
from graspnerf_cli.sim.physics import PhysicsScene
from graspnerf_cli.sim.tasks import Placement

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

G = GripperConfig()
R = G.cup_radius
REACH = (G.overshoot, G.pregrasp)
# The analytic scene: a green square (5 x 5 cm, 7 cm high) square to the axes, a dark-blue L (6 x 6 cm,
# 2 cm arms, 3 cm high) and a red cross (6 x 6 cm, 2 cm arms, 5 cm high), both turned.
SQUARE = Placement(1, 0.42, -0.09, 0.0)
PLACEMENTS = [SQUARE, Placement(3, 0.57, 0.02, 0.5), Placement(0, 0.42, 0.10, 0.3)]


def _faces(placements=PLACEMENTS) -> list[np.ndarray]:
    return [p.face_corners() for p in placements]


def _scene(placements=PLACEMENTS) -> SimpleNamespace:
    """A Scene's ground-truth arrays (padded as in a dataset) for the placements."""
    faces = np.zeros((MAX_OBJECTS, MAX_FACES, 4, 3), dtype=np.float32)
    count = np.zeros(MAX_OBJECTS, dtype=np.int32)
    shape = np.full(MAX_OBJECTS, -1, dtype=np.int32)
    for j, p in enumerate(placements):
        q = p.face_corners()
        faces[j, : len(q)], count[j], shape[j] = q, len(q), p.shape
    return SimpleNamespace(top_faces=faces, top_face_count=count, obj_shape=shape, obj_count=len(placements),
                           episode=0, step=0)  # fmt: skip


@pytest.fixture(scope="module")
def sim():
    with Simulator(SimConfig.for_set("A")) as s:
        yield s


def test_a_cup_at_a_face_centre_seals_and_one_a_millimetre_inside_an_edge_does_not():
    h = CATALOG[1].height
    edge = SQUARE.x + 0.025  # the square's +x edge
    pts = np.array(
        [
            [SQUARE.x, SQUARE.y, h],  # the face's centre
            [edge - 0.001, SQUARE.y, h],  # 1 mm inside the edge: the disc overhangs by 6.5 mm
            [edge - R - 1e-6, SQUARE.y, h],  # the disc just fits
            [edge - R + 1e-6, SQUARE.y, h],  # ... and just does not
            [SQUARE.x, SQUARE.y, h + 0.01],  # 1 cm above: the guarded move reaches the face
            [SQUARE.x, SQUARE.y, h + 0.021],  # 2.1 cm above: it stops 2 cm past x, before the face
            [SQUARE.x, SQUARE.y, h - 0.05],  # 5 cm below (inside the object): it starts 10 cm above x
        ]
    )
    assert seals(pts, _faces(), R, REACH).tolist() == [True, False, True, False, True, False, True]


def test_seal_is_the_disc_inside_the_union_of_the_quads_against_shapely():
    shapely = pytest.importorskip("shapely")
    from shapely.geometry import Point, Polygon

    rng = np.random.default_rng(3)
    for face in _faces():
        poly = shapely.union_all([Polygon(q[:, :2]) for q in face], grid_size=1e-9)
        lo, hi = face[..., :2].reshape(-1, 2).min(0), face[..., :2].reshape(-1, 2).max(0)
        xy = rng.uniform(lo, hi, size=(600, 2))
        pts = np.c_[xy, np.full(len(xy), face[0, 0, 2])]
        clear = clearance(pts, face)
        away = np.abs(clear - R) > 1e-5  # shapely's disc is a polygon inscribed in the circle
        disc_inside = np.array([poly.contains(Point(p).buffer(R, quad_segs=256)) for p in xy])
        mine = seals(pts, [face], R, REACH)
        np.testing.assert_array_equal(mine[away], disc_inside[away])
        assert mine.any() and not mine.all()


def test_the_disc_may_cross_the_seam_between_two_quads_of_one_face():
    cross = _faces()[2]
    centre = PLACEMENTS[2]
    # 1 cm from the centre along the arm: the disc straddles the seam between the centre bar and the arm
    c, s = np.cos(centre.yaw), np.sin(centre.yaw)
    x = np.array([[centre.x + 0.01 * c, centre.y + 0.01 * s, CATALOG[0].height]])
    assert seals(x, [cross], R, REACH)[0]
    assert not seals(x, [cross], 0.0101, REACH)[0]  # wider than the 2 cm arm


def test_a_higher_face_under_the_disc_blocks_the_seal():
    low = np.array([[[0.40, -0.05, 0.02], [0.50, -0.05, 0.02], [0.50, 0.05, 0.02], [0.40, 0.05, 0.02]]])
    high = np.array([[[0.464, -0.01, 0.06], [0.476, -0.01, 0.06], [0.476, 0.01, 0.06], [0.464, 0.01, 0.06]]])
    pts = np.array([[0.42, 0.0, 0.02], [0.458, 0.0, 0.02], [0.47, 0.0, 0.06]])
    # far from the high face; 6 mm from it (it reaches under the disc); on the high face (1.2 cm: too narrow)
    assert seals(pts, [low, high], R, REACH).tolist() == [True, False, False]
    assert seals(pts, [low, high], 0.004, REACH).tolist() == [True, True, True]


def test_seal_agrees_with_execute_on_an_analytic_scene(sim):
    """Every candidate that seals geometrically succeeds when executed and lifts that object; among them
    each face's centre and a grid over the objects."""
    faces = _faces()
    centres = np.array([face_centre(f) for f in faces])
    assert seals(centres, faces, R, REACH).all()
    grid = np.stack(np.meshgrid(np.linspace(0.38, 0.61, 11), np.linspace(-0.13, 0.14, 11)), -1).reshape(-1, 2)
    on = [np.c_[grid, np.full(len(grid), f[0, 0, 2] + 0.001)] for f in faces]  # 1 mm above each face
    candidates = np.concatenate([centres, *[p[seals(p, faces, R, REACH)] for p in on]])
    assert len(candidates) >= 12
    for x in candidates:
        out = execute_grasp(PhysicsScene(sim, PLACEMENTS), x)
        assert out.success, (x, out)
        assert clearance(x[None], faces[out.object_slot])[0] >= R  # it lifted the face the disc is on
    # a candidate 1 mm inside an edge does not seal; execute's own suction check, which only asks that
    # the cup's centre line meet the face, still lifts it: the seal metric is the stricter of the two
    edge = np.array([[SQUARE.x + 0.024, SQUARE.y, CATALOG[1].height]])
    assert not seals(edge, faces, R, REACH)[0]
    assert execute_grasp(PhysicsScene(sim, PLACEMENTS), edge[0]).success


def test_evaluate_records_the_seals_of_the_top_five_and_summarises_them():
    scene = _scene()
    faces = scene_faces(scene)
    assert [len(f) for f in faces] == [1, 2, 3]
    centres = np.array([face_centre(f) for f in faces])
    edge = [SQUARE.x + 0.024, SQUARE.y, CATALOG[1].height]
    air = [0.5, 0.0, 0.11]
    first = np.array([centres[0], edge, air, centres[1], centres[2]])  # top-1 seals
    second = np.array([edge, air, air, centres[2], air])  # top-1 does not; the fourth does
    third = np.array([air] * 5)
    results = []
    for i, top in enumerate((first, second, third)):
        res = OptimizationResult("gradient", {16: TopK(top, np.arange(5.0)[::-1])}, evaluations=5, initial=top)
        results.append(scene_result(i, scene, scene_quads(scene), res))
    assert results[0].records["16"].seals == [True, False, False, True, True]
    assert results[1].records["16"].seals == [False, False, False, True, False]
    cfg = SimpleNamespace(record=(16,))
    s = summarise(results, cfg, [1.0] * 3)
    assert s.steps[0].seal_rate == pytest.approx(1 / 3) and s.steps[0].seal_rate_of_5 == pytest.approx(2 / 3)
    assert s.seal_radius_mm == pytest.approx(7.5)
    # a results line written before the seal metric still reads, and then there is no rate
    old = json.loads(results[0].model_dump_json())
    old["records"]["16"].pop("seals")
    again = type(results[0]).model_validate(old)
    assert again.records["16"].seals is None
    assert summarise([again], cfg, [1.0]).steps[0].seal_rate is None


def test_report_shows_a_seal_rate_column(tmp_path: Path):
    from test_report import make_eval_run

    from graspnerf_cli.common.runs import RunDir
    from graspnerf_cli.grasping.evaluation.eval_manifest import RESULTS_FILE, EvalManifest, SceneResult

    old = make_eval_run(tmp_path, "old", task="so", head="single-grasp", backbone="no-NeRF", errors=[3.0, 5.0])
    new = make_eval_run(tmp_path, "new", task="mo-B", head="multi-grasp", backbone="no-NeRF", errors=[2.0, 4.0])
    # give the second run seals: the first scene's top-1 seals, the second's fourth candidate only
    run = RunDir(new)
    results = [SceneResult.model_validate_json(line) for line in (new / RESULTS_FILE).read_text().splitlines()]
    for r, flags in zip(results, ([True] * 5, [False, False, False, True, False]), strict=True):
        for rec in r.records.values():
            rec.seals = flags
    (new / RESULTS_FILE).write_text("".join(r.model_dump_json() + "\n" for r in results))
    m = run.load_manifest(EvalManifest)
    summary = summarise(results, m.config, [0.5, 0.5])
    (new / "manifest.json").write_text(m.model_copy(update={"summary": summary}).model_dump_json(indent=2))

    runner = CliRunner()
    md = runner.invoke(app, ["report", str(tmp_path), "--format", "markdown"])
    assert md.exit_code == 0, md.output
    lines = md.stdout.splitlines()
    header = next(line for line in lines if "seal rate" in line and line.startswith("| task"))
    assert [c.strip() for c in header.strip("|").split("|")][-2:] == ["seal rate", "seal rate of 5"]
    row = [
        c.strip() for c in next(line for line in lines if line.startswith("| mo-B | multi-grasp")).strip("|").split("|")
    ]
    assert row == ["mo-B", "multi-grasp / no-NeRF", "gradient", "3", "16", "3.00", "50.0 %", "100.0 %"]
    assert not any(line.startswith("| so | single-grasp") for line in lines)  # the old run has no seal rates
    js = json.loads(runner.invoke(app, ["report", str(tmp_path), "--format", "json"]).stdout)
    cell = js[0]["blocks"]["best-success"]["mo-B"]["multi-grasp/no-NeRF"]
    assert (cell["seal_rate"], cell["seal_rate_of_5"]) == (0.5, 1.0)
    assert js[0]["blocks"]["best-success"]["so"]["single-grasp/no-NeRF"]["seal_rate"] is None
    table = runner.invoke(app, ["report", str(tmp_path)])
    assert table.exit_code == 0 and "seal rate" in table.stdout and "50.0 %" in table.stdout
    # only runs without seal rates: the report is what it was
    alone = runner.invoke(app, ["report", str(old), "--format", "markdown"])
    assert alone.exit_code == 0 and "seal rate" not in alone.stdout
