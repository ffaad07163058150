"""Object-wise sweeps: each object in turn searched for alone, the rest of the scene held.

After the refinement the estimate is most often wrong in one object (or a few): placed on an
unlisted object, on the wrong face, or turned a quarter. A global move of that object alone
rarely scores better at once, because the moved object is only roughly where it belongs; so a
sweep polishes its best global moves before it compares them. For each object, worst
explained first (the share of its box's top and sides that observed points cover), a sweep

1. scores the object's global moves, the rest held: re-placements on the observed points the
   other objects leave unexplained, quarter turns, tip-overs onto neighbouring faces, its
   best-matching patches and its fitted hypotheses (:meth:`ObjectSweep._candidates`);
2. keeps the ``SweepConfig.keep`` best, distinct ones no more than ``SweepConfig.polish_margin``
   below the estimate (none: the object is done), and polishes each by a pattern search over
   the poses of the objects it moved (:class:`plausible.pipeline.pose.search.PatternSearch`),
   ``SweepConfig.polish.rounds`` rounds with the steps halved when a round gains nothing;
3. takes the best polished scene when it beats the estimate.

The sweep is a stage of the search (:mod:`plausible.pipeline.pose.search`, phase ``sweep``):
:meth:`ObjectSweep.proposals` gives the scenes to project and score, :meth:`ObjectSweep.update`
takes their scores; the polishing is the search's one :class:`~plausible.pipeline.pose.search.PatternSearch`.
"""

from __future__ import annotations

import numpy as np

from plausible.pipeline import seeding
from plausible.pipeline.pose import refinement
from plausible.pipeline.pose.config import ProposalConfig, SweepConfig
from plausible.pipeline.pose.evidence import SceneEvidence
from plausible.pipeline.pose.scores import ShardResult
from plausible.pipeline.pose.search import PatternSearch
from plausible.pipeline.seeding import Stream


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
    """One sweep over the objects of an estimate (see the module's docstring): a stage of the search
    (:class:`plausible.pipeline.pose.search.Stage`), phase ``sweep``.

    Parameters
    ----------
    evidence : SceneEvidence
    config : SweepConfig
    proposals : ProposalConfig
        How its re-placements draw (and ``explain_tol_m``, for the order).
    seed : numpy.random.SeedSequence
        The image's seed (object ``j``'s draws come from stream ``(SWEEP, j, index)``).
    hyps : Hypotheses, optional
        Keyword: each swept object is also tried at each of its fitted poses.
    index : int
        Keyword: which sweep of the image this is (default 0).
    objects : list of int, optional
        Keyword: the objects to sweep, in that order; default all, worst explained first
        (:func:`explained_order`).
    hold : bool
        Keyword: whether each proposal's unmoved objects are held still (``FilterConfig.hold_unmoved``).
    """

    name = "sweep"
    text = "object-wise sweep"  # what the phase log says
    sigmas = (0.0, 0.0)

    def __init__(self, evidence: SceneEvidence, config: SweepConfig, proposals: ProposalConfig, seed, **options):
        unknown = sorted(set(options) - {"hyps", "index", "objects", "hold"})
        if unknown:
            raise TypeError(f"ObjectSweep: unknown options {unknown}")
        self.evidence, self.config, self.proposal_config, self.seed = evidence, config, proposals, seed
        self.hyps = options.get("hyps")
        self.index, self.hold = int(options.get("index", 0)), bool(options.get("hold", False))
        objects = options.get("objects")
        self._objects = None if objects is None else [int(j) for j in objects]
        self.start(np.zeros((0, 7)), -np.inf)

    def begin(self, search) -> None:
        """Sweep from ``search``'s best scene."""
        self.start(search.best_state, search.best_loglik)

    def start(self, state: np.ndarray, loglik: float) -> None:
        """Sweep from ``state`` (m, 7) of log-likelihood ``loglik``."""
        self.state, self.loglik = np.array(state, dtype=np.float64), float(loglik)
        if self._objects is not None:
            self.order = list(self._objects)
        else:
            self.order = explained_order(self.state, self.evidence, self.proposal_config.explain_tol_m)
        self._k = 0  # position in the order
        self._polish: PatternSearch | None = None  # the object's best candidates being polished
        self._n = 0  # proposals of the round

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
        if self._polish is None:
            j = self.object
            cands = self._candidates(j, seeding.stream(self.seed, Stream.SWEEP, j, self.index))
        else:
            cands = self._polish.proposals()
        self._n = len(cands)
        return cands

    def _candidates(self, j: int, rng: np.random.Generator) -> np.ndarray:
        """Scenes (c, m, 7) that move object ``j`` of the sweep's scene: its refinement moves
        (:func:`plausible.pipeline.pose.refinement.object_moves`, ``SweepConfig.placements``
        re-placements), its exchange of places with each other object
        (:func:`plausible.pipeline.pose.refinement.take_place`) and each of its hypotheses."""
        from plausible.pipeline.pose.hypotheses import hypothesis_moves

        state, half = self.state, self.evidence.half_extents
        out = refinement.object_moves(state, j, self.evidence, rng, self.proposal_config, self.config.placements)
        out += [refinement.exchange(state, half, [j, k]) for k in range(len(state)) if k != j]
        if self.hyps is not None:
            out += list(hypothesis_moves(state, self.hyps, [j]))
        return np.array(out)

    def _polished_objects(self, candidate: np.ndarray) -> list[int]:
        """The objects a candidate moved from the sweep's scene (the swept one, and the other of an
        exchange): the ones its polishing moves."""
        moved = np.flatnonzero(np.any(np.abs(candidate - self.state) > 1e-6, axis=1))
        return [int(j) for j in moved] or [self.object]

    def move_request(self) -> dict | None:
        """With ``hold``: each proposal's ``bases``, the sweep's scene; else None."""
        return {"bases": np.repeat(self.state[None], self._n, axis=0)} if self.hold else None

    def update(self, scores: ShardResult) -> None:
        """Take the scores of :meth:`proposals`' scenes (their projected ``best_states``, ``best_loglik``)."""
        if self._polish is None:
            states = np.asarray(scores.best_states, dtype=np.float64)
            loglik = np.asarray(scores.best_loglik, dtype=np.float64)
            keep = _distinct_best(states, loglik, self.object, self.config.keep)
            keep = keep[loglik[keep] >= self.loglik - self.config.polish_margin]
            self._polish = PatternSearch(self.config.polish, objects=self._polished_objects)
            self._polish.start(states[keep], loglik[keep])
        else:
            self._polish.update(scores)
        if self._polish.done:
            self._finish_object()

    def _finish_object(self) -> None:
        """Keep the best polished scene when it beats the sweep's; go on to the next object."""
        if len(self._polish.loglik):
            b = int(np.argmax(self._polish.loglik))
            if self._polish.loglik[b] > self.loglik:
                self.state, self.loglik = self._polish.scenes[b].copy(), float(self._polish.loglik[b])
        self._polish = None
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
