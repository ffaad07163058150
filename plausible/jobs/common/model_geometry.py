"""Geometry of an object model that needs trimesh: its own model frame, its symmetries, its
stable resting poses.

* :func:`canonical_frame`: the model frame of a mesh given in any frame (a catalogue mesh in
  its camera frame): principal axes of inertia (increasing moment), signs set by the third
  moment, origin at the bounding-box centre in those axes (FORMATS.md).
* :func:`rotational_symmetries`: the 180-degree turns that pairs of perpendicular mirror planes
  give, and the axes about which the mesh is rotationally symmetric, each checked on the mesh.
* :func:`stable_poses`: trimesh's resting poses and their probabilities, as arrays the
  estimator's proposals use.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from plausible.pipeline.geometry.transforms import make_transform


@dataclass(frozen=True)
class SymmetryCheckConfig:
    """How closely a rotated mesh must cover itself to count as symmetric (shares of the diameter)."""

    samples: int = 4000  # surface points compared
    mean_share: float = 0.015  # mean distance of the rotated points to the surface
    high_share: float = 0.06  # ... and their 98th percentile (a handle, 2 % of the surface, breaks it)
    snap_deg: float = 12.0  # a symmetry axis this close to a principal axis is taken as that axis
    perpendicular_deg: float = 12.0  # two mirror planes this close to perpendicular give a half turn


def _trimesh(vertices: np.ndarray, faces: np.ndarray):
    import trimesh

    return trimesh.Trimesh(np.asarray(vertices, np.float64), np.asarray(faces, np.int64), process=False)


def canonical_frame(vertices: np.ndarray, faces: np.ndarray, seed: int = 0) -> np.ndarray:
    """The model frame of a mesh: ``T_src_model`` (4, 4), with ``x_src = T_src_model @ x_model``.

    Axes: the principal axes of inertia (uniform density; of the surface when the mesh is not
    closed), in increasing moment; each axis points toward the side where the surface reaches
    farther (positive third moment), the third completing a right-handed frame. Origin: the
    bounding-box centre in those axes.

    Parameters
    ----------
    vertices : (k, 3) float64
        Any frame, m.
    faces : (f, 3) int64
    seed : int
        Seed of the surface samples for the third moments.
    """
    mesh = _trimesh(vertices, faces)
    surface = _surface_points(mesh, 4000, seed)
    if mesh.is_watertight and mesh.volume > 0:
        centre, inertia = mesh.center_mass, mesh.moment_inertia
    else:
        centre = surface.mean(axis=0)
        d = surface - centre
        inertia = np.trace(d.T @ d) * np.eye(3) - d.T @ d
    _, axes = np.linalg.eigh(inertia)  # columns, increasing moment
    pts = surface - centre
    for j in range(2):
        if np.mean((pts @ axes[:, j]) ** 3) < 0:
            axes[:, j] = -axes[:, j]
    axes[:, 2] = np.cross(axes[:, 0], axes[:, 1])
    local = (np.asarray(vertices) - centre) @ axes
    origin = centre + axes @ (0.5 * (local.min(axis=0) + local.max(axis=0)))
    return make_transform(axes, origin)


def _surface_points(mesh, n: int, seed: int) -> np.ndarray:
    import trimesh

    pts, _ = trimesh.sample.sample_surface(mesh, n, seed=seed)
    return np.asarray(pts, np.float64)


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix()


def _covers_itself(tree: cKDTree, pts: np.ndarray, R: np.ndarray, diameter: float, cfg: SymmetryCheckConfig) -> bool:
    d, _ = tree.query(pts @ R.T)
    return bool(d.mean() < cfg.mean_share * diameter and np.percentile(d, 98) < cfg.high_share * diameter)


def _snap(axis: np.ndarray, cfg: SymmetryCheckConfig) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    k = int(np.argmax(np.abs(axis)))
    if np.degrees(np.arccos(min(1.0, abs(axis[k])))) < cfg.snap_deg:
        return np.eye(3)[k] * np.sign(axis[k])
    return axis


def rotational_symmetries(
    vertices: np.ndarray,
    faces: np.ndarray,
    plane_normals: np.ndarray = np.zeros((0, 3)),
    cfg: SymmetryCheckConfig = SymmetryCheckConfig(),
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Rotational symmetries of a mesh in its model frame (origin on the symmetry axes).

    Parameters
    ----------
    vertices : (k, 3) float64
        Model frame (:func:`canonical_frame`), m.
    faces : (f, 3) int64
    plane_normals : (p, 3) float64
        Unit normals of accepted mirror planes, model frame: each pair within
        ``perpendicular_deg`` of perpendicular gives the half turn about their intersection
        (snapped onto a principal axis when close), kept when the mesh covers itself turned.
    cfg : SymmetryCheckConfig

    Returns
    -------
    discrete : list of (3, 3) float64
        Proper rotations other than the identity (half turns about axes through the origin).
    continuous : list of (3,) float64
        Unit axes (principal axes) about which every turn maps the mesh onto itself.
    """
    mesh = _trimesh(vertices, faces)
    pts = _surface_points(mesh, cfg.samples, 0)
    tree = cKDTree(pts)
    diameter = float(np.linalg.norm(mesh.extents))
    continuous = [
        e
        for e in np.eye(3)
        if all(_covers_itself(tree, pts, _axis_rotation(e, a), diameter, cfg) for a in np.radians([45, 90, 135, 180]))
    ]
    candidates = []
    normals = [n / np.linalg.norm(n) for n in np.asarray(plane_normals, np.float64)]
    for i in range(len(normals)):
        for j in range(i + 1, len(normals)):
            if abs(normals[i] @ normals[j]) < np.sin(np.radians(cfg.perpendicular_deg)):
                candidates.append(_snap(np.cross(normals[i], normals[j]), cfg))
    discrete: list[np.ndarray] = []
    for axis in candidates:
        if any(abs(axis @ c) > 0.99 for c in continuous):
            continue  # a turn about a continuous axis is in the continuous symmetry already
        R = _axis_rotation(axis, np.pi)
        if any(np.allclose(R, D, atol=1e-6) for D in discrete):
            continue
        if _covers_itself(tree, pts, R, diameter, cfg):
            discrete.append(R)
    for c in continuous:  # a flip across a continuous axis (a can turned end over end)
        for e in np.eye(3):
            if abs(e @ c) < 0.5 and not any(np.allclose(_axis_rotation(e, np.pi), D) for D in discrete):
                R = _axis_rotation(e, np.pi)
                if _covers_itself(tree, pts, R, diameter, cfg):
                    discrete.append(R)
                    break
    return discrete, continuous


def stable_poses(
    vertices: np.ndarray,
    faces: np.ndarray,
    max_poses: int = 8,
    threshold: float = 0.01,
    com: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An object's stable resting poses on a horizontal table (``trimesh.poses.compute_stable_poses``).

    Parameters
    ----------
    vertices : (k, 3) float64
        Model frame, m.
    faces : (f, 3) int64
    max_poses : int
        The most probable poses kept.
    threshold : float
        Poses less probable than this are dropped (trimesh's ``threshold``).
    com : (3,) float64, optional
        Centre of mass, model frame (default: the mesh's, or its hull's when not closed).

    Returns
    -------
    R_world_model : (n, 3, 3) float64
        Orientations at rest with the table the plane z = 0 (any turn about world z as well).
    z_m : (n,) float64
        Height of the model origin above the table in each pose, m.
    probability : (n,) float64
        Share of random drops ending in each pose (sums to <= 1), in decreasing order.
    """
    import trimesh

    mesh = _trimesh(vertices, faces)
    if com is None:
        com = mesh.center_mass if mesh.is_watertight else mesh.convex_hull.center_mass
    T, p = trimesh.poses.compute_stable_poses(mesh, center_mass=com, threshold=threshold)
    if len(T) == 0:
        T, p = np.eye(4)[None], np.ones(1)
    T, p = np.asarray(T, np.float64)[:max_poses], np.asarray(p, np.float64)[:max_poses]
    z = np.array([-(np.asarray(vertices) @ t[:3, :3].T)[:, 2].min() for t in T])
    return T[:, :3, :3].copy(), z, p
