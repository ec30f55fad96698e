"""Simulation: object catalogue, pybullet world, cameras and task sampling.

Public API (stable; used by graspnerf_cli.data)::

    from graspnerf_cli.sim import SimConfig, Simulator
    cfg = SimConfig.for_set("B")                    # task multi, set B, 128x160, TinyRenderer
    with Simulator(cfg) as sim:
        scenes = sim.generate_episode(seed=0, episode=3)   # list of dicts, Scene contract fields
        seconds = sim.render_bare(seed=0, episode=3)       # bare pybullet render time, same scenes

The names are imported on first use: the configs, catalogue and cameras load without pybullet.
"""

from ..common.lazy import lazy_exports

SIM_VERSION = "1"  # bump when the same SimConfig + seed would produce different scenes

_EXPORTS = {  # submodule: the names it exports
    "cameras": ("Camera", "build_camera"),
    "catalog": ("CATALOG", "MAX_FACES", "MAX_OBJECTS", "OBJECT_SETS", "CatalogObject", "catalog_table"),
    "config": ("CAMERA_NAMES", "DEFAULT_CAMERAS", "CameraSpec", "SimConfig", "Workspace"),
    "simulator": ("Simulator",),
    "tasks": ("Placement", "SceneLayout", "sample_episode"),
}
__all__ = sorted(["SIM_VERSION", *(n for names in _EXPORTS.values() for n in names)])
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
