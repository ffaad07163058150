"""Mirror symmetries of object models: discrete mirror planes and axes of revolution, and the
planes an annotator would draw from a given view.

A plane is a mirror plane of a surface when reflecting samples of the surface lands them on
the surface (mean nearest-neighbour distance no larger than between two independent samples,
plus ``tolerance`` times the diameter). An axis of revolution (every plane containing it is a
mirror plane) is one about which rotated samples land on the surface for several angles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from plausible.pipeline.geometry.sampling import sample_surface


@dataclass(frozen=True)
class MirrorSymmetry:
    """Mirror symmetries of a model, in its frame (metres).

    Attributes
    ----------
    planes : tuple of ((3,) float64, float)
        Discrete mirror planes ``n . x + d = 0``, unit ``n``.
    axes : tuple of ((3,) float64, (3,) float64)
        Axes of revolution as (unit direction, point on the axis).
    """

    planes: tuple = ()
    axes: tuple = ()

    @property
    def is_symmetric(self) -> bool:
        """Whether the model has any mirror plane."""
        return bool(self.planes or self.axes)


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _unique_directions(dirs: list[np.ndarray], cos_tol: float = 0.995) -> list[np.ndarray]:
    out: list[np.ndarray] = []
    for d in dirs:
        d = d / np.linalg.norm(d)
        if all(abs(d @ o) < cos_tol for o in out):
            out.append(d)
    return out


def detect_mirror_symmetry(
    vertices: np.ndarray,
    faces: np.ndarray,
    rng: np.random.Generator,
    n_samples: int = 4000,
    tolerance: float = 0.01,
) -> MirrorSymmetry:
    """Mirror planes and axes of revolution among candidate directions of a mesh.

    Candidates: the model axes, the principal axes of the surface, and the diagonals of the
    model axes' coordinate planes, through the bounding-box centre and through the area centroid.

    Parameters
    ----------
    vertices : (v, 3) float64, m
    faces : (f, 3) int64
    rng : numpy.random.Generator
    n_samples : int
        Surface samples per test set.
    tolerance : float
        Allowed excess of the mean reflected distance over the sampling baseline, as a share of
        the diameter (five times that for the 98th percentile, so that a small asymmetric part,
        like a mug's handle, is not averaged away).
    """
    v = np.asarray(vertices, np.float64)
    s1 = sample_surface(v, faces, n_samples, rng)
    s2 = sample_surface(v, faces, n_samples, rng)
    tree = cKDTree(s1)
    d_base = tree.query(s2)[0]
    diameter = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    limit = np.array([d_base.mean() + tolerance * diameter, np.quantile(d_base, 0.98) + 5 * tolerance * diameter])

    def score(pts: np.ndarray) -> np.ndarray:
        d = tree.query(pts)[0]
        return np.array([d.mean(), np.quantile(d, 0.98)])

    centres = [0.5 * (v.min(axis=0) + v.max(axis=0)), s1.mean(axis=0)]
    _, _, vt = np.linalg.svd(s1 - s1.mean(axis=0), full_matrices=False)
    e = np.eye(3)
    diag = [e[i] + sgn * e[j] for i in range(3) for j in range(i + 1, 3) for sgn in (1.0, -1.0)]
    dirs = _unique_directions(list(e) + list(vt) + diag)
    planes: list[tuple[np.ndarray, float]] = []
    for n in dirs:
        best = None
        for c in centres:
            d = float(-n @ c)
            refl = s2 - 2.0 * (s2 @ n + d)[:, None] * n
            sc = score(refl)
            if np.all(sc <= limit) and (best is None or sc[0] < best[0]):
                best = (sc[0], n.copy(), d)
        if best is not None:
            planes.append((best[1], best[2]))
    axes: list[tuple[np.ndarray, np.ndarray]] = []
    for a in _unique_directions(list(e) + list(vt)):
        for c in centres:
            ok = all(np.all(score((s2 - c) @ _rotation(a, ang).T + c) <= limit) for ang in (0.41, 1.1, 1.9, 2.8))
            if ok:
                axes.append((a.copy(), c.copy()))
                break
    return MirrorSymmetry(tuple(planes), tuple(axes))


def view_planes(sym: MirrorSymmetry, T_cam_obj: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """The model's mirror planes in the camera frame, for one view.

    Discrete planes are transformed; each axis of revolution contributes the plane containing
    it that faces the camera most (normal = the part of the line of sight to the axis point
    orthogonal to the axis).

    Parameters
    ----------
    sym : MirrorSymmetry
    T_cam_obj : (4, 4) float64
        Model-to-camera transform (m).

    Returns
    -------
    list of ((3,) float64, float)
        Planes ``n . x + d = 0`` in the camera frame (m).
    """
    R, t = T_cam_obj[:3, :3], T_cam_obj[:3, 3]
    out = []
    for n, d in sym.planes:
        nc = R @ n
        pc = R @ (-d * n) + t
        out.append((nc, float(-nc @ pc)))
    for a, p in sym.axes:
        ac, pc = R @ a, R @ p + t
        view = pc / np.linalg.norm(pc)
        nc = view - (view @ ac) * ac
        if np.linalg.norm(nc) < 1e-6:
            continue
        nc /= np.linalg.norm(nc)
        out.append((nc, float(-nc @ pc)))
    return out
