"""Closed triangle meshes: marching tetrahedra, watertightness, volume, normals, physical properties.

Marching tetrahedra on the Kuhn (Freudenthal) subdivision of the grid needs no ambiguity
tables and gives a closed 2-manifold whenever no sample equals the iso value exactly: every
triangle edge lies on a tetrahedron face shared by exactly two tetrahedra.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np


class MeshingError(ValueError):
    """No closed mesh could be made of the points."""


# --------------------------------------------------------------------------- marching tetrahedra
_CORNERS = np.array([[(c >> 0) & 1, (c >> 1) & 1, (c >> 2) & 1] for c in range(8)])  # corner -> (i, j, k)
_TETS = np.array([[0, 1 << a, (1 << a) | (1 << b), 7] for a, b, _ in itertools.permutations(range(3))])


def _case_triangles() -> list[list[tuple[tuple[int, int], ...]]]:
    """For each of the 16 inside-patterns of a tetrahedron, its triangles as triples of edges."""
    table = []
    for code in range(16):
        inside = [i for i in range(4) if code >> i & 1]
        outside = [i for i in range(4) if not code >> i & 1]
        tris = []
        if len(inside) in (1, 3):
            lone = inside[0] if len(inside) == 1 else outside[0]
            others = [i for i in range(4) if i != lone]
            tris.append(tuple((lone, o) for o in others))
        elif len(inside) == 2:
            a, b = inside
            c, d = outside
            tris.append(((a, c), (a, d), (b, d)))
            tris.append(((a, c), (b, d), (b, c)))
        table.append(tris)
    return table


_CASES = _case_triangles()


def marching_tetrahedra(
    field: np.ndarray, iso: float, origin: np.ndarray, spacing: float
) -> tuple[np.ndarray, np.ndarray]:
    """Iso-surface ``field == iso`` of a scalar grid, ``field > iso`` being inside.

    Parameters
    ----------
    field : (nx, ny, nz) float64
        Samples at ``origin + spacing * (i, j, k)``; must be below ``iso`` on the border for a
        closed surface.
    iso : float
    origin : (3,) float64, m
    spacing : float, m

    Returns
    -------
    vertices : (v, 3) float64, m
    faces : (f, 3) int64
        Counter-clockwise seen from outside (normals point out of the ``field > iso`` region).
    """
    f = np.asarray(field, np.float64).copy()
    f[np.abs(f - iso) < 1e-9] = iso + 1e-9  # no sample exactly on the surface
    nx, ny, nz = f.shape
    inside = f > iso
    # Active cells: corners not all on one side.
    cnt = np.zeros((nx - 1, ny - 1, nz - 1), np.int8)
    for di, dj, dk in _CORNERS:
        cnt += inside[di : nx - 1 + di, dj : ny - 1 + dj, dk : nz - 1 + dk]
    cells = np.argwhere((cnt > 0) & (cnt < 8))
    if len(cells) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    strides = np.array([ny * nz, nz, 1])
    corner_ids = (cells[:, None, :] + _CORNERS[None, :, :]) @ strides  # (c, 8) grid vertex ids
    flat = f.reshape(-1)
    tet_ids = corner_ids[:, _TETS].reshape(-1, 4)  # (c*6, 4)
    tet_vals = flat[tet_ids]
    codes = ((tet_vals > iso) * (1 << np.arange(4))).sum(axis=1)
    tri_edges = []  # (t, 3, 2) grid vertex ids of each triangle's edges
    tri_dir = []  # (t, 4) tet ids to orient (inside mask per tet vertex)
    for code in range(1, 15):
        sel = np.flatnonzero(codes == code)
        if len(sel) == 0:
            continue
        ids = tet_ids[sel]
        for tri in _CASES[code]:
            e = np.stack([np.stack([ids[:, a], ids[:, b]], axis=1) for a, b in tri], axis=1)  # (s, 3, 2)
            tri_edges.append(e)
            tri_dir.append(np.concatenate([ids, np.full((len(sel), 1), code)], axis=1))
    edges = np.concatenate(tri_edges)  # (t, 3, 2)
    info = np.concatenate(tri_dir)  # (t, 5): 4 tet vertex ids + code
    lo = np.minimum(edges[..., 0], edges[..., 1])
    hi = np.maximum(edges[..., 0], edges[..., 1])
    n_grid = nx * ny * nz
    keys = lo.astype(np.int64) * n_grid + hi
    uniq, inv = np.unique(keys.reshape(-1), return_inverse=True)
    faces = inv.reshape(-1, 3).astype(np.int64)
    g1, g2 = uniq // n_grid, uniq % n_grid

    def pos(g: np.ndarray) -> np.ndarray:
        i, rem = np.divmod(g, ny * nz)
        j, k = np.divmod(rem, nz)
        return np.stack([i, j, k], axis=1).astype(np.float64)

    v1, v2 = flat[g1], flat[g2]
    t = (iso - v1) / (v2 - v1)
    verts = pos(g1) + t[:, None] * (pos(g2) - pos(g1))
    # Orientation: normal along (outside centroid - inside centroid) of the tetrahedron.
    tv = pos(info[:, :4].reshape(-1)).reshape(-1, 4, 3)
    ins = (info[:, 4:5] >> np.arange(4)) & 1
    c_in = (tv * ins[..., None]).sum(1) / ins.sum(1, keepdims=True)
    c_out = (tv * (1 - ins)[..., None]).sum(1) / (1 - ins).sum(1, keepdims=True)
    tri = verts[faces]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = np.einsum("ij,ij->i", nrm, c_out - c_in) < 0
    faces[flip] = faces[flip][:, ::-1]
    return np.asarray(origin, np.float64) + spacing * verts, faces


def is_watertight(faces: np.ndarray) -> bool:
    """True when every edge is used by exactly two faces, once in each direction (a closed,
    consistently oriented 2-manifold surface)."""
    f = np.asarray(faces, np.int64)
    if len(f) == 0:
        return False
    a = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    b = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    n = int(f.max()) + 1
    fwd = np.sort(a * n + b)
    if np.any(fwd[1:] == fwd[:-1]):  # a directed edge used twice: inconsistent or non-manifold
        return False
    return bool(np.array_equal(fwd, np.sort(b * n + a)))  # each edge's reverse is there too


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Volume (m^3) enclosed by a closed mesh; negative when its faces point inward."""
    tri = vertices[faces] - vertices.mean(axis=0)
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(v, 3) float64 unit area-weighted vertex normals of an outward-oriented mesh."""
    tri = vertices[faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    vn = np.zeros_like(vertices)
    for i in range(3):
        np.add.at(vn, faces[:, i], fn)
    return vn / np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-30)


def largest_shell(verts: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The connected surface of (v, 3) vertices and (f, 3) faces enclosing the largest volume, unused
    vertices dropped."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    nv = len(verts)
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]]])
    g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(nv, nv))
    n_comp, lab = connected_components(g, directed=False)
    if n_comp > 1:
        flab = lab[faces[:, 0]]
        vols = np.zeros(n_comp)
        tri = verts[faces]
        np.add.at(vols, flab, np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0)
        faces = faces[flab == int(np.argmax(vols))]
    used = np.unique(faces)
    remap = np.full(nv, -1, np.int64)
    remap[used] = np.arange(len(used))
    return verts[used], remap[faces]


# --------------------------------------------------------------------------- properties
@dataclass(frozen=True)
class MeshProperties:
    """Physical properties of a closed mesh (camera frame).

    Attributes
    ----------
    bbox_min_m, bbox_size_m : (3,) float64
        Axis-aligned bounding box.
    obb_size_m : (3,) float64
        Extents along the principal axes.
    volume_m3 : float
    centroid_m : (3,) float64
        Centre of mass of the solid (uniform density).
    principal_axes : (3, 3) float64
        Rows: unit axes of inertia, in order of increasing moment (first = long axis).
    principal_moments_kg_m2 : (3,) float64
        Moments of inertia about those axes through the centroid, at ``density``.
    mass_kg : float
        ``volume * density``.
    """

    bbox_min_m: np.ndarray
    bbox_size_m: np.ndarray
    obb_size_m: np.ndarray
    volume_m3: float
    centroid_m: np.ndarray
    principal_axes: np.ndarray
    principal_moments_kg_m2: np.ndarray
    mass_kg: float


def mesh_properties(vertices: np.ndarray, faces: np.ndarray, density_kg_m3: float) -> MeshProperties:
    """Volume, centroid and inertia of a closed, outward-oriented triangle mesh (divergence theorem).

    Parameters
    ----------
    vertices : (v, 3) float64, m
    faces : (f, 3) int64
    density_kg_m3 : float
    """
    v = np.asarray(vertices, np.float64)
    tri = v[np.asarray(faces, np.int64)]
    ref = v.mean(axis=0)  # origin shift for numerical accuracy
    a, b, c = tri[:, 0] - ref, tri[:, 1] - ref, tri[:, 2] - ref
    det = np.einsum("ij,ij->i", a, np.cross(b, c))  # 6 * signed tetra volume
    vol = det.sum() / 6.0
    if not vol > 0:
        raise MeshingError(f"mesh encloses no positive volume ({vol:.3g} m^3)")
    cen_rel = (det[:, None] * (a + b + c)).sum(axis=0) / (24.0 * vol)
    # Second moments of each tetrahedron (origin, a, b, c): integral of x x^T.
    s = a + b + c
    second = (det[:, None, None] / 120.0) * (
        np.einsum("ni,nj->nij", a, a)
        + np.einsum("ni,nj->nij", b, b)
        + np.einsum("ni,nj->nij", c, c)
        + np.einsum("ni,nj->nij", s, s)
    )
    S = second.sum(axis=0) - vol * np.outer(cen_rel, cen_rel)  # about the centroid, unit density
    inertia = density_kg_m3 * (np.trace(S) * np.eye(3) - S)
    moments, axes = np.linalg.eigh(inertia)
    axes = axes.T
    # Deterministic signs: largest-magnitude component positive; right-handed.
    for i in range(3):
        if axes[i, np.argmax(np.abs(axes[i]))] < 0:
            axes[i] = -axes[i]
    if np.linalg.det(axes) < 0:
        axes[2] = -axes[2]
    proj = (v - (ref + cen_rel)) @ axes.T
    lo, hi = v.min(axis=0), v.max(axis=0)
    return MeshProperties(
        bbox_min_m=lo,
        bbox_size_m=hi - lo,
        obb_size_m=proj.max(axis=0) - proj.min(axis=0),
        volume_m3=float(vol),
        centroid_m=ref + cen_rel,
        principal_axes=axes,
        principal_moments_kg_m2=moments,
        mass_kg=float(vol * density_kg_m3),
    )
