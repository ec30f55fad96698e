"""Geometry of the catalogue and of placed objects, checked against real pybullet bodies."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from graspnerf_cli.sim import CATALOG, MAX_FACES, OBJECT_SETS, SimConfig, catalog_table, sample_episode
from graspnerf_cli.sim.tasks import Placement
from graspnerf_cli.sim.world import World

PAPER = {  # name -> (height, sets) from the paper's section Experiments
    "red cross": (0.05, {"single", "A", "B"}),
    "green square": (0.07, {"A"}),
    "yellow rectangle": (0.015, {"A"}),
    "dark-blue L": (0.03, {"A"}),
    "orange T 0.09": (0.09, {"A"}),
    "turquoise square": (0.08, {"B"}),
    "green long rectangle": (0.02, {"B"}),
    "white U": (0.06, {"B"}),
    "dark-blue double-L": (0.03, {"B"}),
    "blue rectangle": (0.04, {"C"}),
    "yellow L": (0.02, {"C"}),
    "orange T 0.07": (0.07, {"C"}),
    "purple block-ring": (0.05, {"C"}),
}


@pytest.fixture(scope="module")
def world():
    w = World()
    yield w
    w.close()


def shoelace(quad: np.ndarray) -> float:
    x, y = quad[:, 0], quad[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def test_catalogue_matches_paper():
    rows = catalog_table()
    assert [r["name"] for r in rows] == list(PAPER)
    for r in rows:
        height, sets = PAPER[r["name"]]
        assert r["height_m"] == height and set(r["sets"]) == sets
        assert 1 <= len(r["rects_m"]) <= MAX_FACES
        # Footprints of 4-8 cm (the long rectangle is 8 x 3 cm).
        assert 0.04 - 1e-9 <= max(r["extent_m"]) <= 0.08 + 1e-9, r["name"]
        assert min(r["extent_m"]) >= 0.03 - 1e-9, r["name"]
    assert {k: len(v) for k, v in OBJECT_SETS.items()} == {"single": 1, "A": 5, "B": 5, "C": 4}


@pytest.mark.parametrize("shape", range(len(CATALOG)))
def test_top_face_area_matches_analytic(world, shape):
    obj = CATALOG[shape]
    rng = np.random.default_rng(shape)
    pl = Placement(shape, 0.5 + rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(-np.pi, np.pi))
    # World-frame quads: counter-clockwise (positive area) and summing to the analytic area.
    quads = pl.face_corners()
    assert all(shoelace(q) > 0 for q in quads)
    assert sum(shoelace(q) for q in quads) == pytest.approx(obj.area, rel=1e-9)
    assert np.allclose(quads[..., 2], obj.height)
    # The built body: cast a 1 mm grid of rays straight down; hits at the top height measure the area.
    world.reset()
    body = world.add(pl)
    lo, hi = p.getAABB(body, physicsClientId=world.client)
    assert hi[2] == pytest.approx(obj.height, abs=1e-3) and lo[2] == pytest.approx(0.0, abs=1e-3)
    step = 0.001
    xs = np.arange(lo[0] + step / 2, hi[0], step)
    ys = np.arange(lo[1] + step / 2, hi[1], step)
    gx, gy = np.meshgrid(xs, ys)
    starts = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, obj.height + 0.05)], 1)
    ends = starts.copy()
    ends[:, 2] = -0.005
    hits = 0
    for i in range(0, len(starts), 10000):
        res = p.rayTestBatch(starts[i : i + 10000].tolist(), ends[i : i + 10000].tolist(), physicsClientId=world.client)
        hits += sum(1 for r in res if r[0] == body and abs(r[3][2] - obj.height) < 1e-4)
    assert hits * step * step == pytest.approx(obj.area, rel=0.03)


@pytest.mark.parametrize(("name", "opening"), [("white U", (0.0, 0.01)), ("purple block-ring", (0.0, 0.0))])
def test_openings_stay_open(world, name, opening):
    shape = [o.name for o in CATALOG].index(name)
    world.reset()
    yaw = 0.7
    pl = Placement(shape, 0.5, 0.0, yaw)
    body = world.add(pl)
    c, s = np.cos(yaw), np.sin(yaw)
    x = 0.5 + c * opening[0] - s * opening[1]
    y = 0.0 + s * opening[0] + c * opening[1]
    hit = p.rayTest([x, y, 0.3], [x, y, -0.05], physicsClientId=world.client)[0]
    assert hit[0] == world.table and hit[3][2] == pytest.approx(0.0, abs=1e-4)
    # Control: a ray through the wall hits the object at its top.
    wall = pl.face_corners()[0].mean(0)
    hit = p.rayTest([wall[0], wall[1], 0.3], [wall[0], wall[1], -0.05], physicsClientId=world.client)[0]
    assert hit[0] == body and hit[3][2] == pytest.approx(CATALOG[shape].height, abs=1e-4)


@pytest.mark.parametrize("object_set", ["A", "B", "C"])
def test_multi_object_footprints_do_not_overlap(world, object_set):
    cfg = SimConfig.for_set(object_set)
    lo, hi = np.asarray(cfg.workspace.low[:2]), np.asarray(cfg.workspace.high[:2])
    for episode in range(4):
        placed = sample_episode(cfg, seed=11, episode=episode)[0].placements
        assert len(placed) == 5
        world.reset()
        bodies = [world.add(pl) for pl in placed]
        for pl in placed:
            xy = pl.face_corners()[..., :2].reshape(-1, 2)
            assert np.all(xy >= lo - 1e-9) and np.all(xy <= hi + 1e-9)
        for i in range(5):
            for j in range(i + 1, 5):
                near = p.getClosestPoints(
                    bodies[i], bodies[j], distance=0.9 * cfg.placement_margin, physicsClientId=world.client
                )
                assert near == (), f"episode {episode}: objects {i} and {j} closer than the margin"
        # Control: the same check does see an object placed 5 mm next to another.
        close = world.add(Placement(placed[0].shape, placed[0].x + 0.005, placed[0].y, placed[0].yaw))
        assert p.getClosestPoints(bodies[0], close, distance=0.009, physicsClientId=world.client) != ()
