"""Simulator: turns sampled episodes into rendered scenes with the fields of the ``Scene`` contract."""

from __future__ import annotations

import time

import numpy as np

from .cameras import Camera, build_camera
from .catalog import MAX_FACES, MAX_OBJECTS
from .config import SimConfig
from .tasks import Placement, SceneLayout, sample_episode
from .world import World

# A valid-mask pixel's rendered depth must agree with the top-face plane hit along its ray (metres).
MASK_DEPTH_TOLERANCE = 1.5e-3
GRASP_D = np.array([0.0, 0.0, -1.0], dtype=np.float32)


class Simulator:
    """One pybullet client for a given config. Use as a context manager; not thread-safe."""

    def __init__(self, config: SimConfig | None = None):
        self.config = config or SimConfig()
        h, w = self.config.image_size
        self.cameras: list[Camera] = [build_camera(c, h, w, self.config.renderer) for c in self.config.cameras]
        self._rays = [cam.pixel_rays() for cam in self.cameras]  # (H, W, 3) each, cam-z = 1
        self._centers = [cam.center for cam in self.cameras]
        self.intrinsics = np.stack([c.K for c in self.cameras])  # (3, 3, 3) float64
        self.extrinsics = np.stack([c.extrinsics for c in self.cameras])  # (3, 4, 4) float64
        self.world = World(self.config.renderer, self.config.light_direction)

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self.world.close()

    # -- episodes -------------------------------------------------------------------------------

    def generate_episode(self, seed: int, episode: int) -> list[dict[str, np.ndarray]]:
        """Render every scene of one episode; one dict per scene with the ``Scene`` contract fields."""
        layouts = sample_episode(self.config, seed, episode)
        self.world.reset()
        bodies: dict[int, int] = {}  # placement index -> body id
        scenes = []
        for lay in layouts:
            for idx, pl in zip(lay.present, lay.placements, strict=True):
                if idx not in bodies:
                    bodies[idx] = self.world.add(pl)
            for idx in list(bodies):
                if idx not in lay.present:
                    self.world.remove(bodies.pop(idx))
            slot_bodies = [bodies[i] for i in lay.present]
            scenes.append(self._scene(lay, slot_bodies, episode))
        return scenes

    def render_bare(self, seed: int, episode: int) -> float:
        """Seconds spent in pybullet's camera rendering alone for the scenes of one episode (benchmarks)."""
        layouts = sample_episode(self.config, seed, episode)
        self.world.reset()
        total = 0.0
        for lay in layouts:
            bodies = [self.world.add(pl) for pl in lay.placements]
            t0 = time.perf_counter()
            for cam in self.cameras:
                self.world.render(cam)
            total += time.perf_counter() - t0
            for b in bodies:
                self.world.remove(b)
        return total

    def render_placements(self, placements: list[Placement]) -> dict[str, np.ndarray]:
        """Render an explicit arrangement (no sampling); the grasp fields are left at zero."""
        self.world.reset()
        bodies = [self.world.add(pl) for pl in placements]
        lay = SceneLayout(tuple(placements), tuple(range(len(placements))), np.zeros(3), 0, 0)
        return self._scene(lay, bodies, 0)

    # -- one scene ------------------------------------------------------------------------------

    def _scene(self, lay: SceneLayout, slot_bodies: list[int], episode: int) -> dict[str, np.ndarray]:
        h, w = self.config.image_size
        rgb = np.empty((3, h, w, 3), np.uint8)
        depth = np.empty((3, h, w), np.float32)
        seg = np.empty((3, h, w), np.int32)
        valid = np.zeros((3, h, w), bool)
        lut = np.full(max([self.world.table, *slot_bodies]) + 2, -1, np.int32)
        lut[slot_bodies] = np.arange(len(slot_bodies), dtype=np.int32)
        for i, cam in enumerate(self.cameras):
            rgb[i], zbuf, raw = self.world.render(cam)
            depth[i] = cam.depth_from_buffer(zbuf)
            seg[i] = np.where(raw >= 0, lut[np.clip(raw, 0, len(lut) - 1)], -1)
            valid[i] = self._top_face_mask(i, depth[i], seg[i], lay.placements)
        out = {
            "rgb": rgb,
            "depth": depth,
            "segmentation": seg,
            "valid_mask": valid,
            "intrinsics": self.intrinsics.copy(),
            "extrinsics": self.extrinsics.copy(),
        }
        out.update(objects_arrays(lay.placements))
        out["grasp_x"] = lay.grasp_x.astype(np.float32)
        out["grasp_d"] = GRASP_D.copy()
        out["grasp_object"] = np.asarray(lay.grasp_object, np.int32)
        out["episode"] = np.asarray(episode, np.int32)
        out["step"] = np.asarray(lay.step, np.int32)
        return out

    def _top_face_mask(self, cam_index: int, depth: np.ndarray, seg: np.ndarray, placements) -> np.ndarray:
        """Pixels whose centre ray meets an object's top plane inside its footprint, where the render shows
        that object at that depth (so side faces and occluded top faces are excluded)."""
        rays, center = self._rays[cam_index], self._centers[cam_index]
        mask = np.zeros(seg.shape, bool)
        for slot, pl in enumerate(placements):
            v, u = np.nonzero(seg == slot)
            if v.size == 0:
                continue
            r = rays[v, u]  # (N, 3)
            height = pl.obj.height
            with np.errstate(divide="ignore", invalid="ignore"):
                s = (height - center[2]) / r[:, 2]  # camera-frame z of the top-plane hit
            hit = center[:2] + s[:, None] * r[:, :2]
            local = pl.to_local(hit)
            rects = pl.obj.rect_array
            inside = (
                (local[:, None, 0] >= rects[:, 0])
                & (local[:, None, 0] <= rects[:, 2])
                & (local[:, None, 1] >= rects[:, 1])
                & (local[:, None, 1] <= rects[:, 3])
            ).any(1)
            ok = inside & (s > 0) & (np.abs(depth[v, u] - s) < MASK_DEPTH_TOLERANCE)
            mask[v[ok], u[ok]] = True
        return mask


def objects_arrays(placements: tuple[Placement, ...] | list[Placement]) -> dict[str, np.ndarray]:
    """Padded per-object arrays of the ``Scene`` contract (padding: zeros, obj_shape -1)."""
    n = len(placements)
    shape = np.full(MAX_OBJECTS, -1, np.int32)
    color = np.zeros((MAX_OBJECTS, 3), np.float32)
    height = np.zeros(MAX_OBJECTS, np.float32)
    position = np.zeros((MAX_OBJECTS, 3), np.float32)
    yaw = np.zeros(MAX_OBJECTS, np.float32)
    faces = np.zeros((MAX_OBJECTS, MAX_FACES, 4, 3), np.float32)
    face_count = np.zeros(MAX_OBJECTS, np.int32)
    for k, pl in enumerate(placements):
        obj = pl.obj
        shape[k] = pl.shape
        color[k] = obj.color
        height[k] = obj.height
        position[k] = (pl.x, pl.y, 0.0)
        yaw[k] = pl.yaw
        quads = pl.face_corners()
        faces[k, : len(quads)] = quads
        face_count[k] = len(quads)
    return {
        "obj_count": np.asarray(n, np.int32),
        "obj_shape": shape,
        "obj_color": color,
        "obj_height": height,
        "obj_position": position,
        "obj_yaw": yaw,
        "top_faces": faces,
        "top_face_count": face_count,
    }
