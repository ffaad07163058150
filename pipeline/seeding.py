"""Random streams: one per image and per particle, derived from the run's seed."""

from __future__ import annotations

import numpy as np


def image_seed(run_seed: int, scene_id: int, im_id: int) -> np.random.SeedSequence:
    """The seed sequence of one image; independent of worker count and processing order."""
    return np.random.SeedSequence([int(run_seed), int(scene_id), int(im_id)])


def stream(seed: np.random.SeedSequence, *key: int) -> np.random.Generator:
    """A generator for a named sub-stream of ``seed`` (e.g. ``(iteration,)`` or ``(iteration, particle)``)."""
    return np.random.default_rng(np.random.SeedSequence(seed.entropy, spawn_key=tuple(seed.spawn_key) + tuple(int(k) for k in key)))


def particle_seeds(seed: np.random.SeedSequence, iteration: int, n: int) -> np.ndarray:
    """(n,) uint64 seeds, one per particle of an iteration, for work done per particle on a worker."""
    return np.array(
        [np.random.SeedSequence(seed.entropy, spawn_key=tuple(seed.spawn_key) + (1, int(iteration), i)).generate_state(2, np.uint64)[0] for i in range(n)],
        dtype=np.uint64,
    )
