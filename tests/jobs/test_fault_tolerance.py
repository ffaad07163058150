"""Faults on a simulated multi-node Ray cluster (``ray.cluster_utils.Cluster``: a head without CPUs,
two 2-CPU worker nodes): an actor killed mid-run and a node removed mid-run cost time, not
images, and give the rows of an undisturbed run."""

from __future__ import annotations

import os
import signal

import pytest

from plausible.datasets import results_io
from plausible.jobs.common.session import start_ray
from plausible.jobs.estimate import job as estimate_poses
from plausible.jobs.estimate import ray_driver
from plausible.schemas import estimates as S

# 2 shards of 8 particles per iteration. The plain PF: the driver's fault handling is the same for
# every method, and this keeps the test about the driver, not about the physics projection.
CONFIG = estimate_poses.build_config("pf", seed=2, particles=16, iterations=1)
TIMES = (S.TIME_S, S.LATENCY_S)


def _rows(out) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMES} for r in results_io.load_all_estimates(out)]


@pytest.fixture(scope="module")
def cluster():
    import ray
    from ray.cluster_utils import Cluster

    was_up = ray.is_initialized()
    ray.shutdown()  # the session's local Ray, if any: this module joins its own cluster
    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 0})
    for _ in range(2):
        c.add_node(num_cpus=2)
    c.wait_for_nodes()
    start_ray(c.address)  # as a user's driver joins a cluster: the package shipped as py_modules
    yield c
    ray.shutdown()
    c.shutdown()
    if was_up:
        start_ray(None, 2)


@pytest.fixture(scope="module")
def undisturbed(cuboid_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("undisturbed")
    estimate_poses.run(str(cuboid_dataset), str(out), CONFIG, serial=True, limit=2, progress=False, recordings="none")
    rows = _rows(out)
    assert {r[S.STATUS] for r in rows} == {"ok"}
    return rows


@pytest.fixture
def spy(monkeypatch):
    """The run's actor pool and driver, as they are made."""
    made = {}
    for cls, name in ((ray_driver.ActorPool, "pool"), (ray_driver.RayDriver, "driver")):

        def init(self, *a, _orig=cls.__init__, _name=name, **kw):
            _orig(self, *a, **kw)
            made[_name] = self

        monkeypatch.setattr(cls, "__init__", init)
    return made


def _once_a_shard_is_out(monkeypatch, fault) -> list:
    """Apply ``fault(actor index)`` once, right after the first iteration's shards are submitted, to
    the actor of one of them (its shard surely in flight); returns what ``fault`` returned."""
    done = []
    submit = ray_driver.RayDriver._submit_iteration

    def submit_then_fault(self, slot):
        submit(self, slot)
        if not done:
            shard = next(s for s in self.pending.values() if s.slot == slot and s.actor is not None)
            done.append(fault(shard.actor))

    monkeypatch.setattr(ray_driver.RayDriver, "_submit_iteration", submit_then_fault)
    return done


def test_an_actor_killed_mid_run_costs_no_image(cluster, spy, undisturbed, cuboid_dataset, tmp_path, monkeypatch):
    def kill(actor):
        pid, _ = spy["pool"].placement[actor]
        os.kill(pid, signal.SIGKILL)
        return pid

    killed = _once_a_shard_is_out(monkeypatch, kill)
    summary = estimate_poses.run(
        str(cuboid_dataset), str(tmp_path), CONFIG, workers=2, limit=2, progress=False, recordings="none"
    )
    assert killed and spy["pool"].losses >= 1  # the fault happened and a shard was resubmitted
    assert summary["counts"] == {"ok": 2, "error": 0, "skipped": 0}
    assert _rows(tmp_path) == undisturbed


def test_a_node_removed_mid_run_costs_no_image(cluster, spy, undisturbed, cuboid_dataset, tmp_path, monkeypatch):
    def remove(actor):
        _, node_id = spy["pool"].placement[actor]
        node = next(n for n in cluster.worker_nodes if n.node_id == node_id)
        cluster.remove_node(node, allow_graceful=False)
        return node_id

    removed = _once_a_shard_is_out(monkeypatch, remove)
    summary = estimate_poses.run(
        str(cuboid_dataset), str(tmp_path), CONFIG, workers=2, limit=2, progress=False, recordings="none"
    )
    assert removed and spy["pool"].losses >= 1
    assert summary["counts"] == {"ok": 2, "error": 0, "skipped": 0}
    assert _rows(tmp_path) == undisturbed
    assert len(cluster.worker_nodes) == 1
