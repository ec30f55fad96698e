"""Set R: procedurally randomised prismatic objects for training a general model (issue 10, item 4).

Every object is drawn from one of the catalogue's nine shape families with random sizes, a random
height and a random colour. Like the catalogue's, each footprint is a union of DISJOINT axis-aligned
rectangles with the object-frame origin at the centre of the footprint's bounding box, z = 0 at the
table. The bounding box's sides are drawn in ``extent_m`` (default 4-8 cm, the catalogue's range, so
top faces stay about 8x8 px or more in at least two cameras at 128x160); every side of every rectangle
of a footprint is at least ``MIN_PART_SHARE`` x the smallest extent (1 cm at the default range). Heights are uniform in ``height_m`` (default 1-10 cm).

In the shards, an R object's ``obj_shape`` is ``RANDOM_SHAPE_BASE + family index`` (the family, not a
catalogue entry); its colour, height, pose and world-frame top-face quads are stored per scene as for
every object, so the random parameters are all in the dataset (the object-frame rectangles follow from
the quads, the position and the yaw).
"""

from __future__ import annotations

import math
from typing import Literal, get_args

import numpy as np

from .catalog import MAX_OBJECTS, CatalogObject

RANDOM_SHAPE_BASE = 100
"""obj_shape of a set-R object = RANDOM_SHAPE_BASE + index in FAMILIES (catalogue indices stay below it)."""

FAMILIES: tuple[str, ...] = (
    "cross",
    "square",
    "rectangle",
    "long rectangle",
    "L",
    "double-L",
    "T",
    "U",
    "block-ring",
)

MIN_PART_SHARE = 0.25
"""Every side of every rectangle of a random footprint is at least this share of extent_m's minimum."""

MIN_AREA_SHARE = 1.25
"""Top faces smaller than MIN_AREA_SHARE x extent_m[0]^2 are redrawn: 20 cm^2 at the default 4 cm, the
catalogue's smallest top face (cross, L, T, double-L), which keeps >= 8x8 px in two cameras. Capped at
0.4 hi^2, which every family reaches near the top of any size range."""
_MAX_DRAWS = 1000

TABLE_RGB = np.array([0.62, 0.60, 0.57])
MIN_COLOR_DISTANCE = 0.2  # RGB distance from the table's colour: objects must stand out from the table
# Set R's colour distributions (see random_color): the config field's type and random_color's error list.
ColorMode = Literal["rgb", "hsv", "rgb-grey"]
COLOR_MODES: tuple[str, ...] = get_args(ColorMode)
GREY_SHARE = 0.25  # --colors rgb-grey: the share of achromatic draws (before the table's colour is rejected)

# Packing bound of the feasibility check: random sequential placement of discs jams at about 0.547 of
# the plane; each object needs a disc of its half-diagonal plus half the placement margin.
_JAMMING_DENSITY = 0.547


def family_name(code: int) -> str:
    """'random <family>' for an obj_shape code of set R."""
    return f"random {FAMILIES[code - RANDOM_SHAPE_BASE]}"


def _parts(family: str, dx: float, dy: float, t: float) -> list[tuple[float, float, float, float]]:
    """Disjoint rectangles of a family with bounding box dx x dy (centred) and part width t."""
    a, b = dx / 2, dy / 2
    if family in ("square", "rectangle", "long rectangle"):
        return [(-a, -b, a, b)]
    if family == "cross":  # left arm | full-height centre bar | right arm
        return [(-a, -t / 2, -t / 2, t / 2), (-t / 2, -b, t / 2, b), (t / 2, -t / 2, a, t / 2)]
    if family == "L":  # upright bar + foot
        return [(-a, -b, -a + t, b), (-a + t, -b, a, -b + t)]
    if family == "double-L":  # top bar, middle block, bottom bar: a Z-like staircase
        return [(-a, b - t, t / 2, b), (-t / 2, -b + t, t / 2, b - t), (-t / 2, -b, a, -b + t)]
    if family == "T":  # bar on top + stem
        return [(-a, b - t, a, b), (-t / 2, -b, t / 2, b - t)]
    if family == "U":  # two uprights + bottom bar, opening towards +y
        return [(-a, -b, -a + t, b), (-a + t, -b, a - t, -b + t), (a - t, -b, a, b)]
    if family == "block-ring":  # bottom, top, left, right walls around a hole
        return [(-a, -b, a, -b + t), (-a, b - t, a, b), (-a, -b + t, -a + t, b - t), (a - t, -b + t, a, b - t)]
    raise ValueError(f"unknown shape family {family!r}")


# Part width as a share of the smaller side: three parts across (cross, U, ring, double-L) need < 1/2.
_WIDTH_SHARE = {
    "cross": (0.3, 0.4),  # arms (dx - t) / 2 >= 0.3 dx
    "L": (0.3, 0.45),
    "T": (0.3, 0.45),
    "double-L": (0.25, 0.34),
    "U": (0.25, 0.35),
    "block-ring": (0.25, 0.35),
}


def random_object(
    rng: np.random.Generator,
    extent_m: tuple[float, float] = (0.04, 0.08),
    height_m: tuple[float, float] = (0.01, 0.10),
    colors: str = "rgb",
) -> tuple[int, CatalogObject]:
    """(obj_shape code, object) drawn from ``rng``: family, bounding box, part width, height, colour
    (``colors``: see ``random_color``). The family is uniform; sizes whose top-face area is below
    ``min_area(extent_m)`` are drawn again."""
    need = min_area(extent_m)
    f = int(rng.integers(len(FAMILIES)))
    for _ in range(_MAX_DRAWS):
        code, obj = _draw_object(rng, f, extent_m, height_m, colors)
        if obj.area >= need:
            return code, obj
    raise ValueError(
        f"no {FAMILIES[f]} footprint of at least {need * 1e4:.1f} cm^2 in {_MAX_DRAWS} draws for sizes {extent_m} m"
    )


def min_area(extent_m: tuple[float, float]) -> float:
    """The smallest top-face area (m^2) a random object of this size range may have."""
    lo, hi = extent_m
    return min(MIN_AREA_SHARE * lo * lo, 0.4 * hi * hi)


def random_color(rng: np.random.Generator, colors: str = "rgb") -> np.ndarray:
    """(3,) RGB in [0, 1], at least MIN_COLOR_DISTANCE from the table's colour (redrawn until it is).

    rgb: uniform in [0.05, 0.95]^3, where only 1 in 8 colours has every channel below 0.5. hsv: hue and
    saturation uniform, value uniform in [0.2, 0.95], so dark saturated colours (the catalogue's dark
    blue, whose top faces the rgb-trained general models put 5-10 mm too high) are as common as bright ones.
    rgb-grey: rgb, but one colour in GREY_SHARE is an achromatic grey of value uniform in [0.05, 0.95], so
    near-white objects (the catalogue's white U, 1 in about 730 rgb draws) and near-black ones occur."""
    while True:
        if colors == "rgb":
            color = rng.uniform(0.05, 0.95, size=3)
        elif colors == "rgb-grey":
            grey = rng.random() < GREY_SHARE
            color = np.full(3, rng.uniform(0.05, 0.95)) if grey else rng.uniform(0.05, 0.95, size=3)
        elif colors == "hsv":
            h, s, v = rng.random(), rng.random(), rng.uniform(0.2, 0.95)
            color = _hsv_to_rgb(h, s, v)
        else:
            modes = f"{', '.join(COLOR_MODES[:-1])} or {COLOR_MODES[-1]}"
            raise ValueError(f"unknown colour distribution {colors!r}; use {modes}")
        if np.linalg.norm(color - TABLE_RGB) >= MIN_COLOR_DISTANCE:
            return color


def _hsv_to_rgb(h: float, s: float, v: float) -> np.ndarray:
    """The hexcone model (as colorsys.hsv_to_rgb), h in [0, 1)."""
    k = (np.array([5.0, 3.0, 1.0]) + 6.0 * h) % 6.0
    return v - v * s * np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)


def _draw_object(
    rng: np.random.Generator,
    f: int,
    extent_m: tuple[float, float],
    height_m: tuple[float, float],
    colors: str = "rgb",
) -> tuple[int, CatalogObject]:
    lo, hi = extent_m
    family = FAMILIES[f]
    dx = float(rng.uniform(lo, hi))
    if family == "square":
        dy = dx
    elif family == "rectangle":
        dy = dx * float(rng.uniform(0.5, 0.8))
    elif family == "long rectangle":
        dy = dx * float(rng.uniform(0.3, 0.45))
    else:
        dy = float(rng.uniform(lo, hi))
    t = 0.0
    if family in _WIDTH_SHARE:
        s0, s1 = _WIDTH_SHARE[family]
        t = min(dx, dy) * float(rng.uniform(s0, s1))
    height = float(rng.uniform(*height_m))
    color = random_color(rng, colors)
    rects = tuple(tuple(round(v, 6) for v in r) for r in _parts(family, dx, dy, t))
    obj = CatalogObject(
        name=f"random {family}",
        shape=family,
        color_name="random",
        color=tuple(round(float(c), 6) for c in color),  # type: ignore[arg-type]
        height=round(height, 6),
        rects=rects,  # type: ignore[arg-type]
    )
    check_footprint(obj)
    return RANDOM_SHAPE_BASE + f, obj


def check_footprint(obj: CatalogObject) -> None:
    """The catalogue's invariants: 1-4 non-empty, pairwise disjoint rectangles, bbox centred at the origin."""
    from .catalog import MAX_FACES

    r = obj.rect_array
    if not 1 <= len(r) <= MAX_FACES:
        raise ValueError(f"{obj.name}: {len(r)} rectangles")
    if not (np.all(r[:, 2] > r[:, 0]) and np.all(r[:, 3] > r[:, 1])):
        raise ValueError(f"{obj.name}: an empty rectangle in {obj.rects}")
    for i in range(len(r)):
        for j in range(i + 1, len(r)):
            ox = min(r[i, 2], r[j, 2]) - max(r[i, 0], r[j, 0])
            oy = min(r[i, 3], r[j, 3]) - max(r[i, 1], r[j, 1])
            if ox > 1e-9 and oy > 1e-9:
                raise ValueError(f"{obj.name}: rectangles {i} and {j} overlap")
    cx = (r[:, 0].min() + r[:, 2].max()) / 2
    cy = (r[:, 1].min() + r[:, 3].max()) / 2
    if abs(cx) > 1e-6 or abs(cy) > 1e-6:
        raise ValueError(f"{obj.name}: bounding box not centred ({cx}, {cy})")


def placement_problem(
    extent_m: tuple[float, float], workspace_xy: tuple[float, float], margin: float, n_objects: int = MAX_OBJECTS
) -> str | None:
    """Why ``n_objects`` footprints of up to ``extent_m[1]`` a side cannot be placed reliably in a workspace
    of ``workspace_xy`` (m), or None. Checked before any episode is simulated, so bad parameters fail at
    once instead of in a long retry loop."""
    hi = extent_m[1]
    diag = hi * math.sqrt(2.0)
    side = min(workspace_xy)
    if diag > side:
        return f"a footprint of {hi * 100:.1f} cm ({diag * 100:.1f} cm diagonal) does not fit in a {side * 100:.1f} cm workspace"
    r = diag / 2 + margin / 2
    need = n_objects * math.pi * r * r
    have = _JAMMING_DENSITY * workspace_xy[0] * workspace_xy[1]
    if need > have:
        return (
            f"{n_objects} footprints of up to {hi * 100:.1f} cm need about {need * 1e4:.0f} cm^2 but a "
            f"{workspace_xy[0] * 100:.0f}x{workspace_xy[1] * 100:.0f} cm workspace offers {have * 1e4:.0f} cm^2 "
            "for random placement"
        )
    return None
