"""The one schema-version check (common/versions.py): another major is refused naming the fix, an older
minor is read with a warning, and what is no version at all is refused."""

from __future__ import annotations

import logging

import pytest

from graspnerf_cli.common.errors import ValidationError
from graspnerf_cli.common.versions import check_version, parse_version, version_problem


@pytest.mark.parametrize(
    ("value", "parsed"),
    [
        (1, (1, 0)),
        (0, (0, 0)),
        ("2", (2, 0)),
        ("2.3", (2, 3)),
        (True, None),
        (-1, None),
        ("1.x", None),
        (None, None),
        (1.5, None),
    ],
)
def test_parse_version(value, parsed):
    assert parse_version(value) == parsed


def test_the_same_version_is_read_silently(caplog):
    with caplog.at_level(logging.WARNING, logger="graspnerf"):
        check_version(2, 2, what="thing", rerun="re-run it")
        check_version("2.1", "2.1", what="thing", rerun="re-run it")
    assert not caplog.records


def test_an_older_minor_is_read_with_one_warning(caplog):
    with caplog.at_level(logging.WARNING, logger="graspnerf"):
        check_version(2, "2.1", what="runs/x/manifest.json: eval manifest", rerun="re-run `graspnerf evaluate --force`")
    (record,) = caplog.records
    assert "runs/x/manifest.json: eval manifest has schema version 2, older than this graspnerf's 2.1" in record.message
    assert "re-run `graspnerf evaluate --force` to update it" in record.message


def test_a_newer_minor_is_read(caplog):
    with caplog.at_level(logging.WARNING, logger="graspnerf"):
        check_version("2.4", 2, what="thing", rerun="re-run it")
    assert not caplog.records


def test_a_newer_major_names_the_upgrade():
    with pytest.raises(ValidationError) as exc:
        check_version(3, "2.1", what="shard a.h5", rerun="regenerate it")
    assert str(exc.value) == "shard a.h5 has schema version 3, but this graspnerf reads schema version 2.1"
    assert exc.value.hint == "it was written by a newer graspnerf: upgrade graspnerf to read it, or regenerate it"


@pytest.mark.parametrize("found", [1, None, "abc", True])
def test_an_older_major_or_no_version_names_the_rerun(found):
    with pytest.raises(ValidationError) as exc:
        check_version(found, 2, what="m.json", rerun="re-run `graspnerf pretrain --force`")
    assert exc.value.hint == "it was written by an older graspnerf: re-run `graspnerf pretrain --force`"
    assert ("missing" if found is None else str(found)) in str(exc.value)


def test_version_problem_is_none_within_a_major():
    assert version_problem("1.7", 1) is None
    assert version_problem(2, 1) == "schema version 2, but this graspnerf reads schema version 1"
