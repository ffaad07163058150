"""Remeshing of triangle soups (pybullet_data's models are unions of overlapping parts) into one closed surface."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from plausible.pipeline.geometry.mesh import (
    MeshingError,
    is_watertight,
    largest_shell,
    marching_tetrahedra,
    vertex_normals,
)
from plausible.pipeline.geometry.sampling import sample_surface
from plausible.pipeline.geometry.voxel_grid import make_grid, occupancy, shell_solid


def remesh_closed(
    vertices: np.ndarray, faces: np.ndarray, voxel_m: float, rng: np.random.Generator, closing_voxels: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """The outer surface of a triangle soup (overlapping parts, internal faces, small gaps) as one
    closed mesh: dense surface samples -> voxel shell -> filled solid -> marching tetrahedra.

    Parameters
    ----------
    vertices : (v, 3) float64, m
    faces : (f, 3) int64
    voxel_m : float
        Resolution of the result.
    rng : numpy.random.Generator
    closing_voxels : int
        Gaps up to about twice this many voxels are closed.

    Returns
    -------
    vertices : (n, 3) float64, m
    faces : (m, 3) int64, outward, watertight
    """
    v = np.asarray(vertices, np.float64)
    tri = v[np.asarray(faces, np.int64)]
    area = float(0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum())
    n = int(min(4e6, max(2e4, 8.0 * area / voxel_m**2)))
    pts = np.concatenate([sample_surface(v, faces, n, rng), v])
    grid = make_grid(pts, voxel_m, 10**6, closing_voxels + 3)
    solid, _ = shell_solid(occupancy(pts, grid), closing_voxels)
    field = ndimage.gaussian_filter(solid.astype(np.float64), 0.6)
    field[[0, -1], :, :] = field[:, [0, -1], :] = field[:, :, [0, -1]] = 0.0
    verts, fcs = marching_tetrahedra(field, 0.5, grid.origin, grid.voxel)
    if not is_watertight(fcs):
        raise MeshingError("remeshing did not give a closed surface")
    verts, fcs = largest_shell(verts, fcs)
    return verts - 0.5 * grid.voxel * vertex_normals(verts, fcs), fcs
