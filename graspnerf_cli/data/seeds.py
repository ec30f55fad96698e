"""Episode seeds: a pure function of (split, seed, episode), so train and test never share a scene.

episode_seed = 2 * (seed * MAX_EPISODES + episode) + split_bit, split_bit = 0 for train, 1 for test.

The map is injective: train seeds are even and test seeds odd, and for a fixed split every
(seed, episode) with episode < MAX_EPISODES gets its own number. So no test episode ever reuses a train
episode's random stream, whatever seeds the user picks, and the same episode always gets the same seed,
whichever worker simulates it.
"""

from __future__ import annotations

from .manifest import MAX_EPISODES

_SPLIT_BIT = {"train": 0, "test": 1}


def episode_seed(split: str, seed: int, episode: int) -> int:
    if not 0 <= episode < MAX_EPISODES:
        raise ValueError(f"episode {episode} outside [0, {MAX_EPISODES})")
    return 2 * (seed * MAX_EPISODES + episode) + _SPLIT_BIT[split]
