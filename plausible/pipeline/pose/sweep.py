"""Object-wise sweeps: each object in turn searched for alone, the rest of the scene held.

After the refinement the estimate is most often wrong in one object (or a few): placed on an
unlisted object, on the wrong face, or turned a quarter. A global move of that object alone
rarely scores better at once, because the moved object is only roughly where it belongs; so a
sweep polishes its best global moves before it compares them. For each object, worst
explained first (the share of its box's top and sides that observed points cover), a sweep

1. scores the object's global moves, the rest held: re-placements on the observed points the
   other objects leave unexplained, quarter turns, tip-overs onto neighbouring faces, its
   best-matching patches and its fitted hypotheses (:func:`object_candidates`);
2. keeps the ``sweep_keep`` best, distinct ones, and polishes each by a pattern search over
   that object's pose alone (:func:`plausible.pipeline.pose.refinement.local_moves` of one
   object), ``sweep_polish`` rounds with the steps halved when a round gains nothing;
3. takes the best polished scene when it beats the estimate.

The sweep is a state machine like the filter: :meth:`ObjectSweep.proposals` gives the scenes to
project and score, :meth:`ObjectSweep.update` takes their scores.
"""

from __future__ import annotations

import numpy as np

from plausible.pipeline import seeding
from plausible.pipeline.pose import refinement
from plausible.pipeline.pose.config import FilterConfig
from plausible.pipeline.pose.evidence import SceneEvidence
from plausible.pipeline.seeding import Stream


def object_candidates(
    state: np.ndarray, j: int, evidence: SceneEvidence, rng: np.random.Generator, config: FilterConfig, hyps=None
) -> np.ndarray:
    """Scenes (c, m, 7) that move object ``j`` of ``state`` (m, 7): its refinement moves
    (:func:`plausible.pipeline.pose.refinement.object_moves`, twice the placements), its exchange
    of places with each other object (:func:`plausible.pipeline.pose.refinement.take_place`) and,
    with ``hyps`` (:class:`plausible.pipeline.pose.hypotheses.Hypotheses`), each of its hypotheses."""
    from dataclasses import replace

    from plausible.pipeline.pose.hypotheses import hypothesis_moves

    wide = replace(config, refine_placements=2 * config.refine_placements)
    out = refinement.object_moves(state, j, evidence, rng, wide)
    out += [refinement.exchange(state, evidence.half_extents, [j, k]) for k in range(len(state)) if k != j]
    if hyps is not None:
        out += list(hypothesis_moves(state, hyps, [j]))
    return np.array(out)


def explained_order(state: np.ndarray, evidence: SceneEvidence, tol_m: float) -> list[int]:
    """Object indices, worst explained first: by the observed points within ``tol_m`` of each
    object's box per square metre of its box's top and sides (a box the depth does not show
    where it is placed comes first)."""
    from plausible.pipeline.pose import proposals

    half = evidence.half_extents
    density = []
    for j in range(len(state)):
        near = proposals.explained(evidence.points, state[j : j + 1], half[j : j + 1], tol_m)
        hx, hy, hz = 2.0 * half[j]
        area = hx * hy + 2.0 * hz * (hx + hy)
        density.append(np.count_nonzero(near) / area)
    return [int(j) for j in np.argsort(density, kind="stable")]


class ObjectSweep:
    """One sweep over the objects of an estimate (see the module's docstring).

    Parameters
    ----------
    state : (m, 7) float64
        The estimate the sweep starts from (world frame, m).
    loglik : float
        Its log-likelihood.
    evidence, config
        The filter's (``sweep_keep``, ``sweep_polish``, ``refine_step_m``, ``refine_step_rad``).
    seed : numpy.random.SeedSequence
        The image's seed (object ``j``'s draws come from stream ``(SWEEP, j, index)``).
    hyps : Hypotheses, optional
    index : int
        Which sweep of the image this is.
    """

    def __init__(self, state, loglik, evidence: SceneEvidence, config: FilterConfig, seed, hyps=None, index=0):
        self.index = int(index)
        self.state, self.loglik = np.array(state, dtype=np.float64), float(loglik)
        self.evidence, self.config, self.seed, self.hyps = evidence, config, seed, hyps
        self.order = explained_order(self.state, evidence, config.explain_tol_m)
        self._k = 0  # position in the order
        self._seeds: np.ndarray | None = None  # (s, m, 7) the candidates being polished ...
        self._seed_ll: np.ndarray | None = None  # ... and their scores
        self._round = 0
        self._counts: list[int] = []  # polishing candidates per seed, in proposals' order
        self._steps = (config.refine_step_m, config.refine_step_rad)

    @property
    def done(self) -> bool:
        """True once every object has been swept."""
        return self._k >= len(self.order)

    @property
    def object(self) -> int:
        """The object being swept."""
        return self.order[self._k]

    def proposals(self) -> np.ndarray:
        """Scenes (c, m, 7) to score: the object's global candidates, then its polishing rounds."""
        j = self.object
        if self._seeds is None:
            rng = seeding.stream(self.seed, Stream.SWEEP, j, self.index)
            return object_candidates(self.state, j, self.evidence, rng, self.config, self.hyps)
        moves = [self._polish_moves(s) for s in self._seeds]
        self._counts = [len(x) for x in moves]
        return np.concatenate(moves)

    def _polish_moves(self, seed_state: np.ndarray) -> np.ndarray:
        """The pattern-search neighbours of a candidate: each object it moved from the sweep's
        scene (the swept one, and the other of an exchange) moved or turned by the current steps."""
        moved = np.flatnonzero(np.any(np.abs(seed_state - self.state) > 1e-6, axis=1))
        return refinement.local_moves(seed_state, *self._steps, objects=list(moved) or [self.object])

    def update(self, states: np.ndarray, loglik: np.ndarray) -> None:
        """Take the scores of :meth:`proposals`' scenes (projected ``states`` (c, m, 7), ``loglik`` (c,))."""
        states, loglik = np.asarray(states, dtype=np.float64), np.asarray(loglik, dtype=np.float64)
        if self._seeds is None:
            keep = _distinct_best(states, loglik, self.object, self.config.sweep_keep)
            self._seeds, self._seed_ll = states[keep], loglik[keep]
            self._round = 0
            self._steps = (self.config.refine_step_m, self.config.refine_step_rad)
        else:
            gained = False
            start = 0
            for s in range(len(self._seeds)):
                n = self._counts[s]
                k = start + int(np.argmax(loglik[start : start + n]))
                start += n
                if loglik[k] > self._seed_ll[s]:
                    self._seeds[s], self._seed_ll[s], gained = states[k], loglik[k], True
            self._round += 1
            if not gained:
                self._steps = (self._steps[0] / 2, self._steps[1] / 2)
        if self._round >= self.config.sweep_polish or len(self._seeds) == 0:
            self._finish_object()

    def _finish_object(self) -> None:
        if len(self._seed_ll):
            b = int(np.argmax(self._seed_ll))
            if self._seed_ll[b] > self.loglik:
                self.state, self.loglik = self._seeds[b].copy(), float(self._seed_ll[b])
        self._seeds, self._seed_ll = None, None
        self._k += 1


def _distinct_best(states: np.ndarray, loglik: np.ndarray, j: int, keep: int) -> np.ndarray:
    """Indices of the ``keep`` best-scoring scenes whose object ``j`` is at least 1 cm or 0.2 rad
    from every better one kept."""
    from plausible.pipeline.geometry.transforms import geodesic_angle, quat_to_matrix

    out: list[int] = []
    for k in np.argsort(-loglik, kind="stable"):
        if not np.isfinite(loglik[k]):
            break
        far = all(
            np.linalg.norm(states[k, j, :3] - states[i, j, :3]) > 0.01
            or geodesic_angle(quat_to_matrix(states[k, j, 3:7]), quat_to_matrix(states[i, j, 3:7])) > 0.2
            for i in out
        )
        if far:
            out.append(int(k))
        if len(out) >= keep:
            break
    return np.array(out, dtype=int)
