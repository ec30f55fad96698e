"""Task sampling (pure numpy, no pybullet): object poses, removal order and demonstrated grasps.

Every episode draws from its own ``Generator(PCG64(SeedSequence([seed, episode])))``, so an episode is
reproducible on its own, whatever worker generates it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .catalog import CATALOG, MAX_OBJECTS, CatalogObject, object_set
from .config import RANDOM_SET, SimConfig

_MAX_TRIES_PER_OBJECT = 200
_MAX_LAYOUT_RESTARTS = 100


class PlacementError(ValueError):
    """The objects of an episode cannot be placed in the workspace (bad size range or workspace)."""


@dataclass(frozen=True)
class Placement:
    """One object on the table: catalogue index (or, for set R, the family code and the random object
    itself in ``custom``), base-centre position (z = 0) and yaw."""

    shape: int
    x: float
    y: float
    yaw: float
    custom: CatalogObject | None = None

    @property
    def obj(self) -> CatalogObject:
        """The object's geometry and colour: ``custom`` for set R, else the catalogue entry."""
        return self.custom if self.custom is not None else CATALOG[self.shape]

    def face_corners(self) -> np.ndarray:
        """(F, 4, 3) world-frame top-face quads, corners CCW seen from above, z = height."""
        obj = self.obj
        r = obj.rect_array
        local = np.stack(
            [r[:, [0, 1]], r[:, [2, 1]], r[:, [2, 3]], r[:, [0, 3]]], axis=1
        )  # (F, 4, 2) CCW because x0 < x1 and y0 < y1
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        rot = np.array([[c, -s], [s, c]])
        xy = local @ rot.T + np.array([self.x, self.y])
        z = np.full(xy.shape[:-1] + (1,), obj.height)
        return np.concatenate([xy, z], axis=-1)

    def to_local(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) world x-y -> object-frame x-y."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        d = xy - np.array([self.x, self.y])
        return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


@dataclass(frozen=True)
class SceneLayout:
    """One scene: the objects present (slot order) and the demonstrated grasp."""

    placements: tuple[Placement, ...]
    present: tuple[int, ...]  # index of each slot's object in the episode's initial placement list
    grasp_x: np.ndarray  # (3,) world
    grasp_object: int  # slot index of the object removed next
    step: int


def episode_rng(seed: int, episode: int) -> np.random.Generator:
    if seed < 0 or episode < 0:
        raise ValueError(f"seed ({seed}) and episode ({episode}) must be non-negative")
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed), int(episode)])))


def sample_top_face_point(p: Placement, rng: np.random.Generator) -> np.ndarray:
    """(3,) world point uniform over the top-face area of ``p``."""
    obj = p.obj
    r = obj.rect_array
    areas = (r[:, 2] - r[:, 0]) * (r[:, 3] - r[:, 1])
    i = rng.choice(len(r), p=areas / areas.sum())
    local = np.array([rng.uniform(r[i, 0], r[i, 2]), rng.uniform(r[i, 1], r[i, 3])])
    c, s = np.cos(p.yaw), np.sin(p.yaw)
    xy = np.array([p.x, p.y]) + np.array([[c, -s], [s, c]]) @ local
    return np.array([xy[0], xy[1], obj.height])


def _sample_pose(
    shape: int, cfg: SimConfig, rng: np.random.Generator, custom: CatalogObject | None = None
) -> Placement:
    """Uniform yaw, then a position uniform among those keeping the footprint inside the workspace."""
    yaw = rng.uniform(-np.pi, np.pi)
    corners = Placement(shape, 0.0, 0.0, yaw, custom).face_corners()[..., :2].reshape(-1, 2)
    lo, hi = np.asarray(cfg.workspace.low[:2]), np.asarray(cfg.workspace.high[:2])
    xlo, xhi = lo - corners.min(0), hi - corners.max(0)
    if np.any(xlo > xhi):
        name = custom.name if custom is not None else CATALOG[shape].name
        raise PlacementError(f"{name} does not fit in the workspace {cfg.workspace}")
    pos = rng.uniform(xlo, xhi)
    return Placement(shape, float(pos[0]), float(pos[1]), float(yaw), custom)


def _separated(a: np.ndarray, b: np.ndarray, margin: float) -> bool:
    """Separating-axis test for two convex quads (4, 2): True if some edge normal shows a gap >= margin."""
    for quad in (a, b):
        edges = np.roll(quad, -1, axis=0) - quad
        normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        pa, pb = a @ normals.T, b @ normals.T  # (4, 4): corner x axis
        gap = np.maximum(pb.min(0) - pa.max(0), pa.min(0) - pb.max(0))
        if np.any(gap >= margin):
            return True
    return False


def footprints_clear(p: Placement, q: Placement, margin: float) -> bool:
    """True if every rectangle of p is at least ``margin`` away (along some axis) from every one of q."""
    fp, fq = p.face_corners()[..., :2], q.face_corners()[..., :2]
    if np.hypot(p.x - q.x, p.y - q.y) >= p.obj.radius + q.obj.radius + margin:
        return True
    return all(_separated(a, b, margin) for a in fp for b in fq)


def _sample_layout(
    shapes: list[int], cfg: SimConfig, rng: np.random.Generator, customs: list[CatalogObject | None] | None = None
) -> list[Placement]:
    customs = customs or [None] * len(shapes)
    for _ in range(_MAX_LAYOUT_RESTARTS):
        placed: list[Placement] = []
        for shape, custom in zip(shapes, customs, strict=True):
            for _ in range(_MAX_TRIES_PER_OBJECT):
                cand = _sample_pose(shape, cfg, rng, custom)
                if all(footprints_clear(cand, q, cfg.placement_margin) for q in placed):
                    placed.append(cand)
                    break
            else:
                break  # this object found no room: start the layout again
        if len(placed) == len(shapes):
            return placed
    raise PlacementError(
        f"could not place {len(shapes)} objects without overlap in {cfg.workspace} "
        f"after {_MAX_LAYOUT_RESTARTS} restarts of {_MAX_TRIES_PER_OBJECT} tries per object"
    )


def sample_episode(cfg: SimConfig, seed: int, episode: int) -> list[SceneLayout]:
    """The scenes of one episode: 1 for the single task, 5 (5..1 objects) for the multi task."""
    rng = episode_rng(seed, episode)
    n = 1 if cfg.task == "single" else MAX_OBJECTS
    if cfg.object_set == RANDOM_SET:
        from .random_objects import random_object

        spec = cfg.random_objects
        assert spec is not None  # SimConfig fills it in for set R
        drawn = [random_object(rng, spec.extent_m, spec.height_m, spec.colors) for _ in range(n)]
        shapes, customs = [code for code, _ in drawn], [obj for _, obj in drawn]
    else:
        members = object_set(cfg.object_set)
        shapes = [int(members[i]) for i in rng.integers(0, len(members), size=n)]
        customs = None
    placed = _sample_layout(shapes, cfg, rng, customs)
    order = rng.permutation(n)  # removal order, as indices into ``placed``
    scenes = []
    for step in range(n):
        present = sorted(int(i) for i in order[step:])  # remaining objects keep their placement order
        nxt = int(order[step])
        scenes.append(
            SceneLayout(
                placements=tuple(placed[i] for i in present),
                present=tuple(present),
                grasp_x=sample_top_face_point(placed[nxt], rng),
                grasp_object=present.index(nxt),
                step=step,
            )
        )
    return scenes
