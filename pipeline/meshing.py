"""Closed (watertight) triangle meshes from completed point clouds, and their physical properties.

The cloud is voxelised; the surface voxels are closed (dilation), their enclosed interior
filled, and eroded back. When the shell is open (an unseen side left a hole, so nothing is
enclosed, or what is filled is a thin crust) the solid is instead made from what the camera
constrains: either, pixel by pixel, the voxels between the observed front and the deeper of
the inflated back (:func:`pipeline.rim_prior.inflation_maps`) and the farthest cloud point
(:func:`interval_solid`, the default), or the voxels inside the cloud's convex hull; in both
cases minus what the camera saw through, directly or mirrored through the accepted symmetry
planes (free-space carving with the observed depth). The convex hull fills every concavity
hidden from the camera (between a teddy's limbs, under a mug's handle); the interval solid
keeps what the silhouette keeps apart. The occupancy is smoothed and iso-surfaced by
marching tetrahedra on the Kuhn (Freudenthal) subdivision of the grid, which needs no
ambiguity tables and gives a closed 2-manifold whenever no sample equals the iso value
exactly: every triangle edge lies on a tetrahedron face shared by exactly two tetrahedra. The
grid is padded with empty voxels, so the surface never touches its border.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError

from pipeline import camera
from pipeline.catalogue_config import MeshConfig
from pipeline.free_space import above_seen_table, in_free_space
from pipeline.reflection import reflect
from pipeline.voxel_grid import voxel_downsample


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


# --------------------------------------------------------------------------- solids
def _ball(radius: int) -> np.ndarray:
    r = int(radius)
    g = np.mgrid[-r : r + 1, -r : r + 1, -r : r + 1]
    return (g**2).sum(axis=0) <= r * r + 0.5


@dataclass(frozen=True)
class Grid:
    """A voxel grid: voxel ``(i, j, k)`` has its centre at ``origin + voxel * (i, j, k)``."""

    origin: np.ndarray
    voxel: float
    shape: tuple

    def centres(self) -> np.ndarray:
        """(nx*ny*nz, 3) float64 voxel centres, m, in C order."""
        idx = np.indices(self.shape).reshape(3, -1).T
        return self.origin + self.voxel * idx


def make_grid(points: np.ndarray, voxel_m: float, max_cells: int, pad: int) -> Grid:
    """Grid covering the points with ``pad`` empty voxels around; the voxel grows so that the
    longest side has at most ``max_cells`` voxels."""
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    voxel = max(voxel_m, float((hi - lo).max()) / max_cells)
    shape = tuple(int(s) for s in np.ceil((hi - lo) / voxel).astype(int) + 1 + 2 * pad)
    return Grid(lo - pad * voxel, voxel, shape)


def occupancy(points: np.ndarray, grid: Grid) -> np.ndarray:
    """(nx, ny, nz) bool: voxels holding at least one point."""
    idx = np.round((np.asarray(points, np.float64) - grid.origin) / grid.voxel).astype(np.int64)
    idx = np.clip(idx, 0, np.array(grid.shape) - 1)
    occ = np.zeros(grid.shape, bool)
    occ[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    return occ


def shell_solid(occ: np.ndarray, closing_voxels: int) -> tuple[np.ndarray, float]:
    """Solid enclosed by surface voxels: dilate, fill enclosed cavities, erode back.

    Returns
    -------
    solid : (nx, ny, nz) bool
    enclosed : float
        Share of the filled volume that the filling added (0 when the shell is open).
    """
    ball = _ball(closing_voxels)
    dil = ndimage.binary_dilation(occ, ball)
    filled = ndimage.binary_fill_holes(dil)
    enclosed = float((filled & ~dil).sum()) / max(float(filled.sum()), 1.0)
    return ndimage.binary_erosion(filled, ball, border_value=0) | occ, enclosed


def carved_hull_solid(
    points: np.ndarray,
    grid: Grid,
    depth_m: np.ndarray | None,
    intr: camera.Intrinsics | None,
    margin_m: float,
    planes: list | None = None,
) -> np.ndarray:
    """Voxels inside the points' convex hull, minus those the camera saw through.

    With mirror ``planes`` ((normal, d) pairs), a voxel whose mirror image the camera saw
    through is carved too: a symmetric object is empty wherever its mirror image is.
    """
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    # The hull of a coarse resampling has few facets; the tolerance makes up for the coarseness.
    coarse, _ = voxel_downsample(pts, 4.0 * grid.voxel)
    try:
        hull = ConvexHull(coarse if len(coarse) >= 4 else pts)
    except QhullError as e:
        raise MeshingError(f"the cloud spans no volume ({str(e).splitlines()[0]})") from e
    c = grid.centres()
    eq = hull.equations
    solid = np.zeros(len(c), bool)
    lo, hi = pts.min(axis=0) - grid.voxel, pts.max(axis=0) + grid.voxel
    cand = np.flatnonzero(np.all((c >= lo) & (c <= hi), axis=1))
    for s in range(0, len(cand), 16384):
        sel = cand[s : s + 16384]
        solid[sel] = np.all(c[sel] @ eq[:, :3].T + eq[:, 3] <= grid.voxel, axis=1)
    solid = solid.reshape(grid.shape)
    if depth_m is not None and intr is not None:
        carve_free_space(solid, grid, depth_m, intr, margin_m, planes)
    return solid


def carve_free_space(
    solid: np.ndarray,
    grid: Grid,
    depth_m: np.ndarray,
    intr: camera.Intrinsics,
    margin_m: float,
    planes: list | None = None,
    table: tuple | None = None,
) -> None:
    """Empty, in place, the solid voxels the camera saw through, or whose mirror image it saw through.

    Parameters
    ----------
    solid : (nx, ny, nz) bool
        Modified in place.
    grid : Grid
    depth_m : (h, w) float, m
    intr : Intrinsics
    margin_m : float
        A voxel must lie this far in front of the observed depth to be free.
    planes : list of ((3,) float64, float), optional
        Mirror planes ``n . x + d = 0``: a symmetric object is empty wherever its mirror image is.
    table : (((3,) float64, float), float), optional
        The support plane and its tolerance: over a pixel that sees the table, everything above
        the table in front of it is free, with no margin (:func:`pipeline.free_space.above_seen_table`).
    """
    flat = solid.reshape(-1)
    idx = np.flatnonzero(flat)
    c = grid.origin + grid.voxel * np.stack(np.unravel_index(idx, grid.shape), axis=1)

    def free_at(q: np.ndarray) -> np.ndarray:
        free = in_free_space(q, depth_m, intr, margin_m)
        if table is not None:
            free |= above_seen_table(q, depth_m, intr, table[0], table[1])
        return free

    free = free_at(c)
    for n, d in planes or ():
        free |= free_at(reflect(c, np.asarray(n, np.float64), d))
    flat[idx[free]] = False


def inflated_back_points(maps, intr: camera.Intrinsics) -> np.ndarray:
    """(q, 3) float64, m: the inflated back (front plus thickness) along the ray of every region pixel.

    Parameters
    ----------
    maps : pipeline.rim_prior.InflationMaps
    intr : Intrinsics
    """
    vv, uu = np.nonzero(maps.region)
    return camera.backproject(np.c_[uu + maps.u0, vv + maps.v0], (maps.front_m + maps.thickness_m)[vv, uu], intr)


def interval_solid(
    points: np.ndarray,
    grid: Grid,
    intr: camera.Intrinsics,
    maps,
    support: tuple[np.ndarray, float],
    tolerance_m: float,
) -> np.ndarray:
    """Voxels between an object's front and its back along their viewing rays.

    The front is the observed surface (``maps.front_m``); the back is the deeper of the
    inflated back (front plus ``maps.thickness_m``) and the farthest cloud point over the pixel
    (reflections reach the true back of a symmetric object). Voxels outside the object's image
    region or below the support plane are empty.

    Parameters
    ----------
    points : (k, 3) float64, m
        The completed cloud (camera frame).
    grid : Grid
    intr : Intrinsics
    maps : pipeline.rim_prior.InflationMaps
    support : ((3,) float64, float)
        Support plane ``n . x + d = 0``, ``n`` toward the object.
    tolerance_m : float
        Slack of the interval at both ends.

    Returns
    -------
    (nx, ny, nz) bool
    """
    h, w = maps.region.shape
    far = maps.front_m + maps.thickness_m
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    pts = pts[pts[:, 2] > 1e-6]
    uv = np.round(camera.project(pts, intr)).astype(np.int64) - [maps.u0, maps.v0]
    inb = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    deepest = np.full((h, w), -np.inf)
    np.maximum.at(deepest, (uv[inb, 1], uv[inb, 0]), pts[inb, 2])
    far = np.maximum(far, ndimage.grey_dilation(deepest, size=(3, 3)))
    c = grid.centres()
    front = np.flatnonzero(c[:, 2] > 1e-6)
    cu = np.full(len(c), -1, np.int64)
    cv = np.full(len(c), -1, np.int64)
    cuv = np.round(camera.project(c[front], intr)).astype(np.int64)
    cu[front], cv[front] = cuv[:, 0] - maps.u0, cuv[:, 1] - maps.v0
    ok = (cu >= 0) & (cu < w) & (cv >= 0) & (cv < h)
    n, d = support
    ok &= c @ np.asarray(n, np.float64) + d > -0.5 * grid.voxel
    j = np.flatnonzero(ok)
    pu, pv = cu[j], cv[j]
    solid = np.zeros(len(c), bool)
    solid[j] = maps.region[pv, pu] & (c[j, 2] >= maps.front_m[pv, pu] - tolerance_m) & (c[j, 2] <= far[pv, pu] + tolerance_m)
    return solid.reshape(grid.shape)


def closed_mesh(
    points: np.ndarray,
    cfg: MeshConfig,
    depth_m: np.ndarray | None = None,
    intr: camera.Intrinsics | None = None,
    planes: list | None = None,
    inflation: tuple | None = None,
) -> tuple[np.ndarray, np.ndarray, str]:
    """A watertight mesh around a completed cloud (see the module docstring).

    Parameters
    ----------
    points : (k, 3) float64, m
    cfg : MeshConfig
    depth_m : (h, w) float, m, optional
        Observed depth, for carving the fallback solid.
    intr : Intrinsics, optional
    planes : list of ((3,) float64, float), optional
        Mirror planes of the object, for carving the mirror image of free space too.
    inflation : (pipeline.rim_prior.InflationMaps, ((3,) float64, float)), optional
        The object's inflation maps and the support plane: an open shell is then closed by
        :func:`interval_solid` instead of the convex hull.

    Returns
    -------
    vertices : (v, 3) float64, m
    faces : (f, 3) int64, outward
    method : str
        ``"shell"`` (enclosed by the points), ``"inflated"``, ``"carved_hull"`` or ``"convex_hull"``.

    Raises
    ------
    MeshingError
    """
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) < 4:
        raise MeshingError(f"{len(pts)} points cannot enclose a volume")
    try:
        hull = ConvexHull(pts)
    except QhullError as e:
        raise MeshingError(f"the cloud spans no volume ({str(e).splitlines()[0]})") from e
    if hull.volume <= 0:
        raise MeshingError("the cloud spans no volume")
    pad = cfg.closing_voxels + 3
    extent = pts
    if inflation is not None and intr is not None:
        extent = np.concatenate([pts, inflated_back_points(inflation[0], intr)])  # the grid must hold the back
    grid = make_grid(extent, cfg.voxel_m, cfg.max_cells, pad)
    occ = occupancy(pts, grid)
    solid, enclosed = shell_solid(occ, cfg.closing_voxels)
    method = "shell"
    # An open shell encloses nothing (or its solid is a crust far below the hull's volume).
    if enclosed < 0.05 or solid.sum() * grid.voxel**3 < 0.25 * hull.volume:
        if inflation is not None and intr is not None:
            maps, support = inflation
            inflated = interval_solid(pts, grid, intr, maps, support, grid.voxel)
            if depth_m is not None:
                carve_free_space(inflated, grid, depth_m, intr, cfg.free_space_margin_m, planes,
                                 (support, cfg.table_tolerance_m))
            solid = inflated | solid
            method = "inflated"
        else:
            solid = carved_hull_solid(pts, grid, depth_m, intr, cfg.free_space_margin_m, planes) | solid
            method = "carved_hull"
    field = ndimage.gaussian_filter(solid.astype(np.float64), cfg.smooth_sigma_voxels)
    field[[0, -1], :, :] = field[:, [0, -1], :] = field[:, :, [0, -1]] = 0.0
    verts, faces = marching_tetrahedra(field, 0.5, grid.origin, grid.voxel)
    if len(faces) and is_watertight(faces):
        verts, faces = _largest_shell(verts, faces)
        # Occupied voxels reach half a voxel beyond the points: move the surface back onto them
        # (unless that collapses thin parts).
        moved = verts - 0.5 * grid.voxel * vertex_normals(verts, faces)
        if signed_volume(moved, faces) > 0.5 * signed_volume(verts, faces):
            verts = moved
        return verts, faces, method
    # Last resort: the convex hull is closed by construction.
    hv = pts[hull.vertices]
    remap = {v: i for i, v in enumerate(hull.vertices)}
    hf = np.vectorize(remap.get)(hull.simplices).astype(np.int64)
    # Orient hull facets outward.
    tri = hv[hf]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    out = np.einsum("ij,ij->i", nrm, tri.mean(axis=1) - hv.mean(axis=0)) < 0
    hf[out] = hf[out][:, ::-1]
    return hv, hf, "convex_hull"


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


def _largest_shell(verts: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Keep the connected surface enclosing the largest volume; drop unused vertices."""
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
        np.einsum("ni,nj->nij", a, a) + np.einsum("ni,nj->nij", b, b) + np.einsum("ni,nj->nij", c, c)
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
        bbox_min_m=lo, bbox_size_m=hi - lo, obb_size_m=proj.max(axis=0) - proj.min(axis=0),
        volume_m3=float(vol), centroid_m=ref + cen_rel, principal_axes=axes,
        principal_moments_kg_m2=moments, mass_kg=float(vol * density_kg_m3),
    )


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
    from pipeline.shape_similarity import sample_surface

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
    verts, fcs = _largest_shell(verts, fcs)
    return verts - 0.5 * grid.voxel * vertex_normals(verts, fcs), fcs
