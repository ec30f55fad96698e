"""The optimisation methods by name: one registry that `OptimizeConfig.method` selects from.

Every method is ``fn(objective, workspace, cfg, *, seed=None) -> OptimizationResult`` and draws its
initial candidates from `search_space`, so the same seed gives every method the same N starts.
A new method registers itself here; nothing else dispatches on the name.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ...common.errors import UsageError
from .baselines import cross_entropy_method, random_best
from .config import OptimizeConfig
from .objective import Objective
from .optimize import gradient_ascent
from .result import OptimizationResult

MethodFn = Callable[..., OptimizationResult]

METHODS: dict[str, MethodFn] = {
    "gradient": gradient_ascent,
    "random": random_best,
    "cem": cross_entropy_method,
}
"""Method name -> function; the names are exactly `config.Method`'s (a test checks)."""


def get_method(name: str) -> MethodFn:
    """The method called ``name``; an unknown name is a UsageError that lists the known ones."""
    try:
        return METHODS[name]
    except KeyError:
        raise UsageError(f"unknown method '{name}'", hint=f"choose one of: {', '.join(METHODS)}") from None


def run_method(
    objective: Objective, workspace: Any, cfg: OptimizeConfig, *, seed: int | None = None
) -> OptimizationResult:
    """Run ``cfg.method`` (gradient, random or cem) on ``objective`` over ``workspace``."""
    return get_method(cfg.method)(objective, workspace, cfg, seed=seed)
