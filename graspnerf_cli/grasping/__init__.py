"""Grasp optimisation on Θ, its baselines, translation errors and evaluation over test datasets.

The optimiser and baselines see only an objective ``f(x (N, 3)) -> (N,)``; `ThetaObjective` builds
it from a grasp-success model and one observation.
"""

from .baselines import cross_entropy_method, random_best
from .config import OptimizeConfig, make_config
from .methods import METHODS, get_method, run_method
from .metrics import polygon_distance, scene_quads, translation_error
from .objective import CountingObjective, ThetaObjective
from .optimize import gradient_ascent
from .result import OptimizationResult, TopK
from .search_space import Box, initial_candidates

__all__ = [
    "METHODS",
    "Box",
    "CountingObjective",
    "OptimizationResult",
    "OptimizeConfig",
    "ThetaObjective",
    "TopK",
    "cross_entropy_method",
    "get_method",
    "gradient_ascent",
    "initial_candidates",
    "make_config",
    "polygon_distance",
    "random_best",
    "run_method",
    "scene_quads",
    "translation_error",
]
