"""Sampling points on triangle meshes."""

from __future__ import annotations

import numpy as np


def sample_surface_with_faces(
    vertices: np.ndarray, faces: np.ndarray, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Points uniformly distributed over a triangle mesh's area, and the face each lies on.

    Parameters
    ----------
    vertices : (v, 3) float64, m
    faces : (f, 3) int64
    n : int
    rng : numpy.random.Generator

    Returns
    -------
    points : (n, 3) float64, m
    face_index : (n,) int64
    """
    tri = np.asarray(vertices, np.float64)[np.asarray(faces, np.int64)]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    f = rng.choice(len(tri), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    a, b, c = 1 - s, s * (1 - r2), s * r2
    t = tri[f]
    return a[:, None] * t[:, 0] + b[:, None] * t[:, 1] + c[:, None] * t[:, 2], f


def sample_surface(vertices: np.ndarray, faces: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) float64 points uniformly distributed over a mesh's area (see :func:`sample_surface_with_faces`)."""
    return sample_surface_with_faces(vertices, faces, n, rng)[0]
