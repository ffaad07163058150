"""Ray actor wrappers of the workers (one physics client and one renderer per actor)."""

from __future__ import annotations

import os

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")  # headless rendering on every node, before pyrender loads

import ray  # noqa: E402

from plausible.workers.evaluator import ParticleEvaluator  # noqa: E402

ACTOR_RESTARTS = -1  # a dead actor is restarted (wherever the cluster has room), without limit


# max_task_retries=0: a call whose actor died fails at once and the driver resubmits it to a live
# actor (plausible.jobs.estimate.ray_driver); waiting for the restart could wait for a node that is gone.
@ray.remote(num_cpus=1, max_restarts=ACTOR_RESTARTS, max_task_retries=0)
class EvaluatorActor(ParticleEvaluator):
    """A :class:`plausible.workers.evaluator.ParticleEvaluator` in its own process."""

    def __init__(self, *args, **kwargs):
        # One software-rasteriser thread per actor: the actors already fill the cores.
        os.environ.setdefault("LP_NUM_THREADS", "1")
        super().__init__(*args, **kwargs)

    def ping(self) -> int:
        """The actor's process id (readiness check)."""
        return os.getpid()

    def where(self) -> tuple[int, str]:
        """``(process id, Ray node id)`` of the actor."""
        return os.getpid(), ray.get_runtime_context().get_node_id()
