"""`--set key=value` overrides onto a config dict: values parsed as JSON where they are JSON, dotted
keys reach into nested groups. Shared by every stage that takes --set."""

from __future__ import annotations

import json
from typing import Any

from .errors import UsageError


def coerce(value: str) -> Any:
    """'5' -> 5, '[0.1, 0.2]' -> [0.1, 0.2], 'none' -> 'none' (not JSON: kept as text)."""
    try:
        return json.loads(value)
    except json.JSONDecodeError:
        return value


def apply_overrides(data: dict[str, Any], items: list[str] | None, example: str) -> dict[str, Any]:
    """Set each ``key=value`` of ``items`` in ``data`` (in place, and returned); a malformed item or a
    dotted key through a plain value is a UsageError, with ``example`` as the hint."""
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UsageError(f"override '{item}' is not key=value", hint=f"e.g. --set {example}")
        target = data
        parts = key.split(".")
        for depth, part in enumerate(parts[:-1]):
            target = target.setdefault(part, {})
            if not isinstance(target, dict):
                group = ".".join(parts[: depth + 1])
                raise UsageError(
                    f"override '{item}': '{group}' was set to a value, so it has no field '{parts[depth + 1]}'",
                    hint=f"set {group} as a whole or only its fields",
                )
        target[parts[-1]] = coerce(value)
    return data
