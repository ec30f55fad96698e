"""Episodes: scene fields and dtypes, removal order, grasps, valid masks, determinism."""

from __future__ import annotations

import json

import numpy as np
import pydantic
import pytest

from graspnerf_cli.sim import CATALOG, MAX_FACES, MAX_OBJECTS, SimConfig, Simulator

H, W = 128, 160
CONTRACT = {  # the Scene table of docs/CONTRACTS.md
    "rgb": (np.uint8, (3, H, W, 3)),
    "depth": (np.float32, (3, H, W)),
    "segmentation": (np.int32, (3, H, W)),
    "valid_mask": (np.bool_, (3, H, W)),
    "intrinsics": (np.float64, (3, 3, 3)),
    "extrinsics": (np.float64, (3, 4, 4)),
    "obj_count": (np.integer, ()),
    "obj_shape": (np.int32, (MAX_OBJECTS,)),
    "obj_color": (np.float32, (MAX_OBJECTS, 3)),
    "obj_height": (np.float32, (MAX_OBJECTS,)),
    "obj_position": (np.float32, (MAX_OBJECTS, 3)),
    "obj_yaw": (np.float32, (MAX_OBJECTS,)),
    "top_faces": (np.float32, (MAX_OBJECTS, MAX_FACES, 4, 3)),
    "top_face_count": (np.int32, (MAX_OBJECTS,)),
    "grasp_x": (np.float32, (3,)),
    "grasp_d": (np.float32, (3,)),
    "grasp_object": (np.integer, ()),
    "episode": (np.integer, ()),
    "step": (np.integer, ()),
}


@pytest.fixture(scope="module")
def multi_b():
    with Simulator(SimConfig.for_set("B")) as sim:
        yield sim, sim.generate_episode(seed=7, episode=2)


def point_in_quads(pt: np.ndarray, quads: np.ndarray, tol: float = 0.0) -> bool:
    """Is the x-y point inside (or within ``tol`` of) one of the CCW convex quads (F, 4, 3)?"""
    for q in quads:
        e = np.roll(q[:, :2], -1, 0) - q[:, :2]
        rel = pt[:2] - q[:, :2]
        cross = (e[:, 0] * rel[:, 1] - e[:, 1] * rel[:, 0]) / np.linalg.norm(e, axis=1)
        if np.all(cross >= -tol):
            return True
    return False


def test_scene_fields_follow_the_contract(multi_b):
    _, scenes = multi_b
    for scene in scenes:
        assert set(scene) == set(CONTRACT)
        for key, (dtype, shape) in CONTRACT.items():
            assert np.issubdtype(scene[key].dtype, dtype) and scene[key].shape == shape, key
        n = int(scene["obj_count"])
        assert np.all(scene["obj_shape"][n:] == -1) and np.all(scene["obj_shape"][:n] >= 0)
        for key in ("obj_color", "obj_height", "obj_position", "obj_yaw", "top_faces", "top_face_count"):
            assert not np.any(scene[key][n:]), key
        for k in range(n):
            obj = CATALOG[scene["obj_shape"][k]]
            assert scene["obj_height"][k] == np.float32(obj.height)
            assert np.allclose(scene["obj_color"][k], obj.color) and scene["obj_position"][k, 2] == 0
            assert scene["top_face_count"][k] == len(obj.rects)
        assert np.array_equal(scene["grasp_d"], [0, 0, -1])


def test_multi_episode_removes_one_object_per_scene(multi_b):
    _, scenes = multi_b
    assert [int(s["obj_count"]) for s in scenes] == [5, 4, 3, 2, 1]
    assert [int(s["step"]) for s in scenes] == [0, 1, 2, 3, 4]
    assert all(int(s["episode"]) == 2 for s in scenes)
    for now, nxt in zip(scenes, scenes[1:], strict=False):
        g = int(now["grasp_object"])
        n = int(now["obj_count"])
        here = [tuple(now["obj_position"][k]) for k in range(n)]
        after = [tuple(nxt["obj_position"][k]) for k in range(n - 1)]
        assert after == here[:g] + here[g + 1 :]  # the grasped object is gone, the rest keep their order
        # ... and so are its pixels.
        assert set(np.unique(nxt["segmentation"])) == set(range(-1, n - 1))


def test_grasp_lies_on_the_top_face_of_the_object_removed_next(multi_b):
    _, scenes = multi_b
    for scene in scenes:
        g = int(scene["grasp_object"])
        quads = scene["top_faces"][g, : scene["top_face_count"][g]]
        x = scene["grasp_x"]
        assert x[2] == pytest.approx(scene["obj_height"][g])
        assert point_in_quads(x, quads, tol=1e-6)
        others = [k for k in range(int(scene["obj_count"])) if k != g]
        assert not any(point_in_quads(x, scene["top_faces"][k, : scene["top_face_count"][k]]) for k in others)


def test_valid_mask_back_projects_onto_top_faces(multi_b):
    _, scenes = multi_b
    for scene in scenes[:3]:
        for i in range(3):
            K, E = scene["intrinsics"][i], scene["extrinsics"][i]
            v, u = np.nonzero(scene["valid_mask"][i])
            assert len(u) > 100
            cam = np.linalg.inv(K) @ np.stack([u, v, np.ones_like(u)]) * scene["depth"][i, v, u]
            world = (E[:3, :3].T @ (cam - E[:3, 3:4])).T
            slots = scene["segmentation"][i, v, u]
            assert np.all(slots >= 0)
            heights = scene["obj_height"][slots]
            assert np.abs(world[:, 2] - heights).max() < 2e-3
            for pt, k in zip(world, slots, strict=True):
                assert point_in_quads(pt, scene["top_faces"][k, : scene["top_face_count"][k]], tol=1e-3)
            # Object pixels left out of the mask are side faces: clearly below the top.
            ov, ou = np.nonzero((scene["segmentation"][i] >= 0) & ~scene["valid_mask"][i])
            cam = np.linalg.inv(K) @ np.stack([ou, ov, np.ones_like(ou)]) * scene["depth"][i, ov, ou]
            side_z = (E[:3, :3].T @ (cam - E[:3, 3:4]))[2]
            frac_near_top = np.mean(side_z > scene["obj_height"][scene["segmentation"][i, ov, ou]] - 1e-3)
            assert frac_near_top < 0.1


def test_same_seed_same_arrays_and_episodes_differ(multi_b):
    sim, scenes = multi_b
    with Simulator(SimConfig.for_set("B")) as fresh:
        other = fresh.generate_episode(seed=7, episode=1)  # a different episode first: no state leaks
        again = fresh.generate_episode(seed=7, episode=2)
    for a, b in zip(scenes, again, strict=True):
        for key in a:
            assert a[key].tobytes() == b[key].tobytes(), key
    assert not np.array_equal(other[0]["obj_position"], scenes[0]["obj_position"])
    assert not np.array_equal(other[0]["rgb"], scenes[0]["rgb"])
    assert not np.array_equal(sim.generate_episode(seed=8, episode=2)[0]["rgb"], scenes[0]["rgb"])


def test_single_task_has_one_scene_inside_the_workspace():
    cfg = SimConfig.for_set("single")
    assert cfg.task == "single"
    lo, hi = np.asarray(cfg.workspace.low), np.asarray(cfg.workspace.high)
    with Simulator(cfg) as sim:
        for episode in range(3):
            (scene,) = sim.generate_episode(seed=0, episode=episode)
            assert int(scene["obj_count"]) == 1 and int(scene["step"]) == 0 and int(scene["grasp_object"]) == 0
            assert scene["obj_shape"][0] == 0
            xy = scene["top_faces"][0, : scene["top_face_count"][0], :, :2].reshape(-1, 2)
            assert np.all(xy >= lo[:2] - 1e-6) and np.all(xy <= hi[:2] + 1e-6)
            assert scene["obj_height"][0] < hi[2]


def test_bare_render_time_is_measured():
    with Simulator(SimConfig.for_set("A")) as sim:
        assert 0 < sim.render_bare(seed=0, episode=0) < 10


def test_config_is_json_serialisable_and_validated():
    cfg = SimConfig.for_set("C", image_size=(64, 96))
    again = SimConfig.model_validate_json(cfg.model_dump_json())
    assert again == cfg and json.loads(cfg.model_dump_json())["cameras"][0]["name"] == "front"
    with pytest.raises(pydantic.ValidationError, match="multiples of 16"):
        SimConfig(image_size=(100, 160))
    with pytest.raises(pydantic.ValidationError, match="unknown object set"):
        SimConfig(object_set="D")
    with pytest.raises(pydantic.ValidationError, match="low"):
        SimConfig(workspace={"low": (0.7, -0.2, 0), "high": (0.3, 0.2, 0.1)})
    with pytest.raises(pydantic.ValidationError):
        SimConfig(renderer="opengl")
    with pytest.raises(ValueError, match="non-negative"):
        with Simulator(cfg) as sim:
            sim.generate_episode(seed=-1, episode=0)
