"""Grasp models shipped inside the package (`graspnerf models list`), used when no `--model` is given."""

from .shipped import DEFAULT_MODEL, SHIPPED, ShippedCard, resolve_model, shipped_models, verify_shipped

__all__ = ["DEFAULT_MODEL", "SHIPPED", "ShippedCard", "resolve_model", "shipped_models", "verify_shipped"]
