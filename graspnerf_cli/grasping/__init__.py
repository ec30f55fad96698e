"""Grasp optimisation on Θ, its baselines, translation errors and evaluation over test datasets.

The optimiser and baselines see only an objective ``f(x (N, 3)) -> (N,)``; `ThetaObjective` builds
it from a grasp-success model and one observation. The names below are imported on first use, so a
stage that finds its work done never imports torch.
"""

from ..common.lazy import lazy_exports

_EXPORTS = {  # submodule: the names it exports
    "baselines": ("cross_entropy_method", "random_best"),
    "config": ("OptimizeConfig", "make_config"),
    "methods": ("METHODS", "get_method", "run_method"),
    "metrics": ("polygon_distance", "scene_quads", "translation_error"),
    "objective": ("CountingObjective", "ThetaObjective"),
    "optimize": ("gradient_ascent",),
    "result": ("OptimizationResult", "TopK"),
    "search_space": ("Box", "initial_candidates"),
}
__all__ = sorted(n for names in _EXPORTS.values() for n in names)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
