"""Sketch-based geometry extraction (Algorithm 1 of Desingh et al.) of one annotated object, end to end.

strokes (2D) -> lifted 3D strokes -> hull + AABB-tree selection -> support-plane removal ->
cluster cleaning -> symmetry planes (refined) and reflection -> support footprint -> MLS ->
closed mesh (inflated silhouette, rim prior, resting point) and its properties -> closure
(mesh samples where the cloud still has holes). Failures raise
:class:`ExtractionError` with a short code (``FAILURES``).

The completed cloud keeps, per point, where it came from (``SOURCE_*``): observed, reflected
through a symmetry plane, added on the support footprint, or closure. The paper's algorithm
is observed + reflected (with ``support.enabled = closure.enabled = False``,
``selection.hull_view_extension = selection.hull_back_extension_m = 0`` and
``reflection.refine = False``: ``jobs.build_catalogue.paper_config``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from pipeline import aabb_tree, camera, free_space, meshing, mls, reflection, rim_prior, selection, strokes, support_completion
from pipeline.catalogue_config import CatalogueConfig
from pipeline.voxel_grid import voxel_downsample

GEOMETRIC, SYMMETRY = "geometric", "symmetry"
# Where each point of the completed cloud comes from (the ``source`` property of points PLYs).
SOURCE_OBSERVED, SOURCE_REFLECTED, SOURCE_SUPPORT, SOURCE_CLOSURE = 0, 1, 2, 3
SOURCE_NAMES = ("observed", "reflected", "support", "closure")
FAILURES = {
    "no_geometric_stroke": "the annotation has no geometric stroke",
    "strokes_off_image": "a stroke lies entirely off the image",
    "no_depth_under_strokes": "too few stroke points found depth on an object",
    "degenerate_hull": "the geometric strokes' 3D points span no volume",
    "empty_segment": "too few cloud points were selected",
    "meshing_failed": "no closed mesh could be made",
}


class ExtractionError(ValueError):
    """An annotation that cannot be processed; ``code`` is a key of ``FAILURES``."""

    def __init__(self, code: str, message: str):
        if code not in FAILURES:
            raise KeyError(f"unknown failure code {code!r}")
        super().__init__(message)
        self.code = code


@dataclass
class Extraction:
    """Everything extracted for one annotation (camera frame, metres).

    Attributes
    ----------
    points_cam : (n, 3) float64
        The completed, smoothed cloud (what ``points/<annotation_id>.ply`` holds).
    normals_cam : (n, 3) float64
        Unit normals of the MLS surface (or the mesh, for closure points) at those points.
    points_source : (n,) uint8
        ``SOURCE_*`` of each point.
    segment_cam : (s, 3) float64
        The selected observed points (after support-plane removal and cleaning).
    reflected_cam : (r, 3) float64
        Points added by reflection (free-space consistent).
    support_cam : (q, 3) float64
        Points added on the contact footprint.
    closure_cam : (c, 3) float64
        Mesh samples added where the cloud had holes.
    strokes : list of LiftedStroke
    planes : list of SymmetryPlane
        Accepted mirror planes.
    all_planes : list of (int, SymmetryPlane, ReflectionStats)
        Every fitted plane with its stroke index and what its reflection did.
    support_plane : tuple of (3,) float64, float
        The (locally refined) support plane ``n . x + d = 0``.
    mesh_vertices : (v, 3) float64
    mesh_faces : (f, 3) int64
    mesh_method : str
    properties : MeshProperties
    warnings : list of str
    timings_s : dict
    """

    points_cam: np.ndarray
    normals_cam: np.ndarray
    points_source: np.ndarray
    segment_cam: np.ndarray
    reflected_cam: np.ndarray
    support_cam: np.ndarray
    closure_cam: np.ndarray
    strokes: list
    planes: list
    all_planes: list
    support_plane: tuple
    mesh_vertices: np.ndarray
    mesh_faces: np.ndarray
    mesh_method: str
    properties: meshing.MeshProperties
    warnings: list = field(default_factory=list)
    timings_s: dict = field(default_factory=dict)


def sample_surface_with_faces(
    vertices: np.ndarray, faces: np.ndarray, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Area-uniform samples (n, 3) of a mesh and the face (n,) each lies on."""
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    f = rng.choice(len(tri), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    w = np.stack([1 - s, s * (1 - r2), s * r2], axis=1)
    return np.einsum("nk,nkj->nj", w, tri[f]), f


def _roi(all_uv: np.ndarray, width: int, height: int, margin: int) -> tuple[int, int, int, int]:
    lo = np.floor(all_uv.min(axis=0)).astype(int) - margin
    hi = np.ceil(all_uv.max(axis=0)).astype(int) + margin + 1
    return max(lo[0], 0), max(lo[1], 0), min(hi[0], width), min(hi[1], height)


def extract_object(
    stroke_list: list[tuple[str, np.ndarray]],
    cloud_cam: np.ndarray,
    intr: camera.Intrinsics,
    plane_normal_cam: np.ndarray,
    plane_d: float,
    cfg: CatalogueConfig,
    rng: np.random.Generator,
) -> Extraction:
    """Extract one object from its strokes.

    Parameters
    ----------
    stroke_list : list of (kind, (k, 2) float64 px)
        The annotation's strokes, ``kind`` in {"geometric", "symmetry"}.
    cloud_cam : (h, w, 3) float64, m
        Organised cloud of the image (:func:`pipeline.camera.organized_cloud`), NaN = no reading.
    intr : Intrinsics
    plane_normal_cam, plane_d : (3,) float64, float (m)
        Support plane in the camera frame, normal pointing toward the objects (world +z).
    cfg : CatalogueConfig
    rng : numpy.random.Generator
        Drives the sampling of the mesh surface for the closure points.

    Raises
    ------
    ExtractionError
    """
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    warnings: list[str] = []
    h, w = cloud_cam.shape[:2]
    depth_m = np.nan_to_num(cloud_cam[..., 2], nan=0.0)

    # ---- strokes inside the image
    kept = []
    for i, (kind, uv) in enumerate(stroke_list):
        uv = np.asarray(uv, np.float64).reshape(-1, 2)
        inside = strokes.inside_image(uv, w, h)
        if not inside.any():
            raise ExtractionError(
                "strokes_off_image", f"stroke {i} ({kind}) has none of its {len(uv)} points inside the {w}x{h} image"
            )
        if not inside.all():
            warnings.append(f"stroke {i}: {int((~inside).sum())} of {len(uv)} points off the image dropped")
        kept.append((kind, uv[inside]))
    if not any(kind == GEOMETRIC for kind, _ in kept):
        raise ExtractionError("no_geometric_stroke", f"the annotation's {len(kept)} strokes include no geometric stroke")

    # ---- region of interest, support plane refined on the table around it
    sc = cfg.selection
    all_uv = np.concatenate([uv for _, uv in kept])
    u0, v0, u1, v1 = _roi(all_uv, w, h, max(sc.roi_margin_px, cfg.strokes.snap_radius_px + 2))
    crop = cloud_cam[v0:v1, u0:u1]
    pu0, pv0, pu1, pv1 = _roi(all_uv, w, h, max(u1 - u0, v1 - v0) // 2)
    around = cloud_cam[pv0:pv1, pu0:pu1].reshape(-1, 3)
    around = around[np.isfinite(around).all(axis=1)]
    n_plane, d_plane = selection.refine_plane(around, plane_normal_cam, plane_d, sc.plane_refine_band_m)
    heights = strokes.support_heights(crop, n_plane, d_plane)
    stable = strokes.stable_depth(crop[..., 2], cfg.strokes.depth_edge_m / 3.0)
    timings["prepare"] = time.perf_counter() - t0

    # ---- lift strokes
    t = time.perf_counter()
    lifted = []
    off = np.array([u0, v0], np.float64)
    for kind, uv in kept:
        ls = strokes.lift_stroke(kind, uv - off, crop, heights, cfg.strokes, stable)
        ls.uv = uv
        ls.snapped_uv = ls.snapped_uv + off.astype(np.int64)
        lifted.append(ls)
    geo = [s for s in lifted if s.kind == GEOMETRIC]
    geo_pts = np.concatenate([s.points for s in geo])
    n_valid = int(sum(int(s.valid.sum()) for s in geo))
    n_total = int(sum(len(s.valid) for s in geo))
    if n_valid < 4:
        raise ExtractionError(
            "no_depth_under_strokes",
            f"{n_valid} of {n_total} geometric stroke points found depth on an object within "
            f"{cfg.strokes.snap_radius_px} px (off the support plane)",
        )
    timings["strokes"] = time.perf_counter() - t

    # ---- selection: hull of the geometric strokes, or near them; off the support plane
    t = time.perf_counter()
    # The hull of the strokes, stretched toward the camera (0 = the paper's plain hull): strokes
    # all on one flat face span a volume once stretched; collinear strokes never do.
    hull_pts = geo_pts
    if sc.hull_view_extension > 0 or sc.hull_back_extension_m > 0:
        extent = float(np.linalg.norm(geo_pts.max(axis=0) - geo_pts.min(axis=0)))
        hull_pts = selection.extend_along_rays(geo_pts, sc.hull_view_extension * extent, sc.hull_back_extension_m)
    try:
        hull = selection.convex_hull(hull_pts, sc.min_hull_thickness_m)
    except selection.DegenerateHullError as e:
        raise ExtractionError("degenerate_hull", str(e)) from e
    a, b = aabb_tree.polyline_segments([p for s in geo for p in s.pieces])
    tree = aabb_tree.build(a, b)
    pts = crop.reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(axis=1)]
    sel = selection.select_points(pts, tree, hull, sc.epsilon_m, sc.hull_tolerance_m)
    seg = pts[sel]
    seg = seg[selection.above_plane(seg, n_plane, d_plane, sc.plane_clearance_m)]
    seg, _ = voxel_downsample(seg, cfg.reflection.voxel_m)
    if len(seg):
        outlines = [s.uv for s in geo if selection.closed_outline(s.uv)]
        protected = None
        if outlines:
            seg_uv = camera.project(seg, intr)
            protected = np.any([selection.inside_polygon(seg_uv, o) for o in outlines], axis=0)
        seg = seg[selection.keep_large_components(seg, sc.component_radius_m, sc.min_component_fraction, protected)]
    if len(seg) < sc.min_segment_points:
        raise ExtractionError(
            "empty_segment", f"{len(seg)} points selected (need {sc.min_segment_points}); hull volume "
            f"{hull.volume * 1e6:.1f} cm^3"
        )
    timings["selection"] = time.perf_counter() - t

    # ---- symmetry planes and reflection
    t = time.perf_counter()
    seg_normals = mls.estimate_normals(seg, 16, viewpoint=np.zeros(3))
    seg_tree = cKDTree(seg)
    planes, fitted_idx = [], []
    for i, s in enumerate(lifted):
        if s.kind != SYMMETRY:
            continue
        sp = s.points
        nrm, wts = None, None
        if len(sp):
            # Normals where the stroke crosses the observed surface; weights favour points the
            # camera sees squarely (depth at grazing angles, near silhouettes, is poor).
            dist, j = seg_tree.query(sp)
            near = dist < 0.005
            if near.sum() >= 3:
                sp = sp[near]
                nrm = seg_normals[j[near]]
                view = sp / np.linalg.norm(sp, axis=1, keepdims=True)
                wts = np.clip(np.abs(np.einsum("ij,ij->i", nrm, view)), 0.05, 1.0)
        try:
            pl = reflection.fit_symmetry_plane(sp, cfg.reflection, nrm, up=n_plane, weights=wts)
            # Only a plane the stroke already makes plausible is refined (refinement must not
            # rescue a wrong plane into acceptance).
            if cfg.reflection.refine and float(np.mean(reflection.reflect_into_free_space(
                    seg, pl, depth_m, intr, cfg.reflection)[1])) <= cfg.reflection.max_free_space_fraction:
                pl = reflection.refine_symmetry_plane(pl, seg, sp, depth_m, intr, cfg.reflection)
            planes.append(pl)
            fitted_idx.append(i)
        except reflection.DegenerateStrokeError as e:
            warnings.append(f"stroke {i} (symmetry): {e}; not used")
    completed, source, stats = reflection.complete_by_symmetry(seg, planes, depth_m, intr, cfg.reflection)
    accepted, all_planes = [], []
    for i, pl, st in zip(fitted_idx, planes, stats):
        all_planes.append((i, pl, st))
        if st.accepted:
            accepted.append(pl)
        else:
            warnings.append(
                f"stroke {i} (symmetry): plane rejected, {st.free_space_fraction:.0%} of its reflections "
                "lie in observed free space"
            )
    reflected = completed[source > 0]
    timings["reflection"] = time.perf_counter() - t

    # ---- contact footprint on the support plane
    t = time.perf_counter()
    spc = cfg.support
    support_pts = np.zeros((0, 3))
    if spc.enabled:
        nrm = mls.estimate_normals(completed, 16)
        support_pts = support_completion.contact_footprint(
            completed, n_plane, d_plane, spc.contact_height_m, spc.spacing_m, spc.min_contact_points,
            normals=nrm, wall_max_cos=spc.wall_max_cos,
        )
        support_pts = support_pts[~free_space.in_free_space(support_pts, depth_m, intr, cfg.reflection.free_space_margin_m)]
        support_pts = support_completion.drop_seen_table(
            support_pts, completed, depth_m, intr, spc.seen_tolerance_m, spc.wall_gap_m
        )
    cloud = np.concatenate([completed, support_pts])
    labels = np.concatenate([np.minimum(source, SOURCE_REFLECTED), np.full(len(support_pts), SOURCE_SUPPORT)])
    timings["support"] = time.perf_counter() - t

    # ---- moving least squares
    t = time.perf_counter()
    mc = cfg.mls
    inl = mls.statistical_inliers(cloud, mc.statistical_k, mc.statistical_std)
    smooth, keep, normals = mls.mls_project(cloud[inl], mc)
    if len(smooth) < sc.min_segment_points:
        raise ExtractionError("empty_segment", f"{len(smooth)} points survived moving least squares")
    out_pts, out_lab = voxel_downsample(smooth, cfg.output_voxel_m, labels[inl][keep])
    _, j = cKDTree(smooth).query(out_pts)
    out_nrm = normals[j]
    timings["mls"] = time.perf_counter() - t

    # ---- closed mesh and properties (where the cloud has holes: the inflated silhouette, the rim
    # prior, the resting point)
    t = time.perf_counter()
    guess = np.zeros((0, 3))
    if cfg.closure.enabled and cfg.closure.rim_reflection and len(accepted) <= cfg.closure.rim_max_planes:
        guess = rim_prior.back_guess(out_pts, seg, depth_m, intr, (n_plane, d_plane), cfg.closure.gap_m,
                                     cfg.mesh.free_space_margin_m)
    if spc.enabled and spc.resting_point:
        rest = support_completion.resting_point(out_pts, n_plane, d_plane, spc.contact_height_m)
        rest = rest[~free_space.in_free_space(rest, depth_m, intr, cfg.reflection.free_space_margin_m)]
        guess = np.concatenate([guess, rest])
    inflation = None
    if cfg.mesh.solid == "inflated":
        maps = rim_prior.inflation_maps(seg, intr, cfg.reflection.voxel_m, cfg.mesh.cavity_depth_m)
        inflation = (maps, (n_plane, d_plane)) if maps is not None else None
    try:
        verts, faces, method = meshing.closed_mesh(
            np.concatenate([out_pts, guess]), cfg.mesh, depth_m, intr, [(p.normal, p.d) for p in accepted], inflation
        )
        props = meshing.mesh_properties(verts, faces, cfg.mesh.density_kg_m3)
    except meshing.MeshingError as e:
        raise ExtractionError("meshing_failed", str(e)) from e
    timings["mesh"] = time.perf_counter() - t

    # ---- closure: mesh samples where nothing else completed the cloud
    t = time.perf_counter()
    closure = np.zeros((0, 3))
    if cfg.closure.enabled:
        tri = verts[faces]
        fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        area = float(0.5 * np.linalg.norm(fn, axis=1).sum())
        n_samples = int(min(200000, max(100, area / cfg.closure.spacing_m**2)))
        samples, face_idx = sample_surface_with_faces(verts, faces, n_samples, rng)
        far = cKDTree(out_pts).query(samples)[0] > cfg.closure.gap_m
        closure, _ = voxel_downsample(samples[far], cfg.output_voxel_m)
        cn = fn[face_idx[far]]
        cn /= np.maximum(np.linalg.norm(cn, axis=1, keepdims=True), 1e-30)
        if len(closure):
            _, j = cKDTree(samples[far]).query(closure)
            closure_nrm = cn[j]
        else:
            closure_nrm = np.zeros((0, 3))
        out_pts = np.concatenate([out_pts, closure])
        out_nrm = np.concatenate([out_nrm, closure_nrm])
        out_lab = np.concatenate([out_lab, np.full(len(closure), SOURCE_CLOSURE)])
    timings["closure"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t0
    return Extraction(
        points_cam=out_pts, normals_cam=out_nrm, points_source=out_lab.astype(np.uint8), segment_cam=seg,
        reflected_cam=reflected, support_cam=support_pts, closure_cam=closure, strokes=lifted, planes=accepted,
        all_planes=all_planes, support_plane=(n_plane, d_plane), mesh_vertices=verts, mesh_faces=faces,
        mesh_method=method, properties=props, warnings=warnings, timings_s=timings,
    )
