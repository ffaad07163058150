"""The jobs' scheduler on the session's 2-CPU local Ray, with real actors: a call that kills its actor
every time fails alone after its bound and the pool recovers; calls out are bounded; a batch goes
to one actor."""

from __future__ import annotations

import os

import pytest

from plausible.jobs.common import scheduler


class Echo:
    """A test actor: gives back what it is sent, or dies with it."""

    def where(self) -> tuple[int, str]:
        import ray

        return os.getpid(), ray.get_runtime_context().get_node_id()

    def echo(self, x, die: bool = False):
        if die:
            os._exit(1)  # as a segfault would: no exception, the process is gone
        return x


@pytest.fixture
def pool(ray_local):
    remote = ray_local.remote(num_cpus=0, max_restarts=-1, max_task_retries=0)(Echo)
    p = scheduler.ActorPool(lambda: remote.remote(), 2)
    yield p
    p.close()


def test_a_call_that_kills_its_actor_fails_alone_after_its_bound(pool):
    sched = scheduler.TaskScheduler(pool, max_attempts=3)
    ((task, outcome),) = list(sched.run([[scheduler.Task("poison", "echo", (0,), {"die": True})]]))
    assert task.key == "poison" and isinstance(outcome, scheduler.LOST)
    assert task.attempts == 2 and sched.resubmitted == 2 and pool.losses == 3  # 3 attempts, 2 resubmissions
    # The pool recovers: the actors restart and rejoin, and the next calls all come back.
    back = dict((t.key, v) for t, v in sched.run([[scheduler.Task(i, "echo", (i,))] for i in range(6)]))
    assert back == {i: i for i in range(6)}
    while pool.probes:
        sched.wait(timeout_s=30.0)
    assert sorted(pool.live) == [0, 1]


def test_calls_out_stay_under_the_bound_and_a_batch_goes_to_one_actor(pool, monkeypatch):
    sched = scheduler.TaskScheduler(pool, max_in_flight=3)
    out = []
    submit = scheduler.TaskScheduler.submit

    def counting_submit(self, task):
        submit(self, task)
        out.append(len(self))

    monkeypatch.setattr(scheduler.TaskScheduler, "submit", counting_submit)
    batches = [[scheduler.Task((b, j), "echo", (10 * b + j,)) for j in range(2)] for b in range(8)]
    back = list(sched.run(batches))
    assert sorted(v for _, v in back) == sorted(10 * b + j for b in range(8) for j in range(2))
    assert len(out) == 16 and max(out) <= 3 + 1  # a batch of 2 starts while 2 are out: at most 4
    actors = {}
    for task, _ in back:
        actors.setdefault(task.key[0], set()).add(task.actor)
    assert all(len(a) == 1 for a in actors.values())  # no faults: each batch on one actor
    assert {a for s in actors.values() for a in s} == {0, 1}  # and both actors worked
