"""What one image shows the proposals: the observed points, the objects' sizes, and the optional
evidence that guides placements (the camera, the planar patches and each object's matches, the
objects' resting rotations).

Every estimator (:mod:`plausible.pipeline.pose.methods`) takes one :class:`SceneEvidence`, and the
proposal functions (:mod:`plausible.pipeline.pose.proposals`,
:func:`plausible.pipeline.pose.refinement.global_moves`) take it with a
:class:`~plausible.pipeline.pose.config.ProposalConfig` instead of a dozen arguments.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plausible.pipeline.geometry import checks
from plausible.pipeline.pose import segments


@dataclass(frozen=True)
class SceneEvidence:
    """The per-image evidence of the proposals (world frame, m).

    Attributes
    ----------
    points : (k, 3) float64
        Observed points above the support plane: where placements put objects.
    half_extents : (m, 3) float64
        Half sizes of each object instance's bounding box.
    camera_world : (3,) float64 or None
        Camera centre (a surface-aligned placement turns the visible face toward it); None: up.
    patches : segments.FacePatches or None
        Planar patches of the observed surface; None: no patch placements.
    matches : list of m ((q, 2) int64, (q,) float64), or None
        Each object's (patch, face) pairs and their likelihoods (:func:`segments.face_matches`);
        None exactly when ``patches`` is.
    rests : list of m (None or ((n, 3, 3), (n,)) float64), or None
        Each object's stable resting rotations and their probabilities (None for a box, which
        rests on its faces); None when every object is a box.
    """

    points: np.ndarray
    half_extents: np.ndarray
    camera_world: np.ndarray | None = None
    patches: segments.FacePatches | None = None
    matches: list | None = None
    rests: list | None = None

    @classmethod
    def of(
        cls,
        points_world: np.ndarray,
        half_extents: np.ndarray,
        camera_world: np.ndarray | None = None,
        patches: segments.FacePatches | None = None,
        rests: list | None = None,
        use_patches: bool = True,
    ) -> SceneEvidence:
        """The evidence of an image, its arrays checked (ValueError on a wrong shape): patches
        only when there are some and ``use_patches`` (each object then gets its matches), rests
        only when some object is not a box."""
        points = checks.points("points_world", points_world)
        half = checks.array("half_extents", half_extents, (None, 3), "half extents")
        camera = None if camera_world is None else checks.vector("camera_world", camera_world)
        patches = patches if patches is not None and len(patches) and use_patches else None
        matches = None if patches is None else [segments.face_matches(patches, h) for h in half]
        rests = rests if rests is not None and any(r is not None for r in rests) else None
        return cls(points, half, camera, patches, matches, rests)

    def matches_of(self, j: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Object ``j``'s (patch, face) matches, or None without patches."""
        return None if self.matches is None else self.matches[j]

    def rests_of(self, j: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Object ``j``'s resting rotations and probabilities, or None (its box's faces)."""
        return None if self.rests is None else self.rests[j]


def require_points(evidence: SceneEvidence) -> SceneEvidence:
    """``evidence`` itself; ValueError when it has no observed point (an estimator has nothing to place)."""
    if len(evidence.points) == 0:
        raise ValueError("no observed points above the support plane")
    return evidence
