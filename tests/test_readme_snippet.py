"""The README's Python snippets name only attributes that a dataset and its scenes have."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

from graspnerf_cli.data.reader import Dataset, Scene

README = Path(__file__).resolve().parents[1] / "README.md"
SCENE_FIELDS = {f.name for f in dataclasses.fields(Scene)}


def _snippets() -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", README.read_text(encoding="utf-8"), flags=re.M | re.S)


def named_attributes(snippet: str) -> tuple[set[str], set[str]]:
    """(scene attributes, dataset attributes) that a snippet uses or lists in its `# numpy arrays:` comment."""
    scene = set(re.findall(r"\bscene\.(\w+)", snippet))
    for listed in re.findall(r"#\s*numpy arrays:(.*)", snippet):
        scene |= {m.group(1) for m in re.finditer(r"(\w+)(?:\s*\([^)]*\))?\s*(?:,|$)", listed)}
    return scene, set(re.findall(r"\bds\.(\w+)", snippet))


def test_the_readme_snippet_names_real_attributes() -> None:
    snippets = [s for s in _snippets() if "open_dataset" in s]
    assert snippets, "the README shows no open_dataset snippet"
    for snippet in snippets:
        scene, ds = named_attributes(snippet)
        assert scene, snippet
        assert scene <= SCENE_FIELDS, f"not Scene fields: {sorted(scene - SCENE_FIELDS)}"
        assert all(hasattr(Dataset, name) for name in ds), sorted(n for n in ds if not hasattr(Dataset, n))


def test_a_wrong_name_is_found() -> None:
    scene, _ = named_attributes("scene = ds[0]  # numpy arrays: rgb (3,H,W,3), depth, K, extrinsics, ...")
    assert scene == {"rgb", "depth", "K", "extrinsics"}
    assert not scene <= SCENE_FIELDS
