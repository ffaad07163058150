"""Planar patches of the observed depth and the box placements they propose.

What the camera sees of a box is one to three flat faces. The depth image above the table is
cut into planar patches: pixels whose surface normal agrees with their neighbours' form
patches, separated by depth edges and by the creases where two faces of a box meet. Each
patch gets a plane and the smallest rectangle around its points; a rectangle of about the size
of one of a model's faces (smaller where it is occluded, never much larger) proposes that model
lying with that face on the patch, its sides along the rectangle's: position *and* orientation
from the evidence, for the pairs of near-equal sides and the turned boxes that random
placements rarely get right. Which model goes with which patch is drawn per particle by how
well their sizes agree (:func:`face_matches`), so different particles try different
assignments.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from plausible.pipeline.geometry.transforms import matrix_to_quat

NORMAL_STEP_PX = 3  # normals from the points this many pixels left/right and up/down
CREASE_DEG = 20.0  # a pixel whose normal turns more than this within INTERIOR_PX is near an edge
INTERIOR_PX = 2
MIN_PATCH_PX = 30  # smaller patches are noise or slivers
MAX_PLANE_RMS_M = 0.008  # a patch's points lie this close to its plane (RMS) at most
GROW_TOL_M = 0.008  # eroded edge pixels this close to a patch's plane are given back to it
SIZE_EXCESS_SIGMA_M = 0.012  # a patch larger than a face by this much makes the match exp(-1/2) as likely
SIZE_DEFICIT_SIGMA_M = 0.04  # a patch smaller (occluded face) by this much: the same
MIN_MATCH = 0.05  # face matches below this likelihood are dropped


@dataclass(frozen=True)
class FacePatches:
    """Planar patches of the observed surface, world frame (m).

    Attributes
    ----------
    centres : (p, 3) float64
        Centre of each patch's bounding rectangle, on its plane.
    normals : (p, 3) float64
        Unit plane normals, turned toward the camera.
    long_axes : (p, 3) float64
        Unit direction of each rectangle's longer side (in the plane).
    extents : (p, 2) float64
        The rectangle's longer and shorter side lengths.
    n_points : (p,) int64
        Pixels in each patch.
    """

    centres: np.ndarray
    normals: np.ndarray
    long_axes: np.ndarray
    extents: np.ndarray
    n_points: np.ndarray

    def __len__(self) -> int:
        return len(self.centres)

    @classmethod
    def empty(cls) -> FacePatches:
        """No patches."""
        z3 = np.zeros((0, 3))
        return cls(z3, z3, z3, np.zeros((0, 2)), np.zeros(0, np.int64))


def _shift(a: np.ndarray, dv: int, du: int) -> np.ndarray:
    """``a`` (h, w, ...) moved so that ``out[v, u] = a[v + dv, u + du]`` (NaN outside)."""
    out = np.full_like(a, np.nan)
    h, w = a.shape[:2]
    out[max(0, -dv) : h - max(0, dv), max(0, -du) : w - max(0, du)] = a[
        max(0, dv) : h - max(0, -dv), max(0, du) : w - max(0, -du)
    ]
    return out


def surface_normals(cloud: np.ndarray, mask: np.ndarray, step_px: int = NORMAL_STEP_PX) -> np.ndarray:
    """Unit normals (h, w, 3) of an organised cloud from central differences ``step_px`` apart,
    averaged over 3x3 pixels; NaN where a neighbour is missing or across a depth jump.

    Parameters
    ----------
    cloud : (h, w, 3) float64
        Organised points (any frame, m), NaN where there is no reading.
    mask : (h, w) bool
        The pixels to consider.
    """
    p = np.where(mask[..., None], cloud, np.nan)
    du = _shift(p, 0, step_px) - _shift(p, 0, -step_px)
    dv = _shift(p, step_px, 0) - _shift(p, -step_px, 0)
    z = p[..., 2]
    jump = 2.0 * step_px * np.abs(z) * 0.02  # ~ a 70-degree slope at 1 px = z / 570
    ok = (np.linalg.norm(du, axis=-1) < 6 * jump) & (np.linalg.norm(dv, axis=-1) < 6 * jump)
    n = np.cross(du, dv)
    norm = np.linalg.norm(n, axis=-1)
    ok &= norm > 0
    n = np.where(ok[..., None], n / np.where(norm > 0, norm, 1.0)[..., None], 0.0)
    n = ndimage.uniform_filter(n, size=(3, 3, 1), mode="constant")
    norm = np.linalg.norm(n, axis=-1)
    good = ok & (norm > 0.5)
    return np.where(good[..., None], n / np.where(norm > 0, norm, 1.0)[..., None], np.nan)


def _interior(normals: np.ndarray, px: int = INTERIOR_PX, crease_deg: float = CREASE_DEG) -> np.ndarray:
    """(h, w) bool: pixels whose normal agrees with the normals ``px`` away in four directions."""
    cos_min = np.cos(np.deg2rad(crease_deg))
    good = np.isfinite(normals[..., 0])
    for dv, du in ((0, px), (0, -px), (px, 0), (-px, 0)):
        other = _shift(normals, dv, du)
        good &= np.nan_to_num(np.sum(normals * other, axis=-1), nan=-1.0) > cos_min
    return good


def _min_area_rectangle(uv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smallest rectangle around 2-D points (k, 2), robust to a few stray ones (0.5/99.5 percentiles).

    Returns
    -------
    centre : (2,) float64
    axes : (2, 2) float64
        Rows: unit directions of the longer and the shorter side.
    extents : (2,) float64
        Longer, shorter side.
    """
    best = None
    for angles in (np.deg2rad(np.arange(0.0, 90.0, 3.0)), None):
        if angles is None:  # refine around the coarse best
            angles = best[0] + np.deg2rad(np.arange(-1.5, 1.6, 0.5))
        c, s = np.cos(angles), np.sin(angles)
        x = uv[:, :1] * c + uv[:, 1:] * s  # (k, a)
        y = -uv[:, :1] * s + uv[:, 1:] * c
        lo_x, hi_x = np.percentile(x, [0.5, 99.5], axis=0)
        lo_y, hi_y = np.percentile(y, [0.5, 99.5], axis=0)
        area = (hi_x - lo_x) * (hi_y - lo_y)
        k = int(np.argmin(area))
        best = (angles[k], lo_x[k], hi_x[k], lo_y[k], hi_y[k])
    a, lx, hx, ly, hy = best
    ex, ey = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
    centre = ex * (lx + hx) / 2 + ey * (ly + hy) / 2
    sides = np.array([hx - lx, hy - ly])
    if sides[1] > sides[0]:
        return centre, np.stack([ey, ex]), sides[::-1]
    return centre, np.stack([ex, ey]), sides


def _patch(points: np.ndarray, camera_world: np.ndarray) -> tuple | None:
    """Plane and rectangle of one patch's points (k, 3), or None if they are not flat."""
    c = points.mean(axis=0)
    _, sv, vt = np.linalg.svd(points - c, full_matrices=False)
    if sv[2] / np.sqrt(len(points)) > MAX_PLANE_RMS_M:
        return None
    n = vt[2] if vt[2] @ (camera_world - c) > 0 else -vt[2]
    e1, e2 = vt[0], np.cross(n, vt[0])
    uv = np.column_stack([(points - c) @ e1, (points - c) @ e2])
    centre2, axes2, extents = _min_area_rectangle(uv)
    centre = c + centre2[0] * e1 + centre2[1] * e2
    long_axis = axes2[0, 0] * e1 + axes2[0, 1] * e2
    return centre, n, long_axis / np.linalg.norm(long_axis), extents


def face_patches(cloud_world: np.ndarray, mask: np.ndarray, camera_world: np.ndarray) -> FacePatches:
    """The planar patches of the masked part of an organised cloud.

    Parameters
    ----------
    cloud_world : (h, w, 3) float64
        Organised observed points, world frame (m), NaN where there is no reading.
    mask : (h, w) bool
        The pixels that may belong to objects (on the table, above its plane).
    camera_world : (3,) float64
        Camera centre (normals are turned toward it).

    Returns
    -------
    FacePatches
    """
    normals = surface_normals(cloud_world, mask)
    interior = _interior(normals) & mask
    labels, n = ndimage.label(interior)
    if n == 0:
        return FacePatches.empty()
    out = []
    grow = ndimage.generate_binary_structure(2, 1)
    for k, sl in enumerate(ndimage.find_objects(labels), start=1):
        if sl is None:
            continue
        pad = (slice(max(sl[0].start - 4, 0), sl[0].stop + 4), slice(max(sl[1].start - 4, 0), sl[1].stop + 4))
        own = labels[pad] == k
        if np.count_nonzero(own) < MIN_PATCH_PX:
            continue
        pts = cloud_world[pad][own]
        first = _patch(pts, camera_world)
        if first is None:
            continue
        centre, nrm = first[0], first[1]
        # give back the edge pixels the interior test took off, where they lie on the plane
        ring = ndimage.binary_dilation(own, grow, iterations=INTERIOR_PX + NORMAL_STEP_PX) & mask[pad] & ~own
        cand = cloud_world[pad][ring]
        near = np.abs((cand - centre) @ nrm) < GROW_TOL_M
        full = _patch(np.vstack([pts, cand[near]]), camera_world)
        if full is not None:
            out.append((*full, len(pts) + int(np.count_nonzero(near))))
    if not out:
        return FacePatches.empty()
    c, nr, ax, ext, npx = zip(*out)
    return FacePatches(np.array(c), np.array(nr), np.array(ax), np.array(ext), np.array(npx, dtype=np.int64))


# A face of a box: the axis it is normal to, and the axes of its longer and shorter side.
def box_faces(half_extents: np.ndarray) -> list[tuple[int, int, int]]:
    """The three face kinds of a box (normal axis, longer-side axis, shorter-side axis), both
    in-plane orders for each (a near-square face may lie either way in a patch)."""
    out = []
    for a in range(3):
        b, c = [i for i in range(3) if i != a]
        out += [(a, b, c), (a, c, b)]
    return out


def face_matches(patches: FacePatches, half_extents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """How likely each patch is each face (in each in-plane order) of a box.

    Parameters
    ----------
    patches : FacePatches
    half_extents : (3,) float64
        The box's half sizes (m).

    Returns
    -------
    pairs : (q, 2) int64
        (patch index, face index into :func:`box_faces`).
    weights : (q,) float64
        Match likelihoods (> MIN_MATCH), unnormalised: a patch larger than the face is
        penalised hard, a smaller one (the face partly hidden) softly.
    """
    size = 2.0 * np.asarray(half_extents, dtype=np.float64)
    faces = box_faces(half_extents)
    if len(patches) == 0:
        return np.zeros((0, 2), np.int64), np.zeros(0)
    face_dims = np.array([[size[b], size[c]] for _, b, c in faces])  # (6, 2)
    diff = patches.extents[:, None, :] - face_dims[None]  # (p, 6, 2)
    excess = np.maximum(diff, 0.0) / SIZE_EXCESS_SIGMA_M
    deficit = np.maximum(-diff, 0.0) / SIZE_DEFICIT_SIGMA_M
    w = np.exp(-0.5 * np.sum(excess**2 + deficit**2, axis=-1))
    p, f = np.nonzero(w > MIN_MATCH)
    return np.column_stack([p, f]).astype(np.int64), w[p, f]


def face_placement(
    patches: FacePatches, patch: int, face: tuple[int, int, int], half_extents: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """The pose (7,) of a box lying with ``face`` on patch ``patch``.

    The face's normal axis points along the patch normal (out of the box, toward the camera),
    its longer-side axis along the rectangle's longer side; the centre is half the box behind the
    rectangle's centre. Where the patch is smaller than the face (occluded), the box is shifted
    along each short-fallen side by a random share of the shortfall, either way.
    """
    a, b, c = face
    h = np.asarray(half_extents, dtype=np.float64)
    n, u = patches.normals[patch], patches.long_axes[patch]
    R = np.zeros((3, 3))
    R[:, a], R[:, b] = n, u
    R[:, c] = np.cross(n, u)
    if np.linalg.det(R) < 0:
        R[:, c] *= -1.0
    centre = patches.centres[patch] - n * h[a]
    shortfall = np.maximum(2.0 * np.array([h[b], h[c]]) - patches.extents[patch], 0.0)
    shift = rng.uniform(-0.5, 0.5, 2) * shortfall
    centre = centre + shift[0] * R[:, b] + shift[1] * R[:, c]
    return np.concatenate([centre, matrix_to_quat(R)])
