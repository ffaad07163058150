"""Ray actor wrappers of the workers (one physics client and one renderer per actor)."""

from __future__ import annotations

import os

import ray

from plausible.workers.evaluator import ParticleEvaluator


@ray.remote(num_cpus=1)
class EvaluatorActor(ParticleEvaluator):
    """A :class:`plausible.workers.evaluator.ParticleEvaluator` in its own process."""

    def __init__(self, *args, **kwargs):
        # One software-rasteriser thread per actor: the actors already fill the cores.
        os.environ.setdefault("LP_NUM_THREADS", "1")
        super().__init__(*args, **kwargs)

    def ping(self) -> int:
        """The actor's process id (readiness check)."""
        return os.getpid()
