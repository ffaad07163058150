"""Faults on a simulated multi-node Ray cluster (``ray.cluster_utils.Cluster``: a head without CPUs,
two 2-CPU worker nodes): an actor killed mid-run and a node removed mid-run cost time, not
images nor annotations, and give the estimate rows, or the catalogue rows and files, of an
undisturbed run."""

from __future__ import annotations

import os
import signal

import pytest

from plausible.datasets import catalogue_io, results_io
from plausible.jobs.catalogue import job as build_catalogue
from plausible.jobs.common import scheduler
from plausible.jobs.common.session import start_ray
from plausible.jobs.estimate import job as estimate_poses
from plausible.jobs.estimate import ray_driver
from plausible.jobs.generate.strokes import StrokeGeneratorConfig, generate
from plausible.schemas import catalogue as CS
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
    made_by = ((scheduler.ActorPool, "pool"), (ray_driver.RayDriver, "driver"), (scheduler.TaskScheduler, "scheduler"))
    for cls, name in made_by:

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
    killed = _once_a_shard_is_out(monkeypatch, _kill(spy))
    summary = estimate_poses.run(
        str(cuboid_dataset), str(tmp_path), CONFIG, workers=2, limit=2, progress=False, recordings="none"
    )
    assert killed and spy["pool"].losses >= 1  # the fault happened and a shard was resubmitted
    assert summary["counts"] == {"ok": 2, "error": 0, "skipped": 0}
    assert _rows(tmp_path) == undisturbed


def _kill(spy):
    """SIGKILL an actor of the run's pool (its index): as a crash or the OOM killer would."""

    def kill(actor):
        pid, _ = spy["pool"].placement[actor]
        os.kill(pid, signal.SIGKILL)
        return pid

    return kill


def _remove_node(spy, cluster):
    """Remove the node of an actor of the run's pool (its index) at once, its other actors with it,
    after adding a node if an earlier test left one only (the actors restart on the other)."""
    while len(cluster.worker_nodes) < 2:
        cluster.add_node(num_cpus=2)
        cluster.wait_for_nodes()

    def remove(actor):
        _, node_id = spy["pool"].placement[actor]
        node = next(n for n in cluster.worker_nodes if n.node_id == node_id)
        cluster.remove_node(node, allow_graceful=False)
        return node_id

    return remove


def test_a_node_removed_mid_run_costs_no_image(cluster, spy, undisturbed, cuboid_dataset, tmp_path, monkeypatch):
    removed = _once_a_shard_is_out(monkeypatch, _remove_node(spy, cluster))
    summary = estimate_poses.run(
        str(cuboid_dataset), str(tmp_path), CONFIG, workers=2, limit=2, progress=False, recordings="none"
    )
    assert removed and spy["pool"].losses >= 1
    assert summary["counts"] == {"ok": 2, "error": 0, "skipped": 0}
    assert _rows(tmp_path) == undisturbed
    assert len(cluster.worker_nodes) == 1


# --------------------------------------------------------------------------- the catalogue job
@pytest.fixture(scope="module")
def stroke_dataset(tmp_path_factory):
    """4 generated annotations of boxes and cylinders, 2 per image (320x240)."""
    root = generate(
        tmp_path_factory.mktemp("data") / "strokes_faults",
        StrokeGeneratorConfig(
            annotations=4, kinds=("box", "cylinder"), objects_per_scene=(2, 2), width=320, height=240,
            min_pixels=150, seed=3,
        ),
        progress=False,
    )  # fmt: skip
    return root


def _catalogue(out) -> tuple[list[dict], dict[str, bytes], list[str]]:
    """The catalogue's rows (less their wall times), its PLY files' bytes and its recordings' names."""
    cat = catalogue_io.catalogue_dir(out)
    rows = catalogue_io.load_catalogue(catalogue_io.catalogue_path(out))
    rows = [{k: v for k, v in r.items() if k != CS.WALL_TIME_S} for r in rows]
    plys = {
        p.relative_to(cat).as_posix(): p.read_bytes() for d in ("points", "meshes") for p in (cat / d).glob("*.ply")
    }
    assert not catalogue_io.journal_path(out).exists()  # the run ended: its rows are all in catalogue.parquet
    return rows, plys, sorted(p.name for p in (cat / "recordings").glob("*.rrd"))


@pytest.fixture(scope="module")
def catalogue_undisturbed(cluster, stroke_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("catalogue_undisturbed")
    summary = build_catalogue.run(str(stroke_dataset), str(out), workers=2, progress=False)
    assert summary["counts"]["annotations"] == summary["counts"]["ok"] == 4
    rows, plys, recordings = _catalogue(out)
    assert len(plys) == 8 and len(recordings) == 2
    return rows, plys, recordings


def _once_an_annotation_is_out(monkeypatch, fault) -> list:
    """Apply ``fault(actor index)`` once, right after the first annotation is submitted, to its actor
    (the rest of its image goes to the same actor); returns what ``fault`` returned."""
    done = []
    submit = scheduler.TaskScheduler.submit

    def submit_then_fault(self, task):
        submit(self, task)
        if not done and task.method == "process" and task.actor is not None:
            done.append(fault(task.actor))

    monkeypatch.setattr(scheduler.TaskScheduler, "submit", submit_then_fault)
    return done


def test_a_catalogue_actor_killed_mid_run_costs_no_annotation(
    cluster, spy, catalogue_undisturbed, stroke_dataset, tmp_path, monkeypatch
):
    killed = _once_an_annotation_is_out(monkeypatch, _kill(spy))
    summary = build_catalogue.run(str(stroke_dataset), str(tmp_path), workers=2, progress=False)
    assert killed and spy["scheduler"].resubmitted >= 1  # the fault happened and a call was resubmitted
    assert summary["counts"]["ok"] == 4 and summary["counts"]["failed"] == 0
    assert _catalogue(tmp_path) == catalogue_undisturbed


def test_a_node_removed_mid_catalogue_run_costs_no_annotation(
    cluster, spy, catalogue_undisturbed, stroke_dataset, tmp_path, monkeypatch
):
    removed = _once_an_annotation_is_out(monkeypatch, _remove_node(spy, cluster))
    summary = build_catalogue.run(str(stroke_dataset), str(tmp_path), workers=2, progress=False)
    assert removed and spy["scheduler"].resubmitted >= 1
    assert summary["counts"]["ok"] == 4 and summary["counts"]["failed"] == 0
    assert _catalogue(tmp_path) == catalogue_undisturbed
    assert len(cluster.worker_nodes) == 1
