"""A physical scene: the objects of a layout as dynamic bodies (mass, friction, gravity) in the world of
a ``Simulator``, rendered through the same camera path as the datasets.

Scene generation keeps its objects static (sim/world.py); grasp execution (sim/execute.py) and clutter
removal (grasping/evaluation/declutter.py) need bodies that can be lifted, pushed and dropped. The bodies are
created with ``World.add`` (the same collision and visual shapes), so a freshly built physical scene
renders exactly the images the dataset holds for that layout (tests/test_execute.py checks it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from .catalog import CATALOG
from .simulator import Simulator
from .tasks import Placement

GRAVITY = -9.81  # m/s^2
TIME_STEP = 1.0 / 240.0  # s, pybullet's default
DENSITY = 500.0  # kg/m^3 (light wood / plastic): a 6x6x5 cm object weighs about 90 g
FRICTION = 0.6  # lateral friction of objects and table


@dataclass
class Body:
    """One object in the physical scene: its pybullet id and where it came from."""

    body: int
    placement: Placement  # the pose it was spawned at
    slot: int  # its index in the layout it was spawned from

    @property
    def name(self) -> str:
        return CATALOG[self.placement.shape].name


def object_mass(shape: int) -> float:
    obj = CATALOG[shape]
    return DENSITY * obj.area * obj.height


class PhysicsScene:
    """Dynamic objects on the table of ``sim``'s world. Build one per scene or episode (it resets the
    world); step it with ``step``; remove lifted objects with ``remove``."""

    def __init__(self, sim: Simulator, placements: list[Placement] | tuple[Placement, ...]):
        self.sim = sim
        self.world = sim.world
        self.client = sim.world.client
        self.world.reset()
        c = self.client
        p.setGravity(0.0, 0.0, GRAVITY, physicsClientId=c)
        p.setTimeStep(TIME_STEP, physicsClientId=c)
        p.changeDynamics(self.world.table, -1, lateralFriction=FRICTION, physicsClientId=c)
        self.bodies: list[Body] = []
        for slot, pl in enumerate(placements):
            b = self.world.add(pl, mass=object_mass(pl.shape))
            p.changeDynamics(b, -1, lateralFriction=FRICTION, physicsClientId=c)
            self.bodies.append(Body(b, pl, slot))
        self.time = 0.0

    @property
    def table(self) -> int:
        return self.world.table

    def find(self, body: int) -> Body | None:
        return next((b for b in self.bodies if b.body == body), None)

    def step(self, seconds: float) -> None:
        for _ in range(int(round(seconds / TIME_STEP))):
            p.stepSimulation(physicsClientId=self.client)
            self.time += TIME_STEP

    def remove(self, body: Body) -> None:
        self.world.remove(body.body)
        self.bodies.remove(body)

    # -- poses ------------------------------------------------------------------------------------
    def frame(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        """World pose of a body's own frame (footprint centre at its base), not of its centre of mass:
        position (3,), quaternion (4,) xyzw."""
        c = self.client
        pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=c)
        info = p.getDynamicsInfo(body, -1, physicsClientId=c)
        inv_pos, inv_orn = p.invertTransform(info[3], info[4])
        fpos, forn = p.multiplyTransforms(pos, orn, inv_pos, inv_orn)
        return np.asarray(fpos), np.asarray(forn)

    def com_height(self, body: int) -> float:
        return float(p.getBasePositionAndOrientation(body, physicsClientId=self.client)[0][2])

    def top_faces(self, body: Body) -> np.ndarray:
        """(F, 4, 3) world-frame top-face quads of a body at its current pose (tilted if it tipped over)."""
        obj = CATALOG[body.placement.shape]
        r = obj.rect_array
        local = np.stack([r[:, [0, 1]], r[:, [2, 1]], r[:, [2, 3]], r[:, [0, 3]]], axis=1)  # (F, 4, 2)
        local = np.concatenate([local, np.full(local.shape[:-1] + (1,), obj.height)], axis=-1)
        pos, orn = self.frame(body.body)
        rot = np.asarray(p.getMatrixFromQuaternion(orn.tolist())).reshape(3, 3)
        return local @ rot.T + pos

    def object_top_faces(self) -> list[np.ndarray]:
        """One (F, 4, 3) array of top-face quads per object still in the scene, in ``bodies`` order."""
        return [self.top_faces(b) for b in self.bodies]

    def all_top_faces(self) -> np.ndarray:
        """(Q, 4, 3) the top faces of every object still in the scene; (0, 4, 3) when it is empty."""
        quads = self.object_top_faces()
        return np.concatenate(quads, axis=0) if quads else np.zeros((0, 4, 3))

    # -- images -----------------------------------------------------------------------------------
    def render_rgb(self) -> np.ndarray:
        """(3, H, W, 3) uint8: the three cameras, through the renderer the datasets were made with."""
        return np.stack([self.world.render(cam)[0] for cam in self.sim.cameras])

    def render_depth(self) -> np.ndarray:
        """(3, H, W) float32 camera-frame z in metres of the three cameras (as the datasets store it)."""
        return np.stack([cam.depth_from_buffer(self.world.render(cam)[1]) for cam in self.sim.cameras])


def scene_placements(scene) -> list[Placement]:
    """The placements of a stored ``Scene``'s present objects, slot by slot (data/reader.py fields)."""
    out = []
    for j in range(len(scene.obj_shape)):
        shape = int(scene.obj_shape[j])
        if shape < 0:
            continue
        x, y, _ = (float(v) for v in scene.obj_position[j])
        out.append(Placement(shape, x, y, float(scene.obj_yaw[j])))
    return out
