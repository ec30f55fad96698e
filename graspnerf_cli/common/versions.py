"""The one schema-version check, for run manifests, dataset manifests and shards (LeRobot's policy).

A version is ``major`` or ``major.minor`` (an int, or a string ``"M.m"``); an int is minor 0. A
change that only adds fields with defaults bumps the minor: this code still reads what an older minor
wrote, and says so once. Anything else bumps the major: another major is refused, naming the fix
(upgrade graspnerf for a newer one, re-run the stage for an older one).
"""

from __future__ import annotations

import logging
import re

from .errors import ValidationError

_log = logging.getLogger("graspnerf")
_VERSION = re.compile(r"(\d+)(?:\.(\d+))?")


def parse_version(value: object) -> tuple[int, int] | None:
    """``(major, minor)`` of an int or an ``"M"``/``"M.m"`` string; None for anything else (bool too)."""
    if type(value) is int and value >= 0:
        return value, 0
    if isinstance(value, str) and (m := _VERSION.fullmatch(value)):
        return int(m.group(1)), int(m.group(2) or 0)
    return None


def version_problem(found: object, expected: int | str) -> str | None:
    """``"schema version F, but this graspnerf reads schema version E"`` when ``found``'s major is not
    ``expected``'s (or ``found`` is no version), else None."""
    have, want = parse_version(found), parse_version(expected)
    assert want is not None, f"bad expected version {expected!r}"
    if have is not None and have[0] == want[0]:
        return None
    shown = "missing" if found is None else str(found)
    return f"schema version {shown}, but this graspnerf reads schema version {expected}"


def check_version(found: object, expected: int | str, *, what: str, rerun: str) -> None:
    """Refuse ``found`` unless its major is ``expected``'s; warn when it is an older minor.

    ``what`` names the thing read (``"shard a.h5"``, ``"runs/x/manifest.json: eval manifest"``);
    ``rerun`` is the fix for an older major (``"re-run `graspnerf evaluate --force`"``).
    """
    problem = version_problem(found, expected)
    have, want = parse_version(found), parse_version(expected)
    if problem is not None:
        if have is not None and want is not None and have[0] > want[0]:
            hint = f"it was written by a newer graspnerf: upgrade graspnerf to read it, or {rerun}"
        else:
            hint = f"it was written by an older graspnerf: {rerun}"
        raise ValidationError(f"{what} has {problem}", hint=hint)
    if have < want:  # same major, older minor
        _log.warning(
            "%s has schema version %s, older than this graspnerf's %s: read as is (%s to update it)",
            what, found, expected, rerun,
        )  # fmt: skip
