"""Random streams: one per image, per particle and per annotation, derived from the run's seed.

Every stream of an image is a sub-stream of :func:`image_seed`, named by a :class:`Stream`
tag, so that results depend on the run's seed and the image alone, never on the number of
workers or the order in which images are processed.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np


class Stream(IntEnum):
    """The sub-stream tags of an image's seed sequence: the first element of each spawn key."""

    MOVE = 0  # the filter's per-particle moves, key (MOVE, iteration, particle)
    RESAMPLE = 1  # systematic resampling, key (RESAMPLE, iteration)
    PARTICLE_WORK = 1  # per-particle seeds for work on a worker (MH moves), key (1, iteration, particle):
    #                    shares RESAMPLE's tag, its longer key makes it a different stream
    INIT = 2  # initial particles, key (INIT, particle)
    PLANE = 3  # RANSAC of the support plane when the dataset gives no world frame
    SUBSAMPLE = 4  # subsampling of the observed points the proposals draw from
    ICP = 5  # the ICP baseline's registration seeds
    REFINE = 6  # the refinement's global moves, key (REFINE, iteration)
    PLANE_REFINE = 7  # RANSAC of the observed table near a given world frame
    HYPOTHESES = 8  # the models' surface samples of the pose hypotheses, key (HYPOTHESES,)
    HYPOTHESIS_DRAWS = 9  # which initial particles draw their objects from the hypotheses, and which
    SWEEP = 10  # the object-wise sweeps' global moves, key (SWEEP, object, sweep)
    TREE = 11  # the support tree's placements, key (TREE, level, node, object)
    TRACKING = 12  # a tracked frame's final check: the relocations of a vetoed object, key (TRACKING, object)


def image_seed(run_seed: int, scene_id: int, im_id: int) -> np.random.SeedSequence:
    """The seed sequence of one image; independent of worker count and processing order."""
    return np.random.SeedSequence([int(run_seed), int(scene_id), int(im_id)])


def image_rng(run_seed: int, scene_id: int, im_id: int) -> np.random.Generator:
    """The generator of an image's own stream (the catalogue's support-plane estimate)."""
    return np.random.default_rng(image_seed(run_seed, scene_id, im_id))


def annotation_rng(run_seed: int, scene_id: int, im_id: int, index: int) -> np.random.Generator:
    """The generator of the ``index``-th annotation of an image's stroke file."""
    return np.random.default_rng(np.random.SeedSequence([int(run_seed), int(scene_id), int(im_id), int(index)]))


def stream(seed: np.random.SeedSequence, *key: int) -> np.random.Generator:
    """A generator for a named sub-stream of ``seed`` (e.g. ``(Stream.RESAMPLE, iteration)``)."""
    return np.random.default_rng(
        np.random.SeedSequence(seed.entropy, spawn_key=tuple(seed.spawn_key) + tuple(int(k) for k in key))
    )


def particle_seeds(seed: np.random.SeedSequence, iteration: int, n: int) -> np.ndarray:
    """(n,) uint64 seeds, one per particle of an iteration, for work done per particle on a worker."""
    prefix = tuple(seed.spawn_key) + (int(Stream.PARTICLE_WORK), int(iteration))
    return np.array(
        [
            np.random.SeedSequence(seed.entropy, spawn_key=prefix + (i,)).generate_state(2, np.uint64)[0]
            for i in range(n)
        ],
        dtype=np.uint64,
    )
