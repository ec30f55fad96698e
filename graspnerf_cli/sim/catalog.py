"""The paper's 13 prismatic objects and its 4 object sets.

Every footprint is a union of DISJOINT axis-aligned rectangles in the object frame; the object frame's
origin is the centre of the footprint's bounding box, at the table (z = 0). Heights and colours are the
paper's (section Experiments); footprints (4-8 cm) are ours.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_OBJECTS = 5
MAX_FACES = 4

# Rectangles are (x0, y0, x1, y1) in centimetres here for readability; converted to metres below.
_CM = 0.01


@dataclass(frozen=True)
class CatalogObject:
    """One prismatic object: top face = union of ``rects`` at z = ``height``."""

    name: str
    shape: str
    color_name: str
    color: tuple[float, float, float]
    height: float
    rects: tuple[tuple[float, float, float, float], ...]  # (x0, y0, x1, y1) metres, object frame

    @property
    def area(self) -> float:
        """Analytic top-face area, m^2 (rectangles are disjoint, so the sum is exact)."""
        return float(sum((x1 - x0) * (y1 - y0) for x0, y0, x1, y1 in self.rects))

    @property
    def rect_array(self) -> np.ndarray:
        """(F, 4) float64: x0, y0, x1, y1 per rectangle."""
        return np.asarray(self.rects, dtype=np.float64)

    @property
    def extent(self) -> tuple[float, float]:
        """Footprint bounding-box size (dx, dy), metres."""
        r = self.rect_array
        return float(r[:, 2].max() - r[:, 0].min()), float(r[:, 3].max() - r[:, 1].min())

    @property
    def radius(self) -> float:
        """Distance from the origin to the farthest footprint corner, metres."""
        r = self.rect_array
        return float(np.hypot(np.abs(r[:, [0, 2]]).max(1), np.abs(r[:, [1, 3]]).max(1)).max())


_COLORS = {
    "red": (0.85, 0.10, 0.10),
    "green": (0.15, 0.65, 0.20),
    "yellow": (0.95, 0.85, 0.10),
    "dark-blue": (0.05, 0.10, 0.45),
    "orange": (0.95, 0.50, 0.05),
    "turquoise": (0.20, 0.80, 0.75),
    "white": (0.95, 0.95, 0.95),
    "blue": (0.15, 0.35, 0.90),
    "purple": (0.55, 0.15, 0.65),
}


def _obj(name: str, shape: str, color: str, height: float, rects_cm) -> CatalogObject:
    rects = tuple(tuple(round(v * _CM, 6) for v in r) for r in rects_cm)
    return CatalogObject(name, shape, color, _COLORS[color], height, rects)


CATALOG: tuple[CatalogObject, ...] = (
    # 0: 6x6 cm cross, 2 cm arms: left arm | full-height centre bar | right arm.
    _obj("red cross", "cross", "red", 0.05, [(-3, -1, -1, 1), (-1, -3, 1, 3), (1, -1, 3, 1)]),
    _obj("green square", "square", "green", 0.07, [(-2.5, -2.5, 2.5, 2.5)]),
    _obj("yellow rectangle", "rectangle", "yellow", 0.015, [(-3.5, -2, 3.5, 2)]),
    # 3: 6x6 cm L, 2 cm wide: upright bar + foot.
    _obj("dark-blue L", "L", "dark-blue", 0.03, [(-3, -3, -1, 3), (-1, -3, 3, -1)]),
    # 4: 6x6 cm T, 2 cm wide: bar on top + stem.
    _obj("orange T 0.09", "T", "orange", 0.09, [(-3, 1, 3, 3), (-1, -3, 1, 1)]),
    _obj("turquoise square", "square", "turquoise", 0.08, [(-3, -3, 3, 3)]),
    _obj("green long rectangle", "long rectangle", "green", 0.02, [(-4, -1.5, 4, 1.5)]),
    # 7: 7x6 cm U, opening 3 x 4 cm towards +y.
    _obj("white U", "U", "white", 0.06, [(-3.5, -3, -1.5, 3), (-1.5, -3, 1.5, -1), (1.5, -3, 3.5, 3)]),
    # 8: 6x6 cm double-L (two Ls sharing the middle block, a Z-like staircase), 2 cm wide.
    _obj("dark-blue double-L", "double-L", "dark-blue", 0.03, [(-3, 1, 1, 3), (-1, -1, 1, 1), (-1, -3, 3, -1)]),
    _obj("blue rectangle", "rectangle", "blue", 0.04, [(-3, -2, 3, 2)]),
    # 10: 7x5 cm L, 2.5 cm wide.
    _obj("yellow L", "L", "yellow", 0.02, [(-3.5, -2.5, -1, 2.5), (-1, -2.5, 3.5, 0)]),
    # 11: 7x6 cm T, 2.5 cm wide.
    _obj("orange T 0.07", "T", "orange", 0.07, [(-3.5, 0.5, 3.5, 3), (-1.25, -3, 1.25, 0.5)]),
    # 12: 7x7 cm ring, 2 cm walls, 3x3 cm hole.
    _obj(
        "purple block-ring",
        "block-ring",
        "purple",
        0.05,
        [(-3.5, -3.5, 3.5, -1.5), (-3.5, 1.5, 3.5, 3.5), (-3.5, -1.5, -1.5, 1.5), (1.5, -1.5, 3.5, 1.5)],
    ),
)

OBJECT_SETS: dict[str, tuple[int, ...]] = {
    "single": (0,),
    "A": (0, 1, 2, 3, 4),
    "B": (0, 5, 6, 7, 8),
    "C": (9, 10, 11, 12),
}


def object_set(name: str) -> tuple[int, ...]:
    """Catalogue indices of a set; KeyError-free: unknown names raise a UsageError."""
    if name not in OBJECT_SETS:
        from ..common.errors import UsageError

        raise UsageError(f"unknown object set {name!r}", hint=f"use one of {', '.join(OBJECT_SETS)}")
    return OBJECT_SETS[name]


def catalog_table() -> list[dict]:
    """One JSON-friendly row per catalogue object (for docs, manifests and `datasets` tables)."""
    rows = []
    for idx, obj in enumerate(CATALOG):
        rows.append(
            {
                "index": idx,
                "name": obj.name,
                "shape": obj.shape,
                "sets": [s for s, members in OBJECT_SETS.items() if idx in members],
                "height_m": obj.height,
                "color_name": obj.color_name,
                "color_rgb": list(obj.color),
                "rects_m": [list(r) for r in obj.rects],
                "area_m2": round(obj.area, 8),
                "extent_m": list(obj.extent),
            }
        )
    return rows


def _check_catalog() -> None:
    # Disjointness and face count are load-bearing (areas, masks, grasp sampling): check at import.
    for obj in CATALOG:
        assert 1 <= len(obj.rects) <= MAX_FACES, obj.name
        r = obj.rect_array
        assert np.all(r[:, 2] > r[:, 0]) and np.all(r[:, 3] > r[:, 1]), obj.name
        for i in range(len(r)):
            for j in range(i + 1, len(r)):
                ox = min(r[i, 2], r[j, 2]) - max(r[i, 0], r[j, 0])
                oy = min(r[i, 3], r[j, 3]) - max(r[i, 1], r[j, 1])
                assert ox <= 1e-12 or oy <= 1e-12, f"{obj.name}: rectangles {i} and {j} overlap"


_check_catalog()
