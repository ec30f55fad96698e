"""The reader returns the contract's dtypes and shapes, lazily, and survives pickling."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from graspnerf_cli.data import MAX_FACES, MAX_OBJECTS, Scene, open_dataset

CONTRACT = {  # field: (dtype, shape with H, W symbolic)
    "rgb": (np.uint8, (3, "H", "W", 3)),
    "depth": (np.float32, (3, "H", "W")),
    "segmentation": (np.int32, (3, "H", "W")),
    "valid_mask": (np.bool_, (3, "H", "W")),
    "intrinsics": (np.float64, (3, 3, 3)),
    "extrinsics": (np.float64, (3, 4, 4)),
    "obj_shape": (np.int32, (5,)),
    "obj_color": (np.float32, (5, 3)),
    "obj_height": (np.float32, (5,)),
    "obj_position": (np.float32, (5, 3)),
    "obj_yaw": (np.float32, (5,)),
    "top_faces": (np.float32, (5, 4, 4, 3)),
    "top_face_count": (np.int32, (5,)),
    "grasp_x": (np.float32, (3,)),
    "grasp_d": (np.float32, (3,)),
}


def test_scene_fields_have_the_contract_dtypes_and_shapes(multi_dataset):
    h, w = multi_dataset.image_size
    assert (h, w) == (64, 80) and MAX_OBJECTS == 5 and MAX_FACES == 4
    scene = multi_dataset[0]
    assert isinstance(scene, Scene)
    for name, (dtype, shape) in CONTRACT.items():
        value = getattr(scene, name)
        want = tuple(h if s == "H" else w if s == "W" else s for s in shape)
        assert value.dtype == dtype and value.shape == want, name
    for name in ("obj_count", "grasp_object", "episode", "step"):
        assert type(getattr(scene, name)) is int, name
    with pytest.raises(AttributeError):
        scene.step = 3  # frozen


def test_episodes_read_back_in_order_with_5_4_3_2_1_objects(multi_dataset):
    assert len(multi_dataset) == 10
    scenes = list(multi_dataset)  # crosses the 4/4/2 shard boundaries
    assert [s.episode for s in scenes] == [0] * 5 + [1] * 5
    assert [s.step for s in scenes] == [0, 1, 2, 3, 4] * 2
    assert [s.obj_count for s in scenes] == [5, 4, 3, 2, 1] * 2
    for s in scenes:
        present = s.obj_shape >= 0
        assert present.sum() == s.obj_count
        assert present[s.grasp_object]
        np.testing.assert_allclose(s.grasp_d, [0, 0, -1])
        assert abs(s.grasp_x[2] - s.obj_height[s.grasp_object]) < 1e-5  # on the top face
        assert len(s.top_face_polygons()) == int(s.top_face_count[present].sum())
        assert all(q.shape == (4, 3) for q in s.top_face_polygons())
    assert multi_dataset[-1].step == 4
    with pytest.raises(IndexError):
        multi_dataset[10]


def test_dataset_identity_and_workspace(multi_dataset, single_dataset):
    assert multi_dataset.ref == "multi-B-train@v1" and single_dataset.ref == "single-train@v1"
    assert len(single_dataset) == 4 and all(s.obj_count == 1 and s.step == 0 for s in single_dataset)
    assert len(multi_dataset.fingerprint) == 64 and multi_dataset.fingerprint != single_dataset.fingerprint
    ws = multi_dataset.workspace
    assert ws.low.dtype == np.float64 and ws.low.shape == ws.high.shape == (3,) and (ws.low < ws.high).all()
    assert multi_dataset.manifest.config.set == "B"
    assert {c.index for c in multi_dataset.manifest.catalog} >= set(range(13))


def test_pickled_dataset_reads_the_same_scene(multi_dataset):
    clone = pickle.loads(pickle.dumps(multi_dataset))
    try:
        a, b = multi_dataset[7], clone[7]
        assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth, b.depth)
    finally:
        clone.close()


def test_closed_dataset_reopens_lazily(multi_dataset):
    ds = open_dataset(multi_dataset.path)
    ds.close()
    assert ds[3].step == 3  # reopened on demand
    ds.close()
