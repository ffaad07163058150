"""Work on a pool of Ray actors that survives dead actors and lost nodes: the one scheduler of the jobs.

- :class:`ActorPool`: ``n`` actors; one that failed a task is out of the pool until a ping answers
  (its restart), and is replaced when it died for good.
- :class:`TaskScheduler`: actor calls (:class:`Task`) on a pool, a bounded number in flight
  (back-pressure); a call lost with its actor or node (:data:`LOST`) is resubmitted to a live
  actor, up to ``max_attempts`` in all, and then handed back with its exception, so that only
  its own item fails; every other call is handed back as it finishes.

The actors need a ``where()`` method giving ``(process id, Ray node id)``, restarts
(``max_restarts``) and ``max_task_retries=0``: a call whose actor died fails at once and is
resubmitted here; Ray's own retry would wait for the restart, perhaps on a node that is gone.
"""

from __future__ import annotations

import dataclasses
import logging
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

import ray
from ray.exceptions import ObjectLostError, RayActorError

log = logging.getLogger(__name__)

LOST = (RayActorError, ObjectLostError)  # a call failed by its actor or node, not by its item
MAX_ATTEMPTS = 8  # a call whose actors died this many times fails its item
WAIT_LOG_S = 60.0  # say so when nothing has come back for this long


class ActorPool:
    """``n`` actors; the ones believed dead are out of the pool until a ping answers.

    Parameters
    ----------
    make_actor : callable
        Starts one actor (with its restart options).
    n : int
    """

    def __init__(self, make_actor: Callable, n: int):
        self._make = make_actor
        self.actors = [make_actor() for _ in range(n)]
        self.placement = dict(enumerate(ray.get([a.where.remote() for a in self.actors])))  # (pid, node id)
        self.live = list(range(n))
        self.probes: dict = {}  # where() ObjectRef -> actor index
        self.losses = 0  # tasks failed by a dead actor
        self._next = 0

    def take(self, k: int) -> list[int]:
        """``k`` live actors (fewer when fewer live), the next ones in turn."""
        if not self.live:
            return []
        k = min(k, len(self.live))
        start = self._next % len(self.live)
        self._next += k
        return [self.live[(start + j) % len(self.live)] for j in range(k)]

    def lost(self, i: int) -> None:
        """Actor ``i`` failed a task: out of the pool, pinged until its restart answers."""
        self.losses += 1
        if i in self.live:
            self.live.remove(i)
            log.warning("actor %d lost; its work goes to the %d others", i, len(self.live))
            self.probes[self.actors[i].where.remote()] = i

    def answered(self, ref) -> None:
        """A probe came back: the actor rejoins, or is replaced when it died for good."""
        i = self.probes.pop(ref)
        try:
            self.placement[i] = ray.get(ref)
        except RayActorError:
            self.actors[i] = self._make()
            self.probes[self.actors[i].where.remote()] = i
            return
        if i not in self.live:
            self.live.append(i)
            log.info("actor %d back; %d in the pool", i, len(self.live))

    def close(self) -> None:
        """Stop every actor."""
        for a in self.actors:
            ray.kill(a)


def get_all(refs: list) -> list:
    """``ray.get`` of several refs at once; a failed task's exception is returned in its place."""
    try:
        return ray.get(refs)
    except Exception:
        out = []
        for ref in refs:  # only on failure: find which ones raised
            try:
                out.append(ray.get(ref))
            except Exception as e:
                out.append(e)
        return out


@dataclass
class Task:
    """One actor call, ``actor.<method>(*args, **kwargs)``.

    Attributes
    ----------
    key : object
        The caller's name for the call (handed back with its outcome).
    method : str
    args : tuple
    kwargs : dict
    actor : int or None
        The pool index it goes to (None: the least loaded live actor); a lost call goes to another.
    attempts : int
        How many times it was lost with its actor or node.
    """

    key: object
    method: str
    args: tuple = ()
    kwargs: dict = field(default_factory=dict)
    actor: int | None = None
    attempts: int = 0


class TaskScheduler:
    """Calls on the actors of ``pool``: at most ``max_in_flight`` out (None: no bound), a call lost
    with its actor or node resubmitted to a live actor until ``max_attempts`` losses.

    Parameters
    ----------
    pool : ActorPool
    max_in_flight : int or None
        Calls out at once that :meth:`run` keeps to (a batch is never split; :meth:`submit` is not held).
    max_attempts : int
    """

    def __init__(self, pool: ActorPool, max_in_flight: int | None = None, max_attempts: int = MAX_ATTEMPTS):
        self.pool, self.max_attempts = pool, max_attempts
        self.max_in_flight = None if max_in_flight is None else max(1, int(max_in_flight))
        self.pending: dict = {}  # ObjectRef -> Task
        self.orphans: list[Task] = []  # calls waiting for a live actor
        self.resubmitted = 0  # calls lost with their actor or node and submitted again

    def __len__(self) -> int:
        """Calls out: submitted, or waiting for a live actor."""
        return len(self.pending) + len(self.orphans)

    def room(self) -> bool:
        """Whether another call may go out under ``max_in_flight``."""
        return self.max_in_flight is None or len(self) < self.max_in_flight

    def least_loaded(self) -> int | None:
        """The live actor with the fewest calls out (the lowest index of those); None when none is live."""
        if not self.pool.live:
            return None
        load = Counter(t.actor for t in self.pending.values())
        return min(self.pool.live, key=lambda i: (load[i], i))

    def submit(self, task: Task) -> None:
        """Send ``task`` to its actor when that one is live, else to the least loaded live actor;
        it waits for one when none is."""
        if task.actor is None or task.actor not in self.pool.live:
            task.actor = self.least_loaded()
            if task.actor is None:
                self.orphans.append(task)
                return
        ref = getattr(self.pool.actors[task.actor], task.method).remote(*task.args, **task.kwargs)
        self.pending[ref] = task

    def refs(self) -> list:
        """What to ``ray.wait`` on: the calls out and the pool's probes."""
        return list(self.pending) + list(self.pool.probes)

    def take(self, ready: set) -> list[tuple[Task, object]]:
        """Handle the refs of :meth:`refs` that ``ray.wait`` found ready: probes let actors rejoin,
        lost calls are resubmitted, and the finished calls come back as ``(task, value or exception)``."""
        for ref in [r for r in self.pool.probes if r in ready]:
            self.pool.answered(ref)
        mine = [r for r in ready if r in self.pending]
        finished = []
        for ref, outcome in zip(mine, get_all(mine)):
            task = self.pending.pop(ref)
            if isinstance(outcome, LOST):
                self.pool.lost(task.actor)
                if task.attempts + 1 < self.max_attempts:
                    self.resubmitted += 1
                    self.submit(dataclasses.replace(task, actor=None, attempts=task.attempts + 1))
                    continue
            finished.append((task, outcome))
        if self.orphans and self.pool.live:
            orphans, self.orphans = self.orphans, []
            for task in orphans:
                self.submit(task)
        return finished

    def wait(self, timeout_s: float = WAIT_LOG_S) -> list[tuple[Task, object]]:
        """Block until something comes back (at most ``timeout_s``); the calls that finished
        (none when only a probe answered or the calls back were resubmitted)."""
        waitable = self.refs()
        if not waitable:
            return []
        ready, _ = ray.wait(waitable, num_returns=1, timeout=timeout_s)
        if not ready:
            log.warning("nothing back for %.0f s (%d calls out, %d actors live)", timeout_s, len(self),
                        len(self.pool.live))  # fmt: skip
            return []
        ready, _ = ray.wait(waitable, num_returns=len(waitable), timeout=0)
        return self.take(set(ready))

    def run(self, batches: Iterable[list[Task]]) -> Iterator[tuple[Task, object]]:
        """Every call's ``(task, value or exception)`` as it finishes, until none is out.

        A batch's calls go together to the least loaded live actor (those without an actor of
        their own); batches are drawn while there is room. Calls the caller submits meanwhile
        (a follow-up of a finished one) are waited on as well.
        """
        batches = iter(batches)
        more = True
        while True:
            while more and self.room():
                batch = next(batches, None)
                if batch is None:
                    more = False
                    break
                actor = self.least_loaded()
                for task in batch:
                    self.submit(task if task.actor is not None else dataclasses.replace(task, actor=actor))
            if not len(self):
                if more:
                    continue
                return
            yield from self.wait()
