"""Shared fixtures: small real datasets, generated once per test run with the real simulator.

Use them in any test that needs scenes::

    def test_something(multi_dataset):
        scene = multi_dataset[0]              # graspnerf_cli.data.Scene
        ref, path = multi_dataset.ref, multi_dataset.path

Both fixtures are opened ``graspnerf_cli.data.Dataset`` objects (read-only: copy the folder
``ds.path`` before modifying anything). The store folder is ``dataset_store`` (``ds.path.parent.parent``),
so ``open_dataset(ds.ref, store=dataset_store)`` and the CLI's ``--out dataset_store`` find them too.
Images are 64x80 (H x W, divisible by 16) to keep generation to about a second.
"""

from __future__ import annotations

import os

# As the CLI does (graspnerf_cli/cli.py), before torch loads: spinning OpenMP threads make the
# tests several times slower whenever another process shares the cores.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from collections.abc import Iterator  # noqa: E402
from pathlib import Path

import pytest  # noqa: E402

FIXTURE_IMAGE_SIZE = (64, 80)


def small_generation_config(
    object_set: str,
    episodes: int,
    *,
    name: str | None = None,
    split: str = "train",
    seed: int = 0,
    shard_size: int = 4,
    image_size: tuple[int, int] = FIXTURE_IMAGE_SIZE,
):
    """The GenerationConfig `gen-scenes` builds (the same function), small enough for tests."""
    from graspnerf_cli.commands.data import build_config

    h, w = image_size
    return build_config(object_set, episodes, split, seed, name, shard_size, f"{h}x{w}", "tiny")


@pytest.fixture(scope="session")
def dataset_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A dataset store shared by the whole test run, folder holding `single-train@v1` and `multi-B-train@v1`."""
    return tmp_path_factory.mktemp("dataset_store")


@pytest.fixture(scope="session")
def single_dataset(dataset_store: Path) -> Iterator:
    """`single-train@v1`: set single, 4 episodes = 4 scenes, 64x80, shard size 4 (one shard)."""
    from graspnerf_cli.data import generate_dataset, open_dataset

    result = generate_dataset(small_generation_config("single", 4), dataset_store)
    with open_dataset(str(result.ref), store=dataset_store) as ds:
        yield ds


@pytest.fixture(scope="session")
def multi_dataset(dataset_store: Path) -> Iterator:
    """`multi-B-train@v1`: set B, 2 episodes = 10 scenes (5, 4, 3, 2, 1 objects), 64x80, shards of 4
    scenes (so an episode spans shards: 4 + 4 + 2)."""
    from graspnerf_cli.data import generate_dataset, open_dataset

    result = generate_dataset(small_generation_config("B", 2), dataset_store)
    with open_dataset(str(result.ref), store=dataset_store) as ds:
        yield ds


@pytest.fixture(scope="session")
def make_generation_config():
    """Factory: ``make_generation_config("B", 2, name=..., seed=..., shard_size=...)`` -> GenerationConfig."""
    return small_generation_config


# The smoke runs shared by the transfer, heatmap, evaluate and reliability tests, made with the real
# CLI on the shared fixture datasets. Both sit at fixed paths under the test run's base temp folder.


@pytest.fixture(scope="session")
def smoke_backbone(tmp_path_factory: pytest.TempPathFactory, multi_dataset) -> Path:
    """`graspnerf pretrain --preset smoke` on the multi-B fixture (64x80 images)."""
    out = tmp_path_factory.getbasetemp() / "runs" / "backbone-smoke"
    res = _invoke("pretrain", "--preset", "smoke", "--data", multi_dataset.path, "--out", out, "--json")
    assert res.exit_code == 0, res.output
    return out


@pytest.fixture(scope="session")
def smoke_grasp_model(tmp_path_factory: pytest.TempPathFactory, smoke_backbone: Path, single_dataset) -> Path:
    """`graspnerf transfer --preset smoke` on the single fixture with the smoke backbone frozen."""
    out = tmp_path_factory.getbasetemp() / "runs" / "grasp-smoke"
    from grasp_fixtures import smoke_transfer_args

    res = _invoke(*smoke_transfer_args(smoke_backbone, single_dataset.path, out))
    assert res.exit_code == 0, res.output
    return out


def _invoke(*args):
    from grasp_fixtures import invoke  # imported late: graspnerf_cli (torch) loads after the env above

    return invoke(*args)
