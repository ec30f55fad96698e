"""docs/DATA_FORMAT.md documents every shard dataset (with its on-disk dtype) and every manifest field."""

from __future__ import annotations

import re
from pathlib import Path

from graspnerf_cli.data import DatasetManifest
from graspnerf_cli.data.layout import FIELDS

DOC = Path(__file__).resolve().parents[1] / "docs" / "DATA_FORMAT.md"


def test_every_shard_dataset_is_documented_with_its_dtype():
    text = DOC.read_text(encoding="utf-8")
    for f in FIELDS:
        row = re.search(rf"^\| `{f.name}` \| ([^|]+) \|", text, flags=re.M)
        assert row, f"{f.name} missing from {DOC.name}"
        assert str(f.disk_dtype) in row.group(1), f"{f.name}: documented {row.group(1)!r}, stored {f.disk_dtype}"


def test_every_manifest_field_is_documented():
    text = DOC.read_text(encoding="utf-8")
    for name in DatasetManifest.model_fields:
        assert f"`{name}`" in text, name
