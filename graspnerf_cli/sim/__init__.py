"""Simulation: object catalogue, pybullet world, cameras and task sampling.

Public API (stable; used by graspnerf_cli.data)::

    from graspnerf_cli.sim import SimConfig, Simulator
    cfg = SimConfig.for_set("B")                    # task multi, set B, 128x160, TinyRenderer
    with Simulator(cfg) as sim:
        scenes = sim.generate_episode(seed=0, episode=3)   # list of dicts, Scene contract fields
        seconds = sim.render_bare(seed=0, episode=3)       # bare pybullet render time, same scenes
"""

from .cameras import Camera, build_camera
from .catalog import CATALOG, MAX_FACES, MAX_OBJECTS, OBJECT_SETS, CatalogObject, catalog_table
from .config import CAMERA_NAMES, DEFAULT_CAMERAS, CameraSpec, SimConfig, Workspace
from .simulator import Simulator
from .tasks import Placement, SceneLayout, sample_episode

SIM_VERSION = "1"  # bump when the same SimConfig + seed would produce different scenes

__all__ = [
    "CAMERA_NAMES",
    "CATALOG",
    "DEFAULT_CAMERAS",
    "MAX_FACES",
    "MAX_OBJECTS",
    "OBJECT_SETS",
    "SIM_VERSION",
    "Camera",
    "CameraSpec",
    "CatalogObject",
    "Placement",
    "SceneLayout",
    "SimConfig",
    "Simulator",
    "Workspace",
    "build_camera",
    "catalog_table",
    "sample_episode",
]
