"""Closed (watertight) triangle meshes from completed point clouds, and their physical properties.

The cloud is voxelised; the surface voxels are closed (dilation), their enclosed interior
filled, and eroded back. When the shell is open (an unseen side left a hole, so nothing is
enclosed, or what is filled is a thin crust) the solid is instead made from what the camera
constrains: either, pixel by pixel, the voxels between the observed front and the deeper of
the inflated back (:func:`plausible.pipeline.catalogue.rim_prior.inflation_maps`) and the farthest cloud point
(:func:`interval_solid`, the default), or the voxels inside the cloud's convex hull; in both
cases minus what the camera saw through, directly or mirrored through the accepted symmetry
planes (free-space carving with the observed depth). The convex hull fills every concavity
hidden from the camera (between a teddy's limbs, under a mug's handle); the interval solid
keeps what the silhouette keeps apart. The occupancy is smoothed and iso-surfaced by
marching tetrahedra (:mod:`plausible.pipeline.geometry.mesh`); the grid is padded with empty voxels, so
the surface never touches its border.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError

from plausible.pipeline.catalogue.config import MeshConfig
from plausible.pipeline.catalogue.free_space import above_seen_table, in_free_space
from plausible.pipeline.catalogue.reflection import reflect
from plausible.pipeline.geometry import camera, checks
from plausible.pipeline.geometry.mesh import (
    MeshingError,
    is_watertight,
    largest_shell,
    marching_tetrahedra,
    signed_volume,
    vertex_normals,
)
from plausible.pipeline.geometry.transforms import transform_points
from plausible.pipeline.geometry.voxel_grid import Grid, make_grid, occupancy, shell_solid, voxel_downsample


# --------------------------------------------------------------------------- solids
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
    pts = checks.points("points", points)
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
    frame: np.ndarray | None = None,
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
        the table in front of it is free, with no margin
        (:func:`plausible.pipeline.catalogue.free_space.above_seen_table`).
    frame : (4, 4) float64, optional
        The camera of ``depth_m`` is another view: this maps the grid's frame to that camera's (``table``, when
        given, is in that camera's frame).
    """

    def free_at(q: np.ndarray) -> np.ndarray:  # q in the grid's frame (a mirror image too)
        if frame is not None:
            q = transform_points(frame, q)
        free = in_free_space(q, depth_m, intr, margin_m)
        if table is not None:
            free |= above_seen_table(q, depth_m, intr, table[0], table[1])
        return free

    def free_or_mirrored(c: np.ndarray) -> np.ndarray:
        free = free_at(c)
        for n, d in planes or ():
            free |= free_at(reflect(c, np.asarray(n, np.float64), d))
        return free

    empty_where(solid, grid, free_or_mirrored)


def empty_where(solid: np.ndarray, grid: Grid, where) -> None:
    """Empty, in place, the solid voxels whose centres ``where(centres (k, 3) m) -> (k,) bool`` picks.

    Parameters
    ----------
    solid : (nx, ny, nz) bool
        Modified in place.
    grid : Grid
    where : callable
    """
    flat = solid.reshape(-1)
    idx = np.flatnonzero(flat)
    flat[idx[where(grid.origin + grid.voxel * np.stack(np.unravel_index(idx, grid.shape), axis=1))]] = False


def inflated_back_points(maps, intr: camera.Intrinsics) -> np.ndarray:
    """(q, 3) float64, m: the inflated back (front plus thickness) along the ray of every region pixel.

    Parameters
    ----------
    maps : plausible.pipeline.catalogue.rim_prior.InflationMaps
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
    maps : plausible.pipeline.catalogue.rim_prior.InflationMaps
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
    pts = checks.points("points", points)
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
    solid[j] = (
        maps.region[pv, pu] & (c[j, 2] >= maps.front_m[pv, pu] - tolerance_m) & (c[j, 2] <= far[pv, pu] + tolerance_m)
    )
    return solid.reshape(grid.shape)


def closed_mesh(
    points: np.ndarray,
    cfg: MeshConfig,
    depth_m: np.ndarray | None = None,
    intr: camera.Intrinsics | None = None,
    planes: list | None = None,
    inflation: tuple | None = None,
    views: tuple = (),
    outside=None,
    solid_of=None,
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
    inflation : (plausible.pipeline.catalogue.rim_prior.InflationMaps, ((3,) float64, float)), optional
        The object's inflation maps and the support plane: an open shell is then closed by
        :func:`interval_solid` instead of the convex hull.
    views : tuple of plausible.pipeline.catalogue.fused.OtherView
        Other posed views of the scene: what closes an open shell is carved by what each saw through too.
    outside : callable, optional
        ``outside(points (k, 3) m) -> (k,) bool``: where the object cannot be
        (:func:`plausible.pipeline.catalogue.outline.outside_view`); the solid's voxels there are emptied,
        whichever way it was made.
    solid_of : callable, optional
        ``solid_of(points (k, 3) m) -> (k,) bool``: the object's own solid when it is known (a body of
        revolution: :func:`plausible.pipeline.catalogue.revolution.inside`); an open shell is then closed by
        it, minus free space, in place of the convex hull (a bottle's shoulder, a bowl's flared wall).

    Returns
    -------
    vertices : (v, 3) float64, m
    faces : (f, 3) int64, outward
    method : str
        ``"shell"`` (enclosed by the points), ``"inflated"``, ``"carved_hull"``, ``"revolved"`` (``solid_of``) or
        ``"convex_hull"``.

    Raises
    ------
    MeshingError
    ValueError
        When ``points`` is not (k, 3).
    """
    pts = checks.points("points", points)
    pts = pts[np.isfinite(pts).all(axis=1)]
    hull = _volume_hull(pts)
    solid, grid, method = _solid(pts, hull, cfg, depth_m, intr, planes, inflation, views, solid_of)
    if outside is not None:
        empty_where(solid, grid, outside)
    surface = _iso_surface(solid, grid, cfg.smooth_sigma_voxels)
    if surface is not None:
        return (*surface, method)
    return (*_outward_hull(pts, hull), "convex_hull")  # last resort: the convex hull is closed by construction


def _volume_hull(pts: np.ndarray) -> ConvexHull:
    """The convex hull of the finite points (k, 3); MeshingError when they span no volume."""
    if len(pts) < 4:
        raise MeshingError(f"{len(pts)} points cannot enclose a volume")
    try:
        hull = ConvexHull(pts)
    except QhullError as e:
        raise MeshingError(f"the cloud spans no volume ({str(e).splitlines()[0]})") from e
    if hull.volume <= 0:
        raise MeshingError("the cloud spans no volume")
    return hull


def _solid(
    pts: np.ndarray,
    hull: ConvexHull,
    cfg: MeshConfig,
    depth_m: np.ndarray | None,
    intr: camera.Intrinsics | None,
    planes: list | None,
    inflation: tuple | None,
    views: tuple = (),
    solid_of=None,
) -> tuple[np.ndarray, Grid, str]:
    """The occupancy (nx, ny, nz) bool of the object on its grid, and how it was made: the closed
    shell of the points (``"shell"``), or when the shell is open (it encloses nothing, or a crust
    far below the hull's volume) the shell with the :func:`interval_solid` (``"inflated"``, with
    ``inflation``), the object's own solid ``solid_of`` minus free space (``"revolved"``) or the
    :func:`carved_hull_solid` (``"carved_hull"``) added."""
    extent = pts
    if inflation is not None and intr is not None:
        extent = np.concatenate([pts, inflated_back_points(inflation[0], intr)])  # the grid must hold the back
    grid = make_grid(extent, cfg.voxel_m, cfg.max_cells, cfg.closing_voxels + 3)
    solid, enclosed = shell_solid(occupancy(pts, grid), cfg.closing_voxels)
    if not (enclosed < 0.05 or solid.sum() * grid.voxel**3 < 0.25 * hull.volume):
        return solid, grid, "shell"
    if inflation is None or intr is None:
        if solid_of is not None:
            carved, method = solid_of(grid.centres()).reshape(grid.shape), "revolved"
            if depth_m is not None and intr is not None:
                carve_free_space(carved, grid, depth_m, intr, cfg.free_space_margin_m, planes)
        else:
            carved = carved_hull_solid(pts, grid, depth_m, intr, cfg.free_space_margin_m, planes)
            method = "carved_hull"
        for v in views:
            carve_free_space(carved, grid, v.depth_m, v.intrinsics, cfg.free_space_margin_m, frame=v.T_view_cam)
        return carved | solid, grid, method
    maps, support = inflation
    inflated = interval_solid(pts, grid, intr, maps, support, grid.voxel)
    if depth_m is not None:
        carve_free_space(
            inflated, grid, depth_m, intr, cfg.free_space_margin_m, planes, (support, cfg.table_tolerance_m)
        )
    return inflated | solid, grid, "inflated"


def _iso_surface(solid: np.ndarray, grid: Grid, smooth_sigma_voxels: float) -> tuple[np.ndarray, np.ndarray] | None:
    """The watertight surface (vertices (v, 3) m, faces (f, 3) int64) of the smoothed occupancy,
    its largest shell moved back half a voxel onto the points (unless that collapses thin parts);
    None when marching tetrahedra gives no closed surface."""
    field = ndimage.gaussian_filter(solid.astype(np.float64), smooth_sigma_voxels)
    field[[0, -1], :, :] = field[:, [0, -1], :] = field[:, :, [0, -1]] = 0.0
    verts, faces = marching_tetrahedra(field, 0.5, grid.origin, grid.voxel)
    if not (len(faces) and is_watertight(faces)):
        return None
    verts, faces = largest_shell(verts, faces)
    # Occupied voxels reach half a voxel beyond the points: move the surface back onto them.
    moved = verts - 0.5 * grid.voxel * vertex_normals(verts, faces)
    if signed_volume(moved, faces) > 0.5 * signed_volume(verts, faces):
        verts = moved
    return verts, faces


def _outward_hull(pts: np.ndarray, hull: ConvexHull) -> tuple[np.ndarray, np.ndarray]:
    """The convex hull as a mesh: its vertices (v, 3) and facets (f, 3) int64 turned outward."""
    hv = pts[hull.vertices]
    remap = {v: i for i, v in enumerate(hull.vertices)}
    hf = np.vectorize(remap.get)(hull.simplices).astype(np.int64)
    tri = hv[hf]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    out = np.einsum("ij,ij->i", nrm, tri.mean(axis=1) - hv.mean(axis=0)) < 0
    hf[out] = hf[out][:, ::-1]
    return hv, hf
