"""Set R (`gen-scenes --set R`): random footprints from the catalogue's families, heights, colours,
determinism and bad input. Real pybullet, no mocks."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from typer.testing import CliRunner

from graspnerf_cli.cli import app
from graspnerf_cli.sim import SimConfig, Simulator, sample_episode
from graspnerf_cli.sim.catalog import CATALOG
from graspnerf_cli.sim.config import RandomObjects, Workspace
from graspnerf_cli.sim.random_objects import (
    FAMILIES,
    MIN_COLOR_DISTANCE,
    MIN_PART_SHARE,
    RANDOM_SHAPE_BASE,
    TABLE_RGB,
    min_area,
    random_color,
    random_object,
)

runner = CliRunner()
SMALL = ["--image-size", "64x80", "--shard-size", "4"]


def _analytic_area(family: str, dx: float, dy: float, t: float) -> float:
    """Top-face area from the family's dimensions alone (not from the rectangles)."""
    return {
        "square": dx * dy,
        "rectangle": dx * dy,
        "long rectangle": dx * dy,
        "cross": dx * t + dy * t - t * t,
        "L": dx * dy - (dx - t) * (dy - t),
        "T": dx * t + (dy - t) * t,
        "U": dx * dy - (dx - 2 * t) * (dy - t),
        "block-ring": dx * dy - (dx - 2 * t) * (dy - 2 * t),
        "double-L": (dx / 2 + t / 2) * t * 2 + t * (dy - 2 * t),
    }[family]


def _part_width(family: str, r: np.ndarray) -> float:
    """The part width t read back from the family's defining rectangle (0 for one-rectangle families)."""
    if len(r) == 1:
        return 0.0
    k, axis = {"cross": (1, 0), "L": (0, 0), "double-L": (1, 0), "T": (1, 0), "U": (0, 0), "block-ring": (0, 1)}[family]
    return float(r[k, 2 + axis] - r[k, axis])


def _grid_union_area(r: np.ndarray, n: int = 400) -> tuple[float, int]:
    """Area of the union by a fine grid over the bounding box, and the most rectangles covering a cell."""
    xs = np.linspace(r[:, 0].min(), r[:, 2].max(), n, endpoint=False) + (r[:, 2].max() - r[:, 0].min()) / (2 * n)
    ys = np.linspace(r[:, 1].min(), r[:, 3].max(), n, endpoint=False) + (r[:, 3].max() - r[:, 1].min()) / (2 * n)
    X, Y = np.meshgrid(xs, ys)
    cover = np.zeros(X.shape, int)
    for x0, y0, x1, y1 in r:
        cover += (X >= x0) & (X < x1) & (Y >= y0) & (Y < y1)
    cell = (r[:, 2].max() - r[:, 0].min()) * (r[:, 3].max() - r[:, 1].min()) / n**2
    return float((cover > 0).sum() * cell), int(cover.max())


def test_random_footprints_are_disjoint_bounded_and_have_the_analytic_area():
    rng = np.random.default_rng(123)
    seen = set()
    for _ in range(300):
        code, obj = random_object(rng)
        family = FAMILIES[code - RANDOM_SHAPE_BASE]
        seen.add(family)
        assert obj.shape == family and obj.name == f"random {family}"
        r = obj.rect_array
        assert 1 <= len(r) <= 4
        assert np.all(r[:, 2] > r[:, 0]) and np.all(r[:, 3] > r[:, 1])
        # Disjoint: no two rectangles share interior.
        for i in range(len(r)):
            for j in range(i + 1, len(r)):
                ox = min(r[i, 2], r[j, 2]) - max(r[i, 0], r[j, 0])
                oy = min(r[i, 3], r[j, 3]) - max(r[i, 1], r[j, 1])
                assert ox <= 1e-9 or oy <= 1e-9, (family, r)
        # Bounding box centred on the origin; its longer side in 4-8 cm, no side of any part below 1 cm.
        dx, dy = obj.extent
        assert abs(r[:, 0].min() + r[:, 2].max()) < 2e-6 and abs(r[:, 1].min() + r[:, 3].max()) < 2e-6
        assert 0.04 - 1e-6 <= max(dx, dy) <= 0.08 + 1e-6, (family, dx, dy)
        assert np.all(np.minimum(r[:, 2] - r[:, 0], r[:, 3] - r[:, 1]) >= MIN_PART_SHARE * 0.04 - 1e-6), family
        # Area: the catalogue's sum of rectangles = the family's formula = the union on a grid.
        t = _part_width(family, r)
        assert obj.area == pytest.approx(_analytic_area(family, dx, dy, t), rel=1e-4), family
        union, most = _grid_union_area(r)
        assert most == 1, f"{family}: overlapping rectangles"
        assert union == pytest.approx(obj.area, rel=0.02), family
        # Large enough to be seen: at least the catalogue's smallest top face (20 cm^2).
        assert obj.area >= min_area((0.04, 0.08)) - 1e-9 and min_area((0.04, 0.08)) == pytest.approx(20e-4)
        # Colour: away from the table's; height 1-10 cm.
        assert np.linalg.norm(np.asarray(obj.color) - TABLE_RGB) >= MIN_COLOR_DISTANCE - 1e-6
        assert 0.01 <= obj.height <= 0.10
    assert seen == set(FAMILIES)


@pytest.mark.parametrize("extent", [(0.04, 0.04), (0.02, 0.03), (0.1, 0.1)])
def test_every_family_meets_the_area_floor_of_any_size_range(extent):
    # Narrow ranges too: the floor never makes a family impossible (no endless redraw).
    rng = np.random.default_rng(5)
    families = set()
    for _ in range(100):
        code, obj = random_object(rng, extent)
        families.add(code)
        assert obj.area >= min_area(extent) - 1e-12
        assert max(obj.extent) <= extent[1] + 1e-6
    assert len(families) == len(FAMILIES)


def test_episodes_place_five_random_objects_in_range_and_without_overlap():
    cfg = SimConfig.for_set("R")
    assert cfg.task == "multi" and cfg.random_objects == RandomObjects()
    heights = []
    for ep in range(20):
        scenes = sample_episode(cfg, 7, ep)
        assert len(scenes) == 5 and len(scenes[0].placements) == 5
        for pl in scenes[0].placements:
            assert pl.shape >= RANDOM_SHAPE_BASE and pl.custom is not None
            heights.append(pl.obj.height)
            corners = pl.face_corners()[..., :2].reshape(-1, 2)
            assert np.all(corners >= np.asarray(cfg.workspace.low[:2]) - 1e-9)
            assert np.all(corners <= np.asarray(cfg.workspace.high[:2]) + 1e-9)
        # The same seed and episode give the same objects and poses.
        again = sample_episode(cfg, 7, ep)
        assert again[0].placements == scenes[0].placements
    h = np.asarray(heights)
    assert h.min() >= 0.01 and h.max() <= 0.10 and h.max() - h.min() > 0.05  # spread over the range


def test_rendered_scenes_record_the_random_objects():
    cfg = SimConfig.for_set("R", image_size=(64, 80))
    layouts = sample_episode(cfg, 3, 0)
    with Simulator(cfg) as sim:
        scenes = sim.generate_episode(3, 0)
    s = scenes[0]
    for k, pl in enumerate(layouts[0].placements):
        obj = pl.obj
        assert s["obj_shape"][k] == pl.shape
        assert np.allclose(s["obj_color"][k], obj.color) and s["obj_height"][k] == pytest.approx(obj.height)
        quads = s["top_faces"][k, : s["top_face_count"][k]]
        assert s["top_face_count"][k] == len(obj.rects)
        assert np.allclose(quads[..., 2], obj.height)
        x, y = quads[..., 0], quads[..., 1]
        area = 0.5 * np.abs(np.sum(x * np.roll(y, -1, 1) - np.roll(x, -1, 1) * y, axis=1)).sum()
        assert area == pytest.approx(obj.area, rel=1e-4)
    # The demonstrated grasp lies on the top face of the object removed next, and the cameras see it.
    gx = s["grasp_x"]
    assert gx[2] == pytest.approx(s["obj_height"][s["grasp_object"]], abs=1e-6)
    assert (s["valid_mask"].reshape(3, -1).sum(1) > 0).sum() >= 2


def _shards(path):
    return {p.name: p.read_bytes() for p in sorted(path.glob("shard-*.h5"))}


def test_same_seed_same_bytes_for_one_and_two_workers_and_verify(tmp_path):
    refs = []
    for k, workers in enumerate((1, 2)):
        store = tmp_path / f"s{k}"
        r = runner.invoke(
            app, ["gen-scenes", "--set", "R", "--episodes", "2", "--seed", "5", "--out", str(store),
                  "--workers", str(workers), "--json", *SMALL],
        )  # fmt: skip
        assert r.exit_code == 0, r.output
        refs.append(json.loads(r.stdout))
    a, b = (_shards(tmp_path / f"s{k}" / "multi-R-train" / "v1") for k in (0, 1))
    assert len(a) == 3 and a == b
    assert refs[0]["fingerprint"] == refs[1]["fingerprint"] and refs[0]["ref"] == "multi-R-train@v1"
    r = runner.invoke(app, ["datasets", "verify", "multi-R-train", "--out", str(tmp_path / "s0")])
    assert r.exit_code == 0, r.output
    man = json.loads((tmp_path / "s0" / "multi-R-train" / "v1" / "manifest.json").read_text())
    assert man["config"]["set"] == "R" and man["config"]["sim"]["random_objects"] == {
        "extent_m": [0.04, 0.08],
        "height_m": [0.01, 0.1],
    }
    # Another seed: other objects.
    r = runner.invoke(
        app, ["gen-scenes", "--set", "R", "--episodes", "2", "--seed", "6", "--out", str(tmp_path / "s2"), *SMALL]
    )
    assert r.exit_code == 0
    assert _shards(tmp_path / "s2" / "multi-R-train" / "v1") != a
    # datasets show names the random families.
    r = runner.invoke(
        app, ["datasets", "show", "multi-R-train", "--out", str(tmp_path / "s0"), "--scene", "0", "--json"]
    )
    names = [o["name"] for o in json.loads(r.stdout)["scene_info"]["objects"]]
    assert len(names) == 5 and all(n.startswith("random ") for n in names)


def test_size_and_height_ranges_are_recorded_and_respected(tmp_path):
    r = runner.invoke(
        app, ["gen-scenes", "--set", "R", "--episodes", "1", "--out", str(tmp_path), "--size-cm", "5-6",
              "--height-cm", "2-3", "--name", "r-narrow", *SMALL],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    from graspnerf_cli.data import open_dataset

    with open_dataset("r-narrow", store=tmp_path) as ds:
        assert ds.manifest.config.sim.random_objects == RandomObjects(extent_m=(0.05, 0.06), height_m=(0.02, 0.03))
        s = ds[0]
        assert np.all((s.obj_height >= 0.02 - 1e-6) & (s.obj_height <= 0.03 + 1e-6))


@pytest.mark.parametrize(
    "args, message",
    [
        (["--size-cm", "4-14"], "cannot place its objects"),
        (["--size-cm", "30-40"], "--size-cm"),
        (["--size-cm", "8-4"], "minimum exceeds"),
        (["--size-cm", "big"], "MIN-MAX"),
        (["--height-cm", "1-20"], "workspace height"),
    ],
)
def test_unplaceable_or_bad_ranges_exit_2_at_once(tmp_path, args, message):
    t0 = time.perf_counter()
    r = runner.invoke(app, ["gen-scenes", "--set", "R", "--episodes", "50", "--out", str(tmp_path), *args, *SMALL])
    assert r.exit_code == 2, r.output
    assert message in r.output and "Traceback" not in r.output
    assert time.perf_counter() - t0 < 5.0
    assert not any(tmp_path.iterdir())  # nothing written


def test_size_ranges_only_apply_to_set_r(tmp_path):
    r = runner.invoke(app, ["gen-scenes", "--set", "B", "--episodes", "1", "--out", str(tmp_path), "--size-cm", "4-8"])
    assert r.exit_code == 2 and "only apply to --set R" in r.output


def test_a_workspace_too_small_for_the_objects_is_rejected():
    with pytest.raises(ValueError, match="cannot place its objects"):
        SimConfig.for_set("R", workspace=Workspace(low=(0.45, -0.05, 0.0), high=(0.55, 0.05, 0.12)))
    with pytest.raises(ValueError, match="only applies to set R"):
        SimConfig.for_set("B", random_objects=RandomObjects())


def test_catalogue_sets_are_untouched_by_the_random_set():
    # Dumps of catalogue configs carry no random_objects key (their fingerprints predate set R).
    assert "random_objects" not in SimConfig.for_set("B").model_dump()
    assert len(CATALOG) < RANDOM_SHAPE_BASE


def test_random_top_faces_are_at_least_8x8_px_in_two_cameras():
    # Each object alone at a random pose, 128x160: the design's visibility floor (docs/SIMULATION.md).
    from graspnerf_cli.sim.tasks import _sample_pose

    cfg = SimConfig.for_set("R")
    rng = np.random.default_rng(11)
    with Simulator(cfg) as sim:
        for _ in range(24):
            code, obj = random_object(rng)
            scene = sim.render_placements([_sample_pose(code, cfg, rng, obj)])
            px = np.sort(scene["valid_mask"].reshape(3, -1).sum(1))
            assert px[-2] >= 64, (obj.name, obj.extent, obj.height, px)


def test_hsv_colours_are_the_hexcone_model_and_darker_than_rgb_ones():
    import colorsys

    from graspnerf_cli.sim.random_objects import _hsv_to_rgb

    rng = np.random.default_rng(3)
    for h, sat, v in rng.random((200, 3)):
        assert np.allclose(_hsv_to_rgb(h, sat, v), colorsys.hsv_to_rgb(h, sat, v), atol=1e-12)
    drawn = {c: np.array([random_color(np.random.default_rng(i), c) for i in range(2000)]) for c in ("rgb", "hsv")}
    for c, colours in drawn.items():
        assert colours.min() >= 0.0 and colours.max() <= 0.95 + 1e-12, c
        assert np.linalg.norm(colours - TABLE_RGB, axis=1).min() >= MIN_COLOR_DISTANCE, c
    dark = {c: float((colours.max(axis=1) < 0.5).mean()) for c, colours in drawn.items()}
    # rgb: every channel below 0.5 with probability (0.45/0.9)^3 = 1/8; hsv: value < 0.5 for 0.3/0.75 = 0.4
    assert dark["rgb"] < 0.2 and dark["hsv"] > 0.35, dark
    with pytest.raises(ValueError, match="rgb, hsv or rgb-grey"):
        random_color(rng, "lab")


def test_rgb_grey_colours_add_whites_and_blacks_and_keep_the_rgb_cube():
    from graspnerf_cli.sim.random_objects import GREY_SHARE

    drawn = {c: np.array([random_color(np.random.default_rng(i), c) for i in range(4000)]) for c in ("rgb", "rgb-grey")}
    for c, colours in drawn.items():
        assert colours.min() >= 0.05 - 1e-12 and colours.max() <= 0.95 + 1e-12, c
        assert np.linalg.norm(colours - TABLE_RGB, axis=1).min() >= MIN_COLOR_DISTANCE, c
    grey = drawn["rgb-grey"][np.ptp(drawn["rgb-grey"], axis=1) == 0.0]
    # the table's colour rejects greys of value about 0.48-0.71: 0.23 of the 0.9 range, so the kept share is
    # GREY_SHARE * 0.74 / (1 - GREY_SHARE * 0.26) of the draws, about 0.20
    share = len(grey) / len(drawn["rgb-grey"])
    assert 0.17 < share < GREY_SHARE, share
    assert np.ptp(drawn["rgb"], axis=1).min() > 0.0  # no exact greys in the plain cube
    white = {c: float((colours.min(axis=1) > 0.85).mean()) for c, colours in drawn.items()}
    # rgb: (0.1/0.9)^3 = 1/730 near-white; rgb-grey: about 0.25 * 0.1/0.9 = 1/36 more
    assert white["rgb"] < 0.005 and white["rgb-grey"] > 0.02, white
    assert (grey[:, 0] < 0.15).mean() > 0.08  # near-black greys too


def test_default_colours_keep_every_set_r_fingerprint():
    from graspnerf_cli.commands.data import build_config

    # The config fingerprint of the general model's set R (gen-scenes --set R --episodes 60 --split train --seed 2),
    # made before --colors existed: the default must not change it, hsv must. (A deliberate SIM_VERSION or
    # shard-schema bump changes every fingerprint; only then does this value change.)
    args = ("R", 60, "train", 2, "grasp-R-train", 50, "128x160", "tiny")
    assert build_config(*args).fingerprint() == "6b325613a3095b74b2ed5aa4634e666ac977055f4dee2d2602d1c3ec29dd4a41"
    assert "colors" not in RandomObjects().model_dump()
    hsv = build_config(*args, colors="hsv")
    assert hsv.sim.random_objects.colors == "hsv" and hsv.fingerprint() != build_config(*args).fingerprint()
    grey = build_config(*args, colors="rgb-grey")
    assert grey.fingerprint() not in {hsv.fingerprint(), build_config(*args).fingerprint()}


def test_hsv_colours_are_recorded_reproducible_and_only_for_set_r(tmp_path):
    from graspnerf_cli.data import open_dataset

    refs = []
    for store, colors in (("a", "hsv"), ("b", "hsv"), ("c", "rgb")):
        r = runner.invoke(
            app, ["gen-scenes", "--set", "R", "--episodes", "1", "--out", str(tmp_path / store), "--colors", colors,
                  "--name", "r", "--json", *SMALL],
        )  # fmt: skip
        assert r.exit_code == 0, r.output
        refs.append(json.loads(r.stdout))
    assert refs[0]["fingerprint"] == refs[1]["fingerprint"] != refs[2]["fingerprint"]
    with open_dataset("r", store=tmp_path / "a") as hsv, open_dataset("r", store=tmp_path / "c") as rgb:
        assert hsv.manifest.config.sim.random_objects.colors == "hsv"
        assert rgb.manifest.config.sim.random_objects == RandomObjects()  # --colors rgb is the default
        assert not np.allclose(hsv[0].obj_color, rgb[0].obj_color)
    r = runner.invoke(app, ["gen-scenes", "--set", "B", "--episodes", "1", "--out", str(tmp_path), "--colors", "hsv"])
    assert r.exit_code == 2 and "only apply to --set R" in r.output
    r = runner.invoke(app, ["gen-scenes", "--set", "R", "--episodes", "1", "--out", str(tmp_path), "--colors", "lab"])
    assert r.exit_code == 2
