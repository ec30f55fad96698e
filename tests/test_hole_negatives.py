"""Negatives over holes and notches (`hole_negatives`): where they land, and that they change nothing at 0."""

from __future__ import annotations

import numpy as np
import pytest

from graspnerf_cli.common.faces import inside
from graspnerf_cli.training.candidates import over_holes, sample_candidates

LOW = np.array([0.3, -0.2, 0.0])
HIGH = np.array([0.7, 0.2, 0.12])
TOP = 0.05


def _quad(x0, y0, x1, y1, z=TOP):
    return np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], dtype=np.float64)


# A 7 x 7 cm ring with 2 cm walls around a 3 x 3 cm hole, centred on (0.5, 0.0), as four disjoint quads.
RING = np.stack(
    [
        _quad(0.465, -0.035, 0.535, -0.015),
        _quad(0.465, 0.015, 0.535, 0.035),
        _quad(0.465, -0.015, 0.485, 0.015),
        _quad(0.515, -0.015, 0.535, 0.015),
    ]
)
BLOCK = _quad(0.30, 0.10, 0.36, 0.16, z=0.03)[None]


def test_over_a_ring_every_negative_is_in_its_hole_and_in_the_air_range():
    pts, ok = over_holes(RING, np.concatenate([RING, BLOCK]), 500, LOW, HIGH, np.random.default_rng(0), above=0.04)
    assert ok.all()
    assert not inside(pts, RING).any()
    # The ring's bounding box less the ring is exactly its hole.
    assert np.all(np.abs(pts[:, 0] - 0.5) <= 0.015) and np.all(np.abs(pts[:, 1]) <= 0.015)
    assert pts[:, 2].min() >= LOW[2] and pts[:, 2].max() <= TOP + 0.04
    # Uniform in height: about a third of them above the ring's top (4 of the 9 cm range).
    assert 0.35 < np.mean(pts[:, 2] > TOP) < 0.55


def test_a_face_that_fills_its_box_has_no_hole_and_keeps_its_uniform_negatives():
    block = _quad(0.45, -0.03, 0.55, 0.03)[None]
    _, ok = over_holes(block, block, 50, LOW, HIGH, np.random.default_rng(1))
    assert not ok.any()
    args = (block, LOW, HIGH, 256)
    plain = sample_candidates(*args, np.random.default_rng(2))
    holes = sample_candidates(*args, np.random.default_rng(2), hole_negatives=64)
    assert np.array_equal(plain, holes)


def test_zero_hole_negatives_draws_what_was_drawn_before():
    kw = dict(near_negatives=64, other_faces=BLOCK, near_other=0.5, beside_negatives=32, positive_margin=0.0075)
    before = sample_candidates(RING, LOW, HIGH, 512, np.random.default_rng(3), **kw)
    zero = sample_candidates(RING, LOW, HIGH, 512, np.random.default_rng(3), hole_negatives=0, **kw)
    assert np.array_equal(before, zero)
    on = sample_candidates(RING, LOW, HIGH, 512, np.random.default_rng(3), hole_negatives=100, **kw)
    # The hole negatives take the 100 slots before the beside ones; everything else is the same draw.
    end = 1 + (512 - 1) - 64 - 32  # the first beside negative's index in the whole array (the positive first)
    assert np.array_equal(on[: end - 100], before[: end - 100]) and np.array_equal(on[end:], before[end:])
    hole = on[end - 100 : end]
    assert np.all(np.abs(hole[:, 0] - 0.5) <= 0.015) and np.all(np.abs(hole[:, 1]) <= 0.015)


def test_hole_negatives_config_is_fingerprint_neutral_and_validated():
    from graspnerf_cli.common.errors import UsageError
    from graspnerf_cli.presets import resolve

    plain = resolve("transfer", "cpu")
    assert not {"hole_negatives", "hole_above"} & set(plain.fingerprint_dump())
    on = resolve("transfer", "cpu", overrides=["hole_negatives=128"])
    assert on.fingerprint_dump()["hole_negatives"] == 128
    with pytest.raises(UsageError, match="hole_negatives"):
        resolve("transfer", "cpu", overrides=["candidates=256", "near_negatives=128", "hole_negatives=128"])
    with pytest.raises(UsageError, match="hole_above"):
        resolve("transfer", "cpu", overrides=["hole_above=0"])
