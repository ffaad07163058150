"""The ICP baseline: register box models one by one to the observed points above the support plane."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from plausible.pipeline import seeding
from plausible.pipeline.geometry import box_faces
from plausible.pipeline.geometry.transforms import matrix_to_quat
from plausible.pipeline.pose.evidence import SceneEvidence, require_points
from plausible.pipeline.pose.initialization import world_aabb_half_extents
from plausible.pipeline.pose.proposals import explained
from plausible.pipeline.pose.scores import ShardResult
from plausible.pipeline.pose.search import StagedSearch
from plausible.pipeline.seeding import Stream

_UP_AXES = box_faces.face_down_rotations(("-z", "+x", "-y"))  # body z, x or y up (the other faces: symmetric)


def box_surface_points(half_extents: np.ndarray, spacing_m: float = 0.008) -> tuple[np.ndarray, np.ndarray]:
    """Points (k, 3) on a centred box's surface, about ``spacing_m`` apart, with outward normals (k, 3)."""
    pts, nrm = [], []
    h = np.asarray(half_extents, dtype=np.float64)
    for axis in range(3):
        a, b = [i for i in range(3) if i != axis]
        ua = np.linspace(-h[a], h[a], max(2, int(np.ceil(2 * h[a] / spacing_m)) + 1))
        ub = np.linspace(-h[b], h[b], max(2, int(np.ceil(2 * h[b] / spacing_m)) + 1))
        ga, gb = np.meshgrid(ua, ub, indexing="ij")
        for sign in (-1.0, 1.0):
            p = np.zeros((ga.size, 3))
            p[:, a], p[:, b], p[:, axis] = ga.ravel(), gb.ravel(), sign * h[axis]
            n = np.zeros_like(p)
            n[:, axis] = sign
            pts.append(p), nrm.append(n)
    return np.concatenate(pts), np.concatenate(nrm)


def kabsch(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (3, 3) and translation (3,) minimising ``|R src + t - dst|^2`` over point pairs (k, 3)."""
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    U, _, Vt = np.linalg.svd((src - cs).T @ (dst - cd))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, cd - R @ cs


def icp_box(
    points: np.ndarray,
    tree: cKDTree,
    half_extents: np.ndarray,
    R0: np.ndarray,
    t0: np.ndarray,
    camera_world: np.ndarray,
    iterations: int = 25,
    max_dist_m: float = 0.03,
    inlier_m: float = 0.006,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Point-to-point ICP of a box's camera-facing surface to observed points.

    Returns
    -------
    R : (3, 3), t : (3,)
        The registered pose (world).
    score : float
        Inlier model points (within ``inlier_m``) minus a penalty for model points with no
        observed point near them: higher is better.
    """
    model, normals = box_surface_points(half_extents)
    R, t = R0.copy(), t0.copy()
    score = -np.inf
    for _ in range(iterations):
        world = model @ R.T + t
        facing = np.einsum("ij,ij->i", normals @ R.T, camera_world - world) > 0
        src = world[facing]
        dist, idx = tree.query(src, distance_upper_bound=max_dist_m)
        ok = np.isfinite(dist)
        if ok.sum() < 6:
            return R, t, -np.inf
        dR, dt = kabsch(src[ok], points[idx[ok]])
        R, t = dR @ R, dR @ t + dt
        # stay above the table
        lowest = (model @ R.T + t)[:, 2].min()
        if lowest < 0:
            t[2] -= lowest
        score = float(np.count_nonzero(dist < inlier_m) - 0.5 * np.count_nonzero(~ok))
    return R, t, score


def register_boxes(
    points: np.ndarray,
    half_extents: np.ndarray,
    camera_world: np.ndarray,
    rng: np.random.Generator,
    n_seeds: int = 6,
    yaws: int = 4,
) -> np.ndarray:
    """Greedy registration: the largest box first, each to the points the earlier ones leave.

    Each box tries ``n_seeds`` starting centres (random remaining points) x ``yaws`` yaw
    angles x 3 up axes; the best-scoring ICP result is kept and its points removed.

    Parameters
    ----------
    points : (k, 3) float64
        Observed points above the support plane (world, m).
    half_extents : (m, 3) float64
    camera_world : (3,) float64
        Camera centre in the world frame (which faces are visible).
    rng : numpy.random.Generator

    Returns
    -------
    (m, 7) float64
        World poses (x, y, z, qw, qx, qy, qz).
    """
    half = np.asarray(half_extents, dtype=np.float64)
    out = np.zeros((len(half), 7))
    out[:, 3] = 1.0
    remaining = np.ones(len(points), bool)
    for j in np.argsort(-np.prod(half, axis=1)):
        pts = points[remaining] if remaining.sum() >= 10 else points
        tree = cKDTree(pts)
        best = (-np.inf, None, None)
        for _ in range(n_seeds):
            seed = pts[rng.integers(0, len(pts))]
            for k in range(yaws):
                yaw = np.pi / 2 * k / yaws * 2 + rng.uniform(-0.1, 0.1)
                c, s = np.cos(yaw), np.sin(yaw)
                Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
                for up in _UP_AXES:
                    R0 = Rz @ up
                    aabb = world_aabb_half_extents(half[j], R0)
                    t0 = np.array([seed[0], seed[1], max(seed[2] - aabb[2], aabb[2])])
                    R, t, score = icp_box(pts, tree, half[j], R0, t0, camera_world)
                    if score > best[0]:
                        best = (score, R, t)
        if best[1] is None:
            out[j, :3] = pts.mean(axis=0)
            continue
        out[j, :3], out[j, 3:] = best[2], matrix_to_quat(best[1])
        remaining &= ~explained(points, out[j : j + 1], half[j : j + 1], 0.01)
    return out


class Registration:
    """ICP's one stage (phase ``registration``): the greedy registration of :func:`register_boxes`,
    scored once.

    Parameters
    ----------
    hypothesis : (m, 7) float64
        The registered scene (world, m).
    """

    name = "registration"
    text = "registration"
    sigmas = (0.0, 0.0)

    def __init__(self, hypothesis: np.ndarray):
        self.hypothesis = hypothesis
        self.done = False

    def begin(self, search) -> None:
        """Nothing to start from: the registration is made."""

    def proposals(self) -> np.ndarray:
        """(1, m, 7): the registration."""
        return self.hypothesis[None].copy()

    def move_request(self) -> None:
        """No MH moves."""
        return None

    def update(self, scores: ShardResult) -> None:
        """One scoring round: done."""
        self.done = True


class RegistrationEstimator(StagedSearch):
    """The ICP baseline as an :class:`plausible.pipeline.pose.estimator.Estimator`: one hypothesis
    (the greedy registration of :func:`register_boxes`), scored once, no physics, no refinement.

    Parameters
    ----------
    evidence : SceneEvidence
        The observed points above the support plane, the objects' sizes and the camera centre (world,
        m); ValueError without points or camera.
    seed : numpy.random.SeedSequence
        The image's seed; the registration draws from its :attr:`Stream.ICP` sub-stream.
    """

    def __init__(self, evidence: SceneEvidence, seed: np.random.SeedSequence):
        require_points(evidence)
        if evidence.camera_world is None:
            raise ValueError("the ICP registration needs the camera centre (camera_world)")
        rng = seeding.stream(seed, Stream.ICP)
        hypothesis = register_boxes(evidence.points, evidence.half_extents, evidence.camera_world, rng)
        super().__init__([Registration(hypothesis)], len(hypothesis), target_ess=0.5)
