"""Grasps from Θ: the search (grasping/search/: the optimiser, its baselines, the objective, predict)
and its evaluation (grasping/evaluation/: translation errors, seals, evaluate, execute, declutter), plus
the model lineage both record (`lineage`) and the `graspnerf ensemble` stage (`ensemble`).

The optimiser and baselines see only an objective ``f(x (N, 3)) -> (N,)``; `ThetaObjective` builds
it from a grasp-success model and one observation. The names below are imported on first use, so a
stage that finds its work done never imports torch.
"""

from ..common.lazy import lazy_exports

_EXPORTS = {  # submodule: the names it exports
    "search.baselines": ("cross_entropy_method", "random_best"),
    "search.config": ("OptimizeConfig", "make_config"),
    "search.methods": ("METHODS", "get_method", "run_method"),
    "evaluation.metrics": ("polygon_distance", "scene_quads", "translation_error"),
    "search.objective": ("CountingObjective", "ThetaObjective"),
    "search.optimize": ("gradient_ascent",),
    "search.result": ("OptimizationResult", "TopK"),
    "search.search_space": ("Box", "initial_candidates"),
}
__all__ = sorted(n for names in _EXPORTS.values() for n in names)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
