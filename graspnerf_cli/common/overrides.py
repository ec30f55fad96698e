"""One config system for every stage: preset < ``--config FILE`` < ``--override key=value`` (< a
stage's own flags), validated by the stage's pydantic config model.

- `read_config_file`: a JSON object of config fields (YAML too, for a .yaml/.yml file).
- `apply_overrides`: ``key=value`` items; values parse as JSON where they are JSON, dotted keys reach
  into nested groups (``head.width=64``).
- `validate_config`: a bad value is a UsageError naming the field; an unknown key is a UsageError
  that lists the valid keys of its group.
- `layered`: all of it, the one layering of every stage; `graspnerf_cli/presets.py` (`resolve`) puts
  a stage's preset under it, and `resolve_config` validates a config that has no presets.

``--set`` stays `gen-scenes --set B` (the object set); `transfer --set` and `train-baseline --set`
are deprecated spellings of ``--override`` (`deprecated_set`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel
from pydantic import ValidationError as PydanticValidationError

from .errors import UsageError

OVERRIDE_FLAG = "--override"
OVERRIDE_HELP = (
    "KEY=VALUE over the preset and --config (repeatable); dotted keys reach into groups, e.g. head.width=64."
)
CONFIG_HELP = "JSON (or YAML) file of config fields over the preset; --override and flags go over it."
FIX_HINT = f"fix the {OVERRIDE_FLAG} value or the --config file"

M = TypeVar("M", bound=BaseModel)


def coerce(value: str) -> Any:
    """'5' -> 5, '[0.1, 0.2]' -> [0.1, 0.2], 'none' -> 'none' (not JSON: kept as text)."""
    try:
        return json.loads(value)
    except json.JSONDecodeError:
        return value


def apply_overrides(
    data: dict[str, Any], items: Sequence[str] | None, example: str, flag: str = OVERRIDE_FLAG
) -> dict[str, Any]:
    """Set each ``key=value`` of ``items`` in ``data`` (in place, and returned); a malformed item or a
    dotted key through a plain value is a UsageError, with ``example`` as the hint."""
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UsageError(f"override '{item}' is not key=value", hint=f"e.g. {flag} {example}")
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


def merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """A new dict: ``over`` on ``base``, nested dicts merged key by key."""
    out = dict(base)
    for key, value in over.items():
        out[key] = merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def read_config_file(path: Path, what: str) -> dict[str, Any]:
    """The JSON object (or YAML mapping, for .yaml/.yml) in ``path``; anything else is a UsageError."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise UsageError(f"--config {path} does not exist") from exc
    except UnicodeDecodeError as exc:
        raise UsageError(
            f"--config {path} is not UTF-8 text (byte {exc.start})", hint="pass a JSON or YAML file"
        ) from exc
    except OSError as exc:  # a folder, an unreadable file
        raise UsageError(f"cannot read --config {path}: {exc.strerror}", hint="pass a JSON or YAML file") from exc
    if path.suffix.lower() in (".yaml", ".yml"):
        import yaml

        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise UsageError(f"--config {path} is not valid YAML: {str(exc).splitlines()[0]}") from exc
        kind = "YAML mapping"
    else:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise UsageError(f"--config {path} is not valid JSON: {exc.msg} at line {exc.lineno}") from exc
        kind = "JSON object"
    if not isinstance(data, dict):
        raise UsageError(f"--config {path} must hold a {kind} of {what} config fields")
    return data


def config_keys(model: type[BaseModel], prefix: str = "") -> list[str]:
    """Every settable key of ``model``, nested groups as dotted keys (``head.width``), in field order."""
    keys = []
    for name, field in model.model_fields.items():
        sub = field.annotation
        if isinstance(sub, type) and issubclass(sub, BaseModel):
            keys += config_keys(sub, f"{prefix}{name}.")
        else:
            keys.append(prefix + name)
    return keys


def _group(model: type[BaseModel], path: Sequence[str]) -> tuple[type[BaseModel], str]:
    """The (sub)model that ``path`` (a field location without its last part) names, and its prefix."""
    prefix = ""
    for part in path:
        field = model.model_fields.get(part)
        sub = field.annotation if field is not None else None
        if not (isinstance(sub, type) and issubclass(sub, BaseModel)):
            break
        model, prefix = sub, f"{prefix}{part}."
    return model, prefix


def validate_config(model: type[M], data: dict[str, Any], what: str, hint: str) -> M:
    """``model`` from ``data``; the first problem becomes a one-line UsageError (exit 2)."""
    try:
        return model.model_validate(data)
    except PydanticValidationError as exc:
        first = exc.errors()[0]
        loc = [str(p) for p in first["loc"]]
        where = ".".join(loc) or "(root)"
        if first["type"] == "extra_forbidden":
            group, prefix = _group(model, loc[:-1])
            valid = config_keys(group, prefix)
            raise UsageError(f"unknown {what} config key '{where}'", hint=f"valid keys: {', '.join(valid)}") from exc
        raise UsageError(f"{what} config field '{where}': {first['msg']}", hint=hint) from exc


def layered(
    layers: Sequence[dict[str, Any]],
    *,
    config_file: Path | None = None,
    overrides: Sequence[str] | None = None,
    flags: dict[str, Any] | None = None,
    what: str,
    example: str,
) -> dict[str, Any]:
    """The config fields of ``layers`` (the preset first) < ``config_file`` < ``overrides`` < ``flags``:
    the one layering of every stage. ``flags`` are a stage's own options by (dotted) field name; None
    values are options not given."""
    data: dict[str, Any] = {}
    for layer in layers:
        data = merge(data, json.loads(json.dumps(layer)))  # a deep copy: presets are never changed
    if config_file is not None:
        data = merge(data, read_config_file(config_file, what))
    apply_overrides(data, overrides, example)
    for key, value in (flags or {}).items():
        if value is None:
            continue
        *parents, leaf = key.split(".")
        node = data
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return data


def resolve_config(
    model: type[M],
    layers: Sequence[dict[str, Any]],
    *,
    config_file: Path | None = None,
    overrides: Sequence[str] | None = None,
    what: str,
    example: str,
) -> M:
    """`layered` ``layers``, ``config_file`` and ``overrides``, validated as ``model`` (a config with no
    presets: execute's gripper)."""
    data = layered(layers, config_file=config_file, overrides=overrides, what=what, example=example)
    return validate_config(model, data, what, FIX_HINT)


def deprecated_set(items: Sequence[str] | None, warn: Any) -> list[str]:
    """``--set k=v`` items of transfer/train-baseline, with one warning that names ``--override``."""
    if items:
        warn(f"warning: --set is deprecated here; use {OVERRIDE_FLAG} KEY=VALUE (same syntax)")
    return list(items or [])
