"""How sure an estimate is: the margin of the best scene over the best scene that places an object elsewhere.

Two hypotheses can explain the depth almost equally: a near-square box turned 90 degrees, two
boxes of similar size swapped, a box hidden or not. The filter and its refinement score many
such alternatives anyway; :class:`HypothesisArchive` keeps, for each object, the best-scoring
*distinct* places it had among everything scored, and :meth:`HypothesisArchive.margins` reads,
for each object of the estimate, the log-likelihood gap to the best scene in which that object
is somewhere else (more than ``pos_tol_m`` away, or turned more than ``rot_tol_rad`` beyond the
object's symmetries).
A small margin says "this object could as well be there"; :func:`confidence` maps it to (0, 1).
"""

from __future__ import annotations

import numpy as np

from plausible.pipeline.geometry.transforms import quat_to_matrix

POS_TOL_M = 0.02  # an object at least this far from its place in the estimate is "elsewhere" ...
ROT_TOL_RAD = np.deg2rad(15.0)  # ... or turned at least this much (modulo its symmetries)
NO_ALTERNATIVE = 50.0  # the margin reported when nothing scored placed the object elsewhere


def object_offsets(scene: np.ndarray, other: np.ndarray, symmetries: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Per-object position (m) and symmetric rotation (rad) differences between two scenes.

    Parameters
    ----------
    scene, other : (m, 7) float64
        World poses (x, y, z, qw, qx, qy, qz).
    symmetries : list of (s, 3, 3) float64
        Each object's symmetry rotations (the identity included).

    Returns
    -------
    dpos_m : (m,) float64
    drot_rad : (m,) float64
    """
    dpos = np.linalg.norm(scene[:, :3] - other[:, :3], axis=1)
    drot = np.empty(len(scene))
    for j, syms in enumerate(symmetries):
        Ra, Rb = quat_to_matrix(scene[j, 3:7]), quat_to_matrix(other[j, 3:7])
        rel = np.einsum("ji,jk,skl->sil", Ra, Rb, syms)  # Ra^T Rb S for every S
        cos = np.clip((np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
        drot[j] = float(np.min(np.arccos(cos)))
    return dpos, drot


class HypothesisArchive:
    """For each object, the best-scoring distinct places it had in the scenes scored so far.

    Object ``j``'s list holds up to ``capacity`` (place of ``j``, best log-likelihood of a
    scene with ``j`` there) pairs; two places are the same when within ``pos_tol_m`` and
    ``rot_tol_rad`` (symmetric) of each other. Keeping alternatives per object, not per scene,
    means an object's rivals are not crowded out by variations of the others.

    Parameters
    ----------
    symmetries : list of (s, 3, 3) float64
        Each object's symmetry rotations (identity included), particle order.
    capacity : int
    """

    def __init__(
        self,
        symmetries: list[np.ndarray],
        capacity: int = 12,
        pos_tol_m: float = POS_TOL_M,
        rot_tol_rad: float = ROT_TOL_RAD,
    ):
        self.symmetries = [np.asarray(s, dtype=np.float64) for s in symmetries]
        self.capacity = int(capacity)
        self.pos_tol_m, self.rot_tol_rad = float(pos_tol_m), float(rot_tol_rad)
        self.places: list[list[np.ndarray]] = [[] for _ in self.symmetries]
        self.loglik: list[list[float]] = [[] for _ in self.symmetries]

    def _same(self, j: int, a: np.ndarray, b: np.ndarray) -> bool:
        dpos, drot = object_offsets(a[None], b[None], [self.symmetries[j]])
        return bool(dpos[0] <= self.pos_tol_m and drot[0] <= self.rot_tol_rad)

    def add(self, scenes: np.ndarray, loglik: np.ndarray, per_call: int = 8) -> None:
        """Offer scored scenes (n, m, 7) with their log-likelihoods (n,); the best ``per_call`` are considered."""
        loglik = np.asarray(loglik, dtype=np.float64)
        for i in np.argsort(-loglik)[:per_call]:
            if not np.isfinite(loglik[i]):
                continue
            for j in range(len(self.symmetries)):
                self._insert(j, np.asarray(scenes[i][j], dtype=np.float64), float(loglik[i]))

    def _insert(self, j: int, place: np.ndarray, ll: float) -> None:
        places, lls = self.places[j], self.loglik[j]
        for k, kept in enumerate(places):
            if self._same(j, place, kept):
                if ll > lls[k]:
                    places[k], lls[k] = place.copy(), ll
                return
        if len(places) >= self.capacity:
            worst = int(np.argmin(lls))
            if ll <= lls[worst]:
                return
            del places[worst], lls[worst]
        places.append(place.copy())
        lls.append(ll)

    def margins(self, best: np.ndarray, best_loglik: float) -> np.ndarray:
        """(m,) float64 log-likelihood margin of ``best`` over the best scored scene that puts
        each object elsewhere (``NO_ALTERNATIVE`` when none did; never below 0)."""
        margin = np.full(len(best), NO_ALTERNATIVE)
        for j in range(len(best)):
            rivals = [ll for place, ll in zip(self.places[j], self.loglik[j]) if not self._same(j, best[j], place)]
            if rivals:
                margin[j] = best_loglik - max(rivals)
        return np.clip(margin, 0.0, NO_ALTERNATIVE)


def confidence(margin: np.ndarray) -> np.ndarray:
    """Confidence in (0, 1) of each object's place: ``1 / (1 + exp(-margin))`` (0.5 = a tie)."""
    return 1.0 / (1.0 + np.exp(-np.asarray(margin, dtype=np.float64)))
