"""The pybullet world: one DIRECT client, a table at z = 0 and the objects as compound box bodies."""

from __future__ import annotations

import pkgutil

import numpy as np

from ..common.errors import UsageError
from ..common.quiet import quiet_fds
from .cameras import Camera
from .catalog import CatalogObject
from .tasks import Placement

with quiet_fds():  # pybullet prints "pybullet build time: ..." on import
    import pybullet as p

TABLE_COLOR = (0.62, 0.60, 0.57, 1.0)
TABLE_HALF_SIZE = 1.0  # metres; large enough that every camera ray ends on the table


class World:
    """Owns one pybullet client. Objects are static (mass 0) and placed exactly on the table: no physics
    stepping, so scenes are deterministic and cheap."""

    def __init__(self, renderer: str = "tiny", light_direction=(0.4, 0.3, 1.0)):
        with quiet_fds():
            self.client = p.connect(p.DIRECT)
        if self.client < 0:
            raise RuntimeError("pybullet could not start a DIRECT client")
        self.renderer = renderer
        self.light_direction = list(light_direction)
        self._egl_plugin = None
        if renderer == "egl":
            self._load_egl()
        self._renderer_flag = p.ER_BULLET_HARDWARE_OPENGL if renderer == "egl" else p.ER_TINY_RENDERER
        self._shapes: dict[CatalogObject, tuple[int, int]] = {}
        self.reset()

    def _load_egl(self) -> None:
        loader = pkgutil.get_loader("eglRenderer")
        plugin = -1
        if loader is not None:
            plugin = p.loadPlugin(loader.get_filename(), "_eglRendererPlugin", physicsClientId=self.client)
        if plugin < 0:
            self.close()
            raise UsageError(
                "the EGL renderer plugin could not be loaded (no eglRenderer module or no EGL device)",
                hint="use renderer 'tiny' (the default CPU renderer)",
            )
        self._egl_plugin = plugin

    def reset(self) -> None:
        """Empty world with just the table; called per episode so no state leaks between episodes."""
        c = self.client
        p.resetSimulation(physicsClientId=c)
        self._shapes.clear()
        half = [TABLE_HALF_SIZE, TABLE_HALF_SIZE, 0.01]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=TABLE_COLOR, physicsClientId=c)
        self.table = p.createMultiBody(0, col, vis, basePosition=[0.5, 0.0, -0.01], physicsClientId=c)

    def _shape_ids(self, obj: CatalogObject) -> tuple[int, int]:
        """Collision and visual compound of one object: one box per footprint rectangle (cached per object)."""
        if obj not in self._shapes:
            r = obj.rect_array
            half = [[(x1 - x0) / 2, (y1 - y0) / 2, obj.height / 2] for x0, y0, x1, y1 in r]
            pos = [[(x0 + x1) / 2, (y0 + y1) / 2, obj.height / 2] for x0, y0, x1, y1 in r]
            n = len(r)
            c = self.client
            col = p.createCollisionShapeArray(
                [p.GEOM_BOX] * n, halfExtents=half, collisionFramePositions=pos, physicsClientId=c
            )
            vis = p.createVisualShapeArray(
                [p.GEOM_BOX] * n,
                halfExtents=half,
                visualFramePositions=pos,
                rgbaColors=[[*obj.color, 1.0]] * n,
                physicsClientId=c,
            )
            if col < 0 or vis < 0:
                raise RuntimeError(f"pybullet could not create the shapes of {obj.name}")
            self._shapes[obj] = (col, vis)
        return self._shapes[obj]

    def add(self, placement: Placement, mass: float = 0.0) -> int:
        """Create the body of ``placement`` resting on the table; returns its pybullet body id.

        ``mass`` 0 (scene generation) makes it static; a positive mass (grasp execution, sim/physics.py)
        makes it dynamic with its centre of mass at the footprint's area centroid, half-way up."""
        col, vis = self._shape_ids(placement.obj)
        com = [0.0, 0.0, 0.0]
        if mass > 0:
            obj = placement.obj
            r = obj.rect_array
            area = (r[:, 2] - r[:, 0]) * (r[:, 3] - r[:, 1])
            cx = float(((r[:, 0] + r[:, 2]) / 2 * area).sum() / area.sum())
            cy = float(((r[:, 1] + r[:, 3]) / 2 * area).sum() / area.sum())
            com = [cx, cy, obj.height / 2]
        return p.createMultiBody(
            mass,
            col,
            vis,
            basePosition=[placement.x, placement.y, 0.0],
            baseOrientation=p.getQuaternionFromEuler([0.0, 0.0, placement.yaw]),
            baseInertialFramePosition=com,
            physicsClientId=self.client,
        )

    def remove(self, body: int) -> None:
        p.removeBody(body, physicsClientId=self.client)

    def render(self, cam: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Raw pybullet render: RGB (H, W, 3) uint8, depth buffer (H, W) float32 in [0, 1], body ids (H, W)."""
        _, _, rgba, zbuf, seg = p.getCameraImage(
            cam.width,
            cam.height,
            cam.view_gl,
            cam.proj_gl,
            lightDirection=self.light_direction,
            shadow=0,
            renderer=self._renderer_flag,
            physicsClientId=self.client,
        )
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(cam.height, cam.width, 4)
        zbuf = np.asarray(zbuf, dtype=np.float32).reshape(cam.height, cam.width)
        seg = np.asarray(seg, dtype=np.int32).reshape(cam.height, cam.width)
        return rgba[..., :3], zbuf, seg

    def close(self) -> None:
        if self.client is not None and self.client >= 0:
            try:
                if self._egl_plugin is not None:
                    p.unloadPlugin(self._egl_plugin, physicsClientId=self.client)
                p.disconnect(physicsClientId=self.client)
            except p.error:
                pass  # already disconnected
            self.client = -1
