"""Pose hypotheses for any mesh from the segments of what stands on the table.

The observed points over the table are cut into segments (connected at ``link_m``); each
object model is fitted to each segment it could be part of, from each of its resting
orientations (its stable poses, or a box's and a cylinder's faces) times a grid of turns about
the vertical, by a planar ICP (x, y and yaw; the object stands on the table), and each fitted
pose is scored against the observed depth image: the model's camera-facing surface points
that land on the observed surface count for it, the ones in the free space in front of the
observed surface against it (they would hide what the camera sees). The best few poses per
model, over all segments, are the hypotheses particles draw their objects from
(:func:`seed_scenes`), so that a model is tried where the depth shows something of its shape
and size, and a segment no model fits (an unlisted object) is left alone.

Frames: world z up, the support plane at z = 0; states are (x, y, z, qw, qx, qy, qz) in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from plausible.pipeline.geometry import box_faces, camera
from plausible.pipeline.geometry.sampling import sample_surface_with_faces
from plausible.pipeline.geometry.transforms import matrix_to_quat


@dataclass(frozen=True)
class HypothesisConfig:
    """How hypotheses are made (defaults commented)."""

    voxel_m: float = 0.005  # the observed points are thinned to one per 5 mm voxel
    link_m: float = 0.012  # points closer than this belong to one segment
    min_segment_points: int = 25  # smaller segments (after thinning) are noise
    model_points: int = 1200  # surface samples per model
    yaw_steps: int = 8  # turns about the vertical tried per resting orientation
    max_rests: int = 10  # resting orientations tried per model (the most probable) ...
    min_rest_prob: float = 0.005  # ... down to this probability
    height_tol_m: float = 0.03  # where the segment's top near a start is farther than this from the rest's top ...
    height_tol_share: float = 0.35  # ... and than this share of its height, the model cannot stand there that way
    one_sided_height: bool = False  # True: only a segment lower than the rest's top is refused (a taller one
    #                                 may have something on top of the model: the support tree's setting)
    icp_iterations: int = 6
    icp_trim_m: tuple = (0.04, 0.025, 0.015)  # correspondence cut-off, tightened over the iterations
    agree_m: float = 0.01  # a model point within this of the observed depth lands on the surface
    free_space_m: float = 0.02  # one this far in front of the nearest reading around it is in the free space
    edge_px: int = 5  # "around it": within this many pixels (a silhouette's edge may be off by as much)
    free_space_weight: float = 1.0  # a point in free space costs this many landed points
    keep_per_segment: int = 2  # hypotheses kept per model and segment, and ...
    keep_per_model: int = 8  # ... per model over all segments, ...
    distinct_m: float = 0.02  # ... at least this far apart (or distinct_rad turned)
    distinct_rad: float = 0.35
    min_score_share: float = 0.25  # ... scoring at least this share of the model's best


@dataclass(frozen=True)
class DepthEvidence:
    """The observed depth image and where it was seen from.

    Attributes
    ----------
    depth_m : (h, w) float32, 0 = no reading
    intrinsics : camera.Intrinsics
    T_cam_world : (4, 4) float64
    """

    depth_m: np.ndarray
    intrinsics: camera.Intrinsics
    T_cam_world: np.ndarray
    near_m: np.ndarray | None = None  # (h, w): the nearest reading within edge_px (see :meth:`of`)

    @classmethod
    def of(cls, depth_m: np.ndarray, intrinsics: camera.Intrinsics, T_cam_world: np.ndarray, edge_px: int = 3):
        """The evidence with its nearest-reading map (inf where no pixel around has a reading)."""
        d = np.asarray(depth_m, np.float32)
        if d.ndim != 2:
            raise ValueError(f"depth_m: expected an (h, w) image, got shape {d.shape}")
        near = ndimage.minimum_filter(np.where(d > 0, d, np.inf), size=2 * edge_px + 1)
        return cls(d, intrinsics, np.asarray(T_cam_world, np.float64), near)

    @property
    def camera_world(self) -> np.ndarray:
        """(3,) the camera centre in the world frame."""
        R, t = self.T_cam_world[:3, :3], self.T_cam_world[:3, 3]
        return -R.T @ t


@dataclass(frozen=True)
class Hypotheses:
    """Per object instance, its candidate world states and their scores.

    Attributes
    ----------
    states : list of (k_i, 7) float64
    scores : list of (k_i,) float64
        Landed points minus weighted free-space points (higher is better); comparable within an
        instance only.
    """

    states: list
    scores: list

    def __len__(self) -> int:
        return len(self.states)


def segments(points_world: np.ndarray, cfg: HypothesisConfig = HypothesisConfig()) -> list[np.ndarray]:
    """Connected segments of the points over the table.

    Parameters
    ----------
    points_world : (k, 3) float64
        Points over the table (world frame, m).

    Returns
    -------
    list of (k_j, 3) float64
        The thinned points of each segment of at least ``min_segment_points``, largest first.
    """
    p = np.asarray(points_world, np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points_world: expected (k, 3) points, got shape {p.shape}")
    if len(p) == 0:
        return []
    cells = np.floor(p / cfg.voxel_m).astype(np.int64)
    _, first = np.unique(cells, axis=0, return_index=True)
    thin = p[np.sort(first)]
    pairs = cKDTree(thin).query_pairs(cfg.link_m, output_type="ndarray")
    n = len(thin)
    graph = sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = csgraph.connected_components(graph, directed=False)
    counts = np.bincount(labels)
    order = [c for c in np.argsort(-counts) if counts[c] >= cfg.min_segment_points]
    return [thin[labels == c] for c in order]


def _rz(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class ModelSamples:
    """A model's surface samples (shape frame, m) and its resting rotations."""

    points: np.ndarray  # (n, 3)
    normals: np.ndarray  # (n, 3)
    rests: np.ndarray  # (r, 3, 3)


def model_samples(
    vertices: np.ndarray, faces: np.ndarray, rests, n: int, rng: np.random.Generator, min_prob: float = 0.0
) -> ModelSamples:
    """Surface samples with their faces' outward normals, and the resting rotations to try.

    ``rests``: ((r, 3, 3), (r,)) stable rotations and probabilities, or None (a box or a
    cylinder: its six faces); stable rotations less probable than ``min_prob`` are dropped."""
    v, f = np.asarray(vertices, np.float64), np.asarray(faces, np.int64)
    pts, face = sample_surface_with_faces(v, f, n, rng)
    tri = v[f[face]]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    if rests is None:
        R = box_faces.face_down_rotations()
    else:
        R = np.asarray(rests[0], np.float64)[np.asarray(rests[1]) >= min_prob]
    return ModelSamples(pts, normals, R)


def _score(evidence: DepthEvidence, R: np.ndarray, t: np.ndarray, model: ModelSamples, cfg: HypothesisConfig) -> float:
    """Landed minus weighted free-space camera-facing samples of the model at (R, t), world frame."""
    p = model.points @ R.T + t
    n = model.normals @ R.T
    facing = np.einsum("ij,ij->i", n, evidence.camera_world - p) > 0
    pc = p[facing] @ evidence.T_cam_world[:3, :3].T + evidence.T_cam_world[:3, 3]
    intr = evidence.intrinsics
    pc = pc[pc[:, 2] > 1e-3]
    uv = np.rint(camera.project(pc, intr)).astype(np.int64)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < intr.width) & (uv[:, 1] >= 0) & (uv[:, 1] < intr.height)
    rows, cols = uv[inside, 1], uv[inside, 0]
    obs, z = evidence.depth_m[rows, cols], pc[inside, 2]
    near = obs if evidence.near_m is None else evidence.near_m[rows, cols]
    landed = np.count_nonzero((obs > 0) & (np.abs(z - obs) < cfg.agree_m))
    free = np.count_nonzero(np.isfinite(near) & (near > 0) & (z < near - cfg.free_space_m))
    return float(landed - cfg.free_space_weight * free)


def planar_icp(
    seg_tree: cKDTree, seg: np.ndarray, R: np.ndarray, t: np.ndarray, model: ModelSamples, cam: np.ndarray, cfg
) -> tuple[np.ndarray, np.ndarray]:
    """Move the model from ``y`` starts at once, each in (x, y, yaw), so its camera-facing samples
    meet the segment's points: ``R`` (y, 3, 3), ``t`` (y, 3) in, the moved poses out."""
    R, t = np.array(R, dtype=np.float64), np.array(t, dtype=np.float64)
    n = len(model.points)
    for it in range(cfg.icp_iterations):
        Rt = R.transpose(0, 2, 1)
        p = model.points @ Rt + t[:, None]
        facing = np.sum((model.normals @ Rt) * (cam - p), axis=2) > 0
        trim = cfg.icp_trim_m[min(it, len(cfg.icp_trim_m) - 1)]
        d, j = seg_tree.query(p[facing], distance_upper_bound=trim)
        w = np.zeros(facing.shape)
        w[facing] = np.isfinite(d)
        matched = np.zeros((len(R), n, 2))
        matched[facing] = seg[np.minimum(j, len(seg) - 1), :2]
        count = w.sum(axis=1)
        moving = count >= 10
        if not moving.any():
            break
        c = np.maximum(count, 1.0)[:, None]
        ca = (w[:, None] @ p[..., :2])[:, 0] / c
        cb = (w[:, None] @ matched)[:, 0] / c
        H = ((p[..., :2] - ca[:, None]) * w[..., None]).transpose(0, 2, 1) @ (matched - cb[:, None])
        yaw = np.where(moving, np.arctan2(H[:, 0, 1] - H[:, 1, 0], H[:, 0, 0] + H[:, 1, 1]), 0.0)
        Rz = np.array([_rz(a) for a in yaw])
        R = Rz @ R
        xy = np.einsum("ykl,yl->yk", Rz[:, :2, :2], t[:, :2] - ca) + cb
        t[:, :2] = np.where(moving[:, None], xy, t[:, :2])
    return R, t


def _seeds(seg: np.ndarray, radius_m: float, max_seeds: int = 4) -> np.ndarray:
    """Horizontal start positions (s, 2) in a segment: its centroid, and for a segment wider than
    the model, farthest-point samples at least ``radius_m`` apart."""
    seeds = [seg[:, :2].mean(axis=0)]
    xy = seg[:, :2]
    d = np.linalg.norm(xy - seeds[0], axis=1)
    while len(seeds) < max_seeds and d.max() > radius_m:
        k = int(np.argmax(d))
        seeds.append(xy[k])
        d = np.minimum(d, np.linalg.norm(xy - xy[k], axis=1))
    return np.array(seeds)


def _local_top(seg: np.ndarray, xy: np.ndarray, radius_m: float) -> float:
    """The height (98th percentile) of the segment's points within ``radius_m`` of ``xy``."""
    near = np.linalg.norm(seg[:, :2] - xy, axis=1) < radius_m
    return float(np.percentile(seg[near, 2], 98)) if near.any() else 0.0


def fit_model(
    evidence: DepthEvidence, seg: np.ndarray, model: ModelSamples, cfg: HypothesisConfig = HypothesisConfig()
) -> tuple[np.ndarray, np.ndarray]:
    """Fitted world states (k, 7) of one model in one segment (k, 3), and their scores (k,), best first.

    From each resting rotation whose height matches the segment's around a start position, and
    each turn of the yaw grid, the model stands on the table and is moved by :func:`planar_icp`.
    """
    cam, tree = evidence.camera_world, cKDTree(seg)
    poses, scores = [], []
    yaws = np.arange(cfg.yaw_steps) * 2.0 * np.pi / cfg.yaw_steps
    for R_rest in model.rests[: cfg.max_rests]:
        rested = model.points @ R_rest.T
        height = float(np.ptp(rested[:, 2]))
        radius = 0.5 * float(np.ptp(rested[:, :2], axis=0).max())
        for xy in _seeds(seg, radius):
            gap = _local_top(seg, xy, radius) - height  # > 0: the segment is taller than the model there
            if (-gap if cfg.one_sided_height else abs(gap)) > max(cfg.height_tol_m, cfg.height_tol_share * height):
                continue
            R = np.array([_rz(yaw) @ R_rest for yaw in yaws])
            t = np.array([[xy[0], xy[1], -float(rested[:, 2].min())]] * len(yaws))
            R, t = planar_icp(tree, seg, R, t, model, cam, cfg)
            for R_k, t_k in zip(R, t):
                poses.append((R_k, t_k))
                scores.append(_score(evidence, R_k, t_k, model, cfg))
    if not poses:
        return np.zeros((0, 7)), np.zeros(0)
    order = np.argsort(-np.asarray(scores))[: 8 * cfg.keep_per_model]  # only the best can be kept
    states = np.array([np.concatenate([poses[k][1], matrix_to_quat(poses[k][0])]) for k in order])
    return states, np.asarray(scores)[order]


def _distinct(
    states: np.ndarray, scores: np.ndarray, cfg: HypothesisConfig, limit: int
) -> tuple[np.ndarray, np.ndarray]:
    """The best-first states that differ from every better kept one, up to ``limit``."""
    keep: list[int] = []
    for i in range(len(states)):
        if i and scores[i] < cfg.min_score_share * scores[0]:
            break
        far = all(
            np.linalg.norm(states[i, :3] - states[k, :3]) > cfg.distinct_m
            or 2.0 * np.arccos(min(abs(float(states[i, 3:] @ states[k, 3:])), 1.0)) > cfg.distinct_rad
            for k in keep
        )
        if far:
            keep.append(i)
        if len(keep) >= limit:
            break
    return states[keep], scores[keep]


def _best_over_segments(evidence: DepthEvidence, segs: list, samples: ModelSamples, cfg: HypothesisConfig) -> tuple:
    """A model's best ``keep_per_segment`` distinct fits in every segment, best first, at most
    ``keep_per_model``: a model is tried in every place that could be it, not only the best one."""
    per = [_distinct(*fit_model(evidence, seg, samples, cfg), cfg, cfg.keep_per_segment) for seg in segs]
    states = np.concatenate([p[0] for p in per]) if per else np.zeros((0, 7))
    scores = np.concatenate([p[1] for p in per]) if per else np.zeros(0)
    order = np.argsort(-scores)[: cfg.keep_per_model]
    return states[order], scores[order]


def object_hypotheses(
    evidence: DepthEvidence,
    points_world: np.ndarray,
    models: list,
    rests: list,
    rng: np.random.Generator,
    cfg: HypothesisConfig = HypothesisConfig(),
) -> Hypotheses:
    """The best few fitted poses of each object instance (see the module's docstring).

    Parameters
    ----------
    evidence : DepthEvidence
    points_world : (k, 3) float64
        The observed points over the table (world frame, m).
    models : list of ObjectModel (shape frame)
    rests : list of ((r, 3, 3), (r,)) or None, per instance
    rng : numpy.random.Generator
        Draws the models' surface samples.
    """
    segs = segments(points_world, cfg)
    fitted: dict[int, tuple] = {}
    states, scores = [], []
    for model, rest in zip(models, rests):
        if model.obj_id not in fitted:
            samples = model_samples(model.vertices, model.faces, rest, cfg.model_points, rng, cfg.min_rest_prob)
            fitted[model.obj_id] = _best_over_segments(evidence, segs, samples, cfg)
        s, sc = fitted[model.obj_id]
        states.append(s)
        scores.append(sc)
    return Hypotheses(states, scores)


def seed_scenes(
    base: np.ndarray, hyps: Hypotheses, rng: np.random.Generator, share: float, temperature: float = 0.5
) -> np.ndarray:
    """``base`` scenes (n, m, 7) with a ``share`` of them rebuilt from the hypotheses.

    Each rebuilt scene takes its objects in a random order, each drawing one of its hypotheses
    with probability ~ exp(score / (temperature * its largest |score|)) (the score is a rough
    guide; the likelihood decides), its centre more than 3 cm from those of the objects drawn
    before it; an object with no free hypothesis keeps its ``base`` placement.
    """
    out = np.array(base, dtype=np.float64, copy=True)
    n, m = out.shape[:2]
    for i in np.flatnonzero(rng.random(n) < share):
        taken: list[np.ndarray] = []
        for j in rng.permutation(m):
            s, sc = hyps.states[j], hyps.scores[j]
            if len(s) == 0:
                continue
            free = np.array([all(np.linalg.norm(x[:2] - y) > 0.03 for y in taken) for x in s[:, :3]])
            if not free.any():
                continue
            w = np.exp((sc - sc.max()) / max(temperature * np.abs(sc).max(), 1e-9)) * free
            k = int(rng.choice(len(s), p=w / w.sum()))
            out[i, j] = s[k]
            taken.append(s[k, :2])
    return out


def hypothesis_moves(state: np.ndarray, hyps: Hypotheses, objects=None) -> np.ndarray:
    """Scenes (c, m, 7) that put one object of ``state`` (m, 7) at one of its hypotheses, the
    others held: the refinement's jumps between the places the evidence suggests (for each of
    ``objects``, default all)."""
    out = []
    for j in range(len(hyps.states)) if objects is None else objects:
        for x in hyps.states[j]:
            cand = np.array(state, dtype=np.float64, copy=True)
            cand[j] = x
            out.append(cand)
    return np.array(out).reshape(-1, *np.shape(state))
