"""Sketch-based geometry extraction (Algorithm 1 of Desingh et al.) of one annotated object, end to end.

strokes (2D) -> lifted 3D strokes -> hull + AABB-tree selection -> support-plane removal ->
cluster cleaning -> the silhouette (the selection grown over the object's readings) -> box or prism ->
symmetry planes (refined) and reflection, or a body of revolution -> what lies outside the silhouette
refused or trimmed -> support footprint -> MLS ->
closed mesh (inflated silhouette, rim prior, resting point) and its properties -> closure
(mesh samples where the cloud still has holes). Failures raise
:class:`ExtractionError` with a short code (``FAILURES``).

The completed cloud keeps, per point, where it came from (``SOURCE_*``): observed, reflected
through a symmetry plane, added on the support footprint, revolved, or closure. The paper's algorithm
is observed + reflected (with ``support.enabled = closure.enabled = outline.enabled = box.enabled =
revolution.enabled = False``, ``selection.hull_view_extension = selection.hull_back_extension_m = 0`` and
``reflection.refine = False``: ``plausible.jobs.catalogue.job.paper_config``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from plausible.pipeline.catalogue import (
    box_prior,
    free_space,
    fused,
    meshing,
    mls,
    outline,
    reflection,
    revolution,
    rim_prior,
    selection,
    strokes,
    support_completion,
)
from plausible.pipeline.catalogue.config import CatalogueConfig
from plausible.pipeline.geometry import aabb_tree, camera, checks
from plausible.pipeline.geometry.mesh import MeshingError, MeshProperties, mesh_properties
from plausible.pipeline.geometry.sampling import sample_surface_with_faces
from plausible.pipeline.geometry.voxel_grid import voxel_downsample

GEOMETRIC, SYMMETRY = "geometric", "symmetry"
# Where each point of the completed cloud comes from (the ``source`` property of points PLYs).
SOURCE_OBSERVED, SOURCE_REFLECTED, SOURCE_SUPPORT, SOURCE_CLOSURE, SOURCE_REVOLVED = 0, 1, 2, 3, 4
SOURCE_NAMES = ("observed", "reflected", "support", "closure", "revolved")
_REVOLVED_CODE = 1 << 20  # ``source`` of revolved points before the labels (reflections count planes from 1)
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
    fused_points : int
        Points the surface fused from the other views added to the selected ones (0 without one).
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
    properties: MeshProperties
    warnings: list = field(default_factory=list)
    timings_s: dict = field(default_factory=dict)
    fused_points: int = 0


@dataclass
class _State:
    """What the stages of :func:`extract_object` read and pass on, camera frame, metres (``uv``: image px).

    The first eight attributes are the inputs of :func:`extract_object`; each other one is empty (``None``,
    ``[]``) until the stage that sets it has run (see the stages' docstrings, in ``STAGES`` order).
    """

    stroke_list: list
    cloud_cam: np.ndarray
    intr: camera.Intrinsics
    plane_normal_cam: np.ndarray
    plane_d: float
    cfg: CatalogueConfig
    rng: np.random.Generator
    fused_cam: np.ndarray | None = None  # (f, 3) m: the surface fused from several views, or None
    views: tuple = ()  # fused.OtherView of the other posed images, for carving the closed mesh
    depth_m: np.ndarray = field(init=False)  # (h, w) float64 m, 0 = no reading
    warnings: list[str] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    kept: list = field(default_factory=list)  # (kind, (k, 2) float64 px) of each stroke, inside the image
    outlines: list = field(default_factory=list)  # (m, 2) float64 px: the closed outlines among the geometric ones
    crop: np.ndarray | None = None  # (h', w', 3) m: the organised cloud of the region of interest
    roi_offset: np.ndarray | None = None  # (2,) float64 px: the region's top-left pixel (u0, v0)
    plane: tuple | None = None  # the refined support plane n . x + d = 0: ((3,) float64, float m)
    heights: np.ndarray | None = None  # (h', w') m: the crop's height above ``plane``
    stable: np.ndarray | None = None  # (h', w') bool: the crop's readings that are no flying pixels
    lifted: list = field(default_factory=list)  # LiftedStroke per kept stroke
    geometric: list = field(default_factory=list)  # the geometric ones
    geometric_pts: np.ndarray | None = None  # (g, 3) m: their 3D points
    hull: selection.Hull | None = None
    segment: np.ndarray | None = None  # (s, 3) m: the selected, cleaned observed points
    view_segment: np.ndarray | None = None  # (s', 3) m: those of the annotated view alone (before fusion)
    fused_object: np.ndarray | None = None  # (o, 3) m: the object's points on the fused surface alone
    fused_points: int = 0  # of those, the ones the fused surface of the other views added
    silhouette: outline.Silhouette | None = None  # the object's image region (None: ``outline.enabled`` off)
    revolution_fit: revolution.RevolutionFit | None = None  # the accepted body of revolution, or None
    box: box_prior.Box | box_prior.Prism | None = None  # the box (or upright prism) the segment shows, if any
    fitted: list = field(default_factory=list)  # (stroke index, SymmetryPlane) per fitted symmetry stroke
    completed: np.ndarray | None = None  # (s + r, 3) m: segment and its accepted reflections
    source: np.ndarray | None = None  # (s + r,) int: 0 observed, > 0 reflected
    accepted: list = field(default_factory=list)  # accepted SymmetryPlane
    all_planes: list = field(default_factory=list)  # (stroke index, SymmetryPlane, ReflectionStats)
    reflected: np.ndarray | None = None  # (r, 3) m
    support_pts: np.ndarray | None = None  # (q, 3) m: contact footprint points
    cloud: np.ndarray | None = None  # (s + r + q, 3) m: completed + support_pts ...
    labels: np.ndarray | None = None  # ... and their SOURCE_*
    points: np.ndarray | None = None  # (n, 3) m: the output cloud (after MLS, then + closure) ...
    normals: np.ndarray | None = None  # ... (n, 3) its unit normals ...
    point_labels: np.ndarray | None = None  # ... (n,) its SOURCE_*
    mesh: tuple | None = None  # (vertices (v, 3) m, faces (f, 3) int64, method str)
    properties: MeshProperties | None = None
    closure: np.ndarray | None = None  # (c, 3) m: mesh samples added

    def __post_init__(self):
        self.depth_m = np.nan_to_num(self.cloud_cam[..., 2], nan=0.0)


def _keep_strokes_inside_image(st: _State) -> None:
    """Drop the stroke points that lie off the image.

    Reads ``stroke_list`` and the image size (``cloud_cam``). Sets ``kept``: (kind, (k, 2) float64 px)
    per stroke, image pixel coordinates, and ``outlines``: the closed outlines drawn among the geometric ones
    (:func:`plausible.pipeline.catalogue.selection.drawn_outlines`); appends a warning for each stroke that
    lost points.

    Raises
    ------
    ExtractionError
        ``strokes_off_image`` when a stroke has no point inside; ``no_geometric_stroke`` when none is geometric.
    """
    h, w = st.cloud_cam.shape[:2]
    for i, (kind, uv) in enumerate(st.stroke_list):
        uv = checks.pixels(f"stroke {i} ({kind})", uv)
        inside = strokes.inside_image(uv, w, h)
        if not inside.any():
            raise ExtractionError(
                "strokes_off_image", f"stroke {i} ({kind}) has none of its {len(uv)} points inside the {w}x{h} image"
            )
        if not inside.all():
            st.warnings.append(f"stroke {i}: {int((~inside).sum())} of {len(uv)} points off the image dropped")
        st.kept.append((kind, uv[inside]))
    if not any(kind == GEOMETRIC for kind, _ in st.kept):
        raise ExtractionError(
            "no_geometric_stroke", f"the annotation's {len(st.kept)} strokes include no geometric stroke"
        )
    st.outlines = selection.drawn_outlines([uv for kind, uv in st.kept if kind == GEOMETRIC])


def _prepare_region(st: _State) -> None:
    """Crop the region of interest; refine the support plane on the table around it.

    Reads ``kept``, ``cloud_cam``, ``plane_normal_cam`` and ``plane_d``. Sets ``crop`` ((h', w', 3) m, the
    organised cloud of the strokes' bounding box padded by ``selection.roi_margin_px``, or by
    ``strokes.snap_radius_px + selection.roi_snap_pad_px`` if more), ``roi_offset`` ((2,) px, its top-left
    pixel), ``plane`` (the support plane refined on the readings of the bounding box padded by the crop's
    longer side // ``selection.plane_window_divisor``, camera frame, d in m), ``heights`` ((h', w') m above
    that plane) and ``stable`` ((h', w') bool, readings within ``strokes.depth_edge_m /
    strokes.stable_step_divisor`` of their 3x3 median).
    """
    cfg, sc = st.cfg, st.cfg.selection
    h, w = st.cloud_cam.shape[:2]
    all_uv = np.concatenate([uv for _, uv in st.kept])
    margin = max(sc.roi_margin_px, cfg.strokes.snap_radius_px + sc.roi_snap_pad_px)
    u0, v0, rw, rh = camera.region_of_interest(all_uv, w, h, margin)
    st.crop = st.cloud_cam[v0 : v0 + rh, u0 : u0 + rw]
    st.roi_offset = np.array([u0, v0], np.float64)
    pu0, pv0, pw, ph = camera.region_of_interest(all_uv, w, h, max(rw, rh) // sc.plane_window_divisor)
    around = st.cloud_cam[pv0 : pv0 + ph, pu0 : pu0 + pw].reshape(-1, 3)
    around = around[np.isfinite(around).all(axis=1)]
    n_plane, d_plane = selection.refine_plane(around, st.plane_normal_cam, st.plane_d, sc.plane_refine_band_m)
    st.plane = (n_plane, d_plane)
    st.heights = strokes.support_heights(st.crop, n_plane, d_plane)
    st.stable = strokes.stable_depth(st.crop[..., 2], cfg.strokes.depth_edge_m / cfg.strokes.stable_step_divisor)


def _lift_strokes(st: _State) -> None:
    """Lift the kept strokes onto the crop's cloud.

    Reads ``kept``, ``crop``, ``roi_offset``, ``heights`` and ``stable``. Sets ``lifted`` (a LiftedStroke per
    kept stroke: 3D points in the camera frame, m; ``uv`` and ``snapped_uv`` in image px), ``geometric`` (its
    geometric strokes) and ``geometric_pts`` ((g, 3) m, their points).

    Raises
    ------
    ExtractionError
        ``no_depth_under_strokes`` when fewer than ``strokes.min_lifted_points`` geometric stroke points found
        depth on an object.
    """
    sc, off = st.cfg.strokes, st.roi_offset
    for kind, uv in st.kept:
        ls = strokes.lift_stroke(kind, uv - off, st.crop, st.heights, sc, st.stable)
        ls.uv = uv
        ls.snapped_uv = ls.snapped_uv + off.astype(np.int64)
        st.lifted.append(ls)
    st.geometric = [s for s in st.lifted if s.kind == GEOMETRIC]
    st.geometric_pts = np.concatenate([s.points for s in st.geometric])
    n_valid = int(sum(int(s.valid.sum()) for s in st.geometric))
    n_total = int(sum(len(s.valid) for s in st.geometric))
    if n_valid < sc.min_lifted_points:
        raise ExtractionError(
            "no_depth_under_strokes",
            f"{n_valid} of {n_total} geometric stroke points found depth on an object within "
            f"{sc.snap_radius_px} px (off the support plane)",
        )


def _build_hull(st: _State) -> None:
    """Convex hull of the geometric strokes, stretched along the viewing rays.

    Reads ``geometric_pts`` ((g, 3) m, camera frame). Sets ``hull``: the hull of those points and of their
    copies moved toward the camera by ``selection.hull_view_extension`` times their extent (m) and away from
    it by ``selection.hull_back_extension_m`` (both 0: the paper's plain hull). Strokes all on one flat face
    span a volume once stretched; collinear strokes never do.

    Raises
    ------
    ExtractionError
        ``degenerate_hull`` when the hull is thinner than ``selection.min_hull_thickness_m``, unless the person
        drew a closed outline (``outlines``) and ``outline.inside_drawn``: ``hull`` is then None (a loose
        outline lifts onto the table, leaving the scribbles alone), with a warning, and the selection starts
        near the strokes and grows inside the outline (:func:`_find_silhouette`).
    """
    sc = st.cfg.selection
    geo_pts = hull_pts = st.geometric_pts
    if sc.hull_view_extension > 0 or sc.hull_back_extension_m > 0:
        extent = float(np.linalg.norm(geo_pts.max(axis=0) - geo_pts.min(axis=0)))
        hull_pts = selection.extend_along_rays(geo_pts, sc.hull_view_extension * extent, sc.hull_back_extension_m)
    try:
        st.hull = selection.convex_hull(hull_pts, sc.min_hull_thickness_m)
    except selection.DegenerateHullError as e:
        oc = st.cfg.outline
        if not (oc.enabled and oc.inside_drawn and st.outlines):
            raise ExtractionError("degenerate_hull", str(e)) from e
        st.hull = None  # the selection starts near the strokes and grows inside the drawn outline
        st.warnings.append(f"{e}: the selection grows from the strokes over the object inside the drawn outline")


def _select_segment(st: _State) -> None:
    """Select the crop's points in the hull or near a geometric stroke, off the support plane, cleaned.

    Reads ``crop``, ``hull``, ``geometric`` and ``plane``. Sets ``segment`` ((s, 3) m, camera frame): the
    points within ``selection.epsilon_m`` of a geometric stroke or in the hull, more than
    ``selection.plane_clearance_m`` above the plane, voxel-downsampled to ``reflection.voxel_m``, small
    components dropped (:func:`_large_components`); with ``fused_cam``, grown over the fused surface
    (:func:`plausible.pipeline.catalogue.fused.grow_segment`).

    Raises
    ------
    ExtractionError
        ``empty_segment`` when fewer than ``selection.min_segment_points`` remain.
    """
    sc = st.cfg.selection
    n_plane, d_plane = st.plane
    a, b = aabb_tree.polyline_segments([p for s in st.geometric for p in s.pieces])
    tree = aabb_tree.build(a, b)
    pts = st.crop.reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(axis=1)]
    seg = pts[selection.select_points(pts, tree, st.hull, sc.epsilon_m, sc.hull_tolerance_m)]
    seg = seg[selection.above_plane(seg, n_plane, d_plane, sc.plane_clearance_m)]
    seg, _ = voxel_downsample(seg, st.cfg.reflection.voxel_m)
    if len(seg):
        seg = seg[_large_components(seg, st.outlines, st.intr, sc)]
    st.view_segment = seg
    if st.fused_cam is not None and len(seg):
        fc = st.cfg.fusion
        before = len(seg)
        seg, st.fused_object = fused.grow_segment(
            seg, st.fused_cam, st.plane, sc.plane_clearance_m, fc.grow_radius_m, fc.reach_m, st.cfg.reflection.voxel_m
        )
        st.fused_points = len(seg) - before
    if len(seg) < sc.min_segment_points:
        raise ExtractionError(
            "empty_segment",
            f"{len(seg)} points selected (need {sc.min_segment_points}); "
            + (f"hull volume {st.hull.volume * 1e6:.1f} cm^3" if st.hull is not None else "no hull"),
        )
    st.segment = seg


def _drawn_mask(st: _State) -> np.ndarray:
    """(h, w) bool: the pixels inside the closed outlines the person drew (``outlines``)."""
    h, w = st.depth_m.shape
    mask = np.zeros((h, w), bool)
    for poly in st.outlines:
        u0, v0 = np.maximum(np.floor(poly.min(axis=0)).astype(int), 0)
        u1, v1 = np.minimum(np.ceil(poly.max(axis=0)).astype(int) + 1, [w, h])
        if u1 <= u0 or v1 <= v0:
            continue
        vv, uu = np.mgrid[v0:v1, u0:u1]
        inside = selection.inside_polygon(np.c_[uu.ravel(), vv.ravel()], poly).reshape(vv.shape)
        mask[v0:v1, u0:u1] |= inside
    return mask


def _find_silhouette(st: _State) -> None:
    """The object's silhouette in the annotated view; the selection grown over its unselected readings.

    Reads ``view_segment``, ``outlines`` (with ``outline.inside_drawn``), ``cloud_cam``, ``plane``
    (``outline.enabled``). Sets ``silhouette``
    (:func:`plausible.pipeline.catalogue.outline.silhouette`) and, with ``outline.grow_segment``, adds the
    readings the silhouette grew over (an outline drawn inside the object) to ``segment`` and
    ``view_segment`` ((s, 3) m, camera frame, voxel-downsampled to ``reflection.voxel_m``; pieces farther than
    ``selection.max_gap_m`` from the largest dropped), with a warning.
    """
    oc, sc = st.cfg.outline, st.cfg.strokes
    if not oc.enabled:
        return
    st.silhouette = outline.silhouette(
        st.view_segment,
        st.cloud_cam,
        st.plane,
        st.intr,
        oc.grow_px,
        oc.step_m,
        st.cfg.selection.plane_clearance_m,
        oc.margin_px,
        sc.depth_edge_m / sc.stable_step_divisor,
        _drawn_mask(st) if oc.inside_drawn else None,
    )
    added = st.cloud_cam[st.silhouette.grown]
    added = added[np.isfinite(added).all(axis=1)]
    if not (oc.grow_segment and len(added)):
        return
    voxel, sel = st.cfg.reflection.voxel_m, st.cfg.selection
    before = len(st.segment)
    for name in ("segment", "view_segment"):
        grown, _ = voxel_downsample(np.concatenate([getattr(st, name), added]), voxel)
        # what the growth reached beyond ``selection.max_gap_m`` of the largest piece is something else
        near = selection.keep_large_components(grown, sel.component_radius_m, 0.0, max_gap_m=sel.max_gap_m)
        setattr(st, name, grown[near])
    if len(st.segment) > before:
        st.warnings.append(
            f"selection grown by {len(st.segment) - before} points over the object's readings beyond the strokes"
        )


def _outside(st: _State, points: np.ndarray) -> np.ndarray:
    """(k,) bool: which of ``points`` ((k, 3) m, camera frame) the annotated view says the object does not reach
    (:func:`plausible.pipeline.catalogue.outline.outside_view`); all False without a silhouette."""
    if st.silhouette is None or not len(points):
        return np.zeros(len(points), bool)
    oc = st.cfg.outline
    return outline.outside_view(points, st.silhouette, st.depth_m, st.intr, st.plane, oc.hidden_margin_m, oc.below_m)


def _trim_to_outline(st: _State) -> None:
    """Refuse or trim the completions that reach where the annotated view says the object is not.

    Reads ``completed``, ``source``, ``fitted``, ``silhouette``. A plane's reflections with more than
    ``outline.refuse_share`` of them outside (:func:`_outside`) are all dropped and the plane taken out of
    ``accepted``, with a warning; with fewer, and for the revolved points (a body of revolution with more
    outside was already refused: :func:`_usable_revolution`), the points outside are dropped, with a warning.
    Sets ``completed``, ``source`` and ``reflected``.
    """
    if st.silhouette is None:
        return
    out = _outside(st, st.completed)
    keep = np.ones(len(st.source), bool)
    for code in np.unique(st.source[st.source > 0]):
        group = st.source == code
        share = float(out[group].mean())
        revolved = code == _REVOLVED_CODE
        i, pl = (None, None) if revolved else st.fitted[int(code) - 1]
        what = "body of revolution" if revolved else f"stroke {i} (symmetry): plane"
        if revolved or share <= st.cfg.outline.refuse_share:
            if share > 0:
                st.warnings.append(
                    f"{what}: {int((group & out).sum())} points ({share:.0%}) outside the object's outline trimmed"
                )
            continue
        keep &= ~group
        st.accepted = [p for p in st.accepted if p is not pl]
        st.warnings.append(f"{what} refused, {share:.0%} of its points lie outside the object's outline")
    keep &= (st.source == 0) | ~out
    st.completed, st.source = st.completed[keep], st.source[keep]
    st.reflected = st.completed[(st.source > 0) & (st.source != _REVOLVED_CODE)]


def _large_components(seg: np.ndarray, outlines: list, intr: camera.Intrinsics, sc) -> np.ndarray:
    """(s,) bool: the points of ``seg`` ((s, 3) m, camera frame) in large enough connected components.

    Points closer than ``sc.component_radius_m`` connect; components smaller than ``sc.min_component_fraction``
    of the largest are dropped, except points that project inside one of the drawn ``outlines`` ((m, 2) px
    each); and every component farther than ``sc.max_gap_m`` from the largest.
    """
    protected = None
    if outlines:
        seg_uv = camera.project(seg, intr)
        protected = np.any([selection.inside_polygon(seg_uv, o) for o in outlines], axis=0)
    return selection.keep_large_components(
        seg, sc.component_radius_m, sc.min_component_fraction, protected, max_gap_m=sc.max_gap_m
    )


def _fit_box(st: _State) -> None:
    """Take the object for a box, or an upright prism, when the segment shows one (``box.enabled``).

    Reads ``segment``, ``plane``, ``silhouette``. Sets ``box`` (:func:`plausible.pipeline.catalogue.box_prior.fit_box`,
    then with ``box.prisms`` :func:`plausible.pipeline.catalogue.box_prior.fit_prism`: a standing cylinder is
    one too; camera frame), or leaves it None; one with more than ``outline.refuse_share`` of its surface outside
    (:func:`_outside`) is refused, with a warning. A box or prism replaces the symmetry planes, the footprint
    and the inflated solid.
    """
    bc = st.cfg.box
    if not bc.enabled:
        return
    fits = [("box", box_prior.fit_box, bc.min_top_cover)]
    if bc.prisms:
        fits.append(("prism", box_prior.fit_prism, bc.prism_top_cover))
    for name, fit, cover in fits:
        shape = fit(st.segment, st.plane, bc.top_band_m, cover, bc.tolerance_m, bc.min_inliers)
        if shape is None:
            continue
        if st.silhouette is not None:
            verts, faces = shape.mesh()
            # a fixed sample of its surface: the extraction's rng is the closure's alone
            samples, _ = sample_surface_with_faces(verts, faces, 2000, np.random.default_rng(0))
            share = float(_outside(st, samples).mean())
            if share > st.cfg.outline.refuse_share:
                st.warnings.append(f"{name} refused, {share:.0%} of its surface lies outside the object's outline")
                continue
        st.box = shape
        return


def _fit_symmetry_planes(st: _State) -> None:
    """Fit (and refine) a mirror plane to each symmetry stroke.

    Reads ``lifted``, ``segment``, ``plane``, ``depth_m``. Sets ``fitted``: (stroke index, SymmetryPlane,
    camera frame) per symmetry stroke that gave a plane; appends a warning for each that did not. Normals are
    estimated on the segment with ``reflection.normal_neighbours`` neighbours, oriented toward the camera.
    None with a fused surface (``fused_cam``), unless ``fusion.reflect``: the other views saw the far side.
    """
    if (st.fused_cam is not None and not st.cfg.fusion.reflect) or st.box is not None:
        return
    seg = st.segment
    seg_normals = mls.estimate_normals(seg, st.cfg.reflection.normal_neighbours, viewpoint=np.zeros(3))
    seg_tree = cKDTree(seg)
    for i, s in enumerate(st.lifted):
        if s.kind != SYMMETRY:
            continue
        sp, nrm, wts = _surface_normals(s.points, seg_tree, seg_normals, st.cfg.reflection)
        try:
            st.fitted.append((i, _fit_plane(st, sp, nrm, wts)))
        except reflection.DegenerateStrokeError as e:
            st.warnings.append(f"stroke {i} (symmetry): {e}; not used")


def _surface_normals(sp: np.ndarray, seg_tree: cKDTree, seg_normals: np.ndarray, rc) -> tuple:
    """Where a symmetry stroke crosses the observed surface: ``(points, normals, weights)``.

    ``sp`` ((k, 3) m, camera frame) are the stroke's points; those within ``rc.stroke_surface_m`` of the
    segment (``seg_tree``) take the normal of their nearest segment point, weighted by |normal . viewing ray|
    (at least ``rc.min_view_weight``): depth at grazing angles, near silhouettes, is poor. With fewer than
    ``rc.min_surface_points`` such points (or none at all) the stroke comes back whole, without normals.
    """
    if not len(sp):
        return sp, None, None
    dist, j = seg_tree.query(sp)
    near = dist < rc.stroke_surface_m
    if near.sum() < rc.min_surface_points:
        return sp, None, None
    sp = sp[near]
    nrm = seg_normals[j[near]]
    view = sp / np.linalg.norm(sp, axis=1, keepdims=True)
    return sp, nrm, np.clip(np.abs(np.einsum("ij,ij->i", nrm, view)), rc.min_view_weight, 1.0)


def _fit_plane(st: _State, sp: np.ndarray, nrm: np.ndarray | None, wts: np.ndarray | None):
    """The SymmetryPlane of one stroke's points ``sp`` ((k, 3) m, camera frame), refined when plausible.

    Reads ``plane`` (its normal is up), ``segment``, ``depth_m``. Only a plane the stroke already makes
    plausible (at most ``reflection.max_free_space_fraction`` of the segment's reflections in free space) is
    refined: refinement must not rescue a wrong plane into acceptance.

    Raises
    ------
    reflection.DegenerateStrokeError
    """
    rc = st.cfg.reflection
    pl = reflection.fit_symmetry_plane(sp, rc, nrm, up=st.plane[0], weights=wts)
    if not rc.refine:
        return pl
    in_free_space = reflection.reflect_into_free_space(st.segment, pl, st.depth_m, st.intr, rc)[1]
    if float(np.mean(in_free_space)) <= rc.max_free_space_fraction:
        pl = reflection.refine_symmetry_plane(pl, st.segment, sp, st.depth_m, st.intr, rc)
    return pl


def _reflect(st: _State) -> None:
    """Reflect the segment through the fitted planes; accept those whose reflections fit the free space.

    Reads ``segment``, ``fitted``, ``depth_m``. Sets ``completed`` ((s + r, 3) m, camera frame), ``source``
    ((s + r,), 0 = observed), ``all_planes`` ((stroke index, SymmetryPlane, ReflectionStats) per fitted plane),
    ``accepted`` (the accepted planes) and ``reflected`` ((r, 3) m); appends a warning per rejected plane.
    """
    planes = [pl for _, pl in st.fitted]
    st.completed, st.source, stats = reflection.complete_by_symmetry(
        st.segment, planes, st.depth_m, st.intr, st.cfg.reflection
    )
    for (i, pl), stat in zip(st.fitted, stats):
        st.all_planes.append((i, pl, stat))
        if stat.accepted:
            st.accepted.append(pl)
        else:
            st.warnings.append(
                f"stroke {i} (symmetry): plane rejected, {stat.free_space_fraction:.0%} of its reflections "
                "lie in observed free space"
            )
    st.reflected = st.completed[st.source > 0]


def _revolution_fits(st: _State) -> list:
    """The accepted bodies of revolution of the annotated view's points, best first
    (:func:`plausible.pipeline.catalogue.revolution.accepted_fits`; none with ``revolution.enabled`` off), and
    of the object's fused surface after them."""
    rv = st.cfg.revolution
    if not rv.enabled:
        return []
    kw = dict(
        max_rms=rv.max_rms_m,
        max_rms_ratio=rv.max_rms_ratio,
        min_inliers=rv.min_inliers,
        min_arc_rad=np.deg2rad(rv.min_arc_deg),
        max_radius_m=rv.max_radius_m,
    )
    out = []
    # the annotated view's points first; with fusion, then the object's fused surface (smoother, more of
    # the round side)
    for seg in [st.view_segment, st.fused_object]:
        if seg is not None and len(seg) >= 30:
            normals = mls.estimate_normals(seg, st.cfg.reflection.normal_neighbours, viewpoint=np.zeros(3))
            out += revolution.accepted_fits(seg, st.plane[0], rv.bin_m, rv.noise_m, kw, normals)
    return out


def _revolve(st: _State) -> None:
    """Complete a body of revolution about its axis (``revolution.enabled``; not for a box).

    Reads ``view_segment`` (the annotated view's points) and ``fused_object`` (its fused surface),
    ``plane``, ``completed``, ``source``, ``depth_m``, ``silhouette``. When either lies on circles about a
    standing or lying axis the view allows (:func:`_usable_revolution`; the refused ones get a warning),
    sets ``revolution_fit`` and appends the circles' points and the discs that close them
    (:func:`_revolved_points`) to ``completed`` (``source`` ``_REVOLVED_CODE``), in place of the mirror
    planes' reflections (``revolution.replace_reflections``).
    """
    rv = st.cfg.revolution
    if not rv.enabled or st.box is not None:
        return
    found, refusals = _usable_revolution(st)
    st.warnings += refusals
    if found is None:
        return
    fit, ring, what = found
    st.revolution_fit = fit
    st.warnings.append(f"{what}: {len(ring)} points revolved")
    keep = st.source == 0 if rv.replace_reflections else np.ones(len(st.source), bool)
    st.completed = np.concatenate([st.completed[keep], ring])
    st.source = np.concatenate([st.source[keep], np.full(len(ring), _REVOLVED_CODE)])


def _usable_revolution(st: _State) -> tuple:
    """The first of :func:`_revolution_fits` that the annotated view allows, and why the ones before were refused.

    Returns
    -------
    ((fit, ring (r, 3) m, description) or None, list of str)
        ``ring``: :func:`_revolved_points`. A fit is refused when more than ``outline.refuse_share`` of its
        points lie outside the object's outline, or it reaches below the table by more than twice
        ``outline.below_m`` and a tenth of its radius.
    """
    n_plane, oc, refusals = st.plane[0], st.cfg.outline, []
    for fit in _revolution_fits(st):
        fit, ring, below_m = _revolved_points(st, fit)
        axis = "standing" if abs(fit.axis @ n_plane) > 0.9 else "lying"
        size = f"radius {1000 * fit.mean_radius_m:.0f} mm, RMS {1000 * fit.rms_m:.1f} mm"
        what = f"body of revolution ({axis} axis, {size})"
        share = float(_outside(st, ring).mean()) if len(ring) else 0.0
        if share > oc.refuse_share:
            refusals.append(f"{what} refused, {share:.0%} of its points lie outside the object's outline")
        elif st.silhouette is not None and below_m > max(2 * oc.below_m, 0.1 * fit.mean_radius_m):
            refusals.append(f"{what} refused, it reaches {1000 * below_m:.0f} mm below the table")
        else:
            return (fit, ring, what), refusals
    return None, refusals


def _revolved_points(st: _State, fit: revolution.RevolutionFit) -> tuple:
    """A fit's completion: (the fit, a standing profile continued down to the table; (r, 3) m, camera frame, its
    circles and the discs that close its ends, outside observed free space and 1 mm or more above the table;
    how far (m) the body reaches below the table, 0 when it does not: a lying body rests on it)."""
    rv = st.cfg.revolution
    n_plane, d_plane = st.plane
    floor_m = 0.001  # revolved points stop this far above the table
    ring = [revolution.end_disc(fit, rv.spacing_m, top=True)]
    if abs(fit.axis @ n_plane) > 0.9:  # standing: the profile continued down to the table, and closed there
        fit = revolution.extend_to(fit, revolution.height_at_plane(fit, st.plane), rv.bin_m)
        floor = revolution.height_at_plane(fit, (n_plane, d_plane - floor_m))
        ring.append(revolution.end_disc(fit, rv.spacing_m, top=False, height_m=floor))
    else:
        ring.append(revolution.end_disc(fit, rv.spacing_m, top=False))
    ring = np.concatenate([revolution.revolve(fit, rv.spacing_m)] + ring)
    height = ring @ n_plane + d_plane
    below = float(max(-height.min(), 0.0)) if len(ring) else 0.0
    ring = ring[height > 0.5 * floor_m]
    ring = ring[~free_space.in_free_space(ring, st.depth_m, st.intr, st.cfg.reflection.free_space_margin_m)]
    return fit, ring, below


def _add_contact_footprint(st: _State) -> None:
    """Add points on the contact footprint, where the object meets the support plane (``support.enabled``).

    Reads ``completed``, ``source``, ``plane``, ``depth_m``. Sets ``support_pts`` ((q, 3) m, camera frame;
    none when disabled), ``cloud`` (``completed`` then ``support_pts``) and ``labels`` (their SOURCE_*).
    Footprint points in observed free space, over a reading of the table, or outside the object's outline
    (:func:`_outside`) are dropped.
    """
    spc, rc = st.cfg.support, st.cfg.reflection
    n_plane, d_plane = st.plane
    support_pts = np.zeros((0, 3))
    if spc.enabled and st.box is None:
        nrm = mls.estimate_normals(st.completed, spc.normal_neighbours)
        support_pts = support_completion.contact_footprint(
            st.completed,
            n_plane,
            d_plane,
            spc.contact_height_m,
            spc.spacing_m,
            spc.min_contact_points,
            normals=nrm,
            wall_max_cos=spc.wall_max_cos,
        )
        support_pts = support_pts[~free_space.in_free_space(support_pts, st.depth_m, st.intr, rc.free_space_margin_m)]
        support_pts = support_pts[~_outside(st, support_pts)]
        support_pts = support_completion.drop_seen_table(
            support_pts, st.completed, st.depth_m, st.intr, spc.seen_tolerance_m, spc.wall_gap_m
        )
    st.support_pts = support_pts
    st.cloud = np.concatenate([st.completed, support_pts])
    labels = np.where(st.source == _REVOLVED_CODE, SOURCE_REVOLVED, np.minimum(st.source, SOURCE_REFLECTED))
    st.labels = np.concatenate([labels, np.full(len(support_pts), SOURCE_SUPPORT)])


def _smooth_mls(st: _State) -> None:
    """Remove outliers, project onto the moving least squares surface, downsample.

    Reads ``cloud``, ``labels``. Sets ``points`` ((n, 3) m, camera frame, voxel-downsampled to
    ``output_voxel_m``), ``normals`` ((n, 3), unit, of the MLS surface at the nearest projected point) and
    ``point_labels`` ((n,) SOURCE_*).

    Raises
    ------
    ExtractionError
        ``empty_segment`` when fewer than ``selection.min_segment_points`` survive the projection.
    """
    mc = st.cfg.mls
    inl = mls.statistical_inliers(st.cloud, mc.statistical_k, mc.statistical_std)
    smooth, keep, normals = mls.mls_project(st.cloud[inl], mc)
    if len(smooth) < st.cfg.selection.min_segment_points:
        raise ExtractionError("empty_segment", f"{len(smooth)} points survived moving least squares")
    st.points, st.point_labels = voxel_downsample(smooth, st.cfg.output_voxel_m, st.labels[inl][keep])
    _, j = cKDTree(smooth).query(st.points)
    st.normals = normals[j]


def _back_guess(st: _State) -> np.ndarray:
    """(b, 3) m, camera frame: points the closed mesh also spans, where the cloud has holes.

    Reads ``points``, ``segment``, ``plane``, ``accepted``, ``depth_m``: the cloud mirrored through its
    silhouette rim's plane (``closure.rim_reflection``, with at most ``closure.rim_max_planes`` accepted
    planes; not with a fused surface, which saw the far side, nor a body of revolution, whose circles are its
    back) and the resting point below its centroid
    (``support.resting_point``, and always with a fused surface: its open shell is closed by the hull),
    outside free space.
    """
    cfg, spc = st.cfg, st.cfg.support
    n_plane, d_plane = st.plane
    guess = np.zeros((0, 3))
    if (
        cfg.closure.enabled
        and st.fused_cam is None
        and st.revolution_fit is None
        and cfg.closure.rim_reflection
        and len(st.accepted) <= cfg.closure.rim_max_planes
    ):
        guess = rim_prior.back_guess(
            st.points,
            st.segment,
            st.depth_m,
            st.intr,
            (n_plane, d_plane),
            cfg.closure.gap_m,
            cfg.mesh.free_space_margin_m,
        )
    if spc.enabled and (spc.resting_point or st.fused_cam is not None):
        rest = support_completion.resting_point(st.points, n_plane, d_plane, spc.contact_height_m)
        rest = rest[~free_space.in_free_space(rest, st.depth_m, st.intr, cfg.reflection.free_space_margin_m)]
        guess = np.concatenate([guess, rest])
    return guess


def _close_mesh(st: _State) -> None:
    """Make the closed mesh (inflated silhouette or hull, rim prior, resting point) and its properties.

    Reads ``points``, ``segment``, ``plane``, ``accepted``, ``depth_m``, ``revolution_fit``; with a fused
    surface (the inflated silhouette is one view's) or a body of revolution (its circles are its back) an
    open shell is closed by the carved hull; the solid is emptied wherever the annotated view says the object
    is not (``silhouette``, :func:`_outside`). Sets ``mesh`` (vertices (v, 3) m,
    camera frame; faces (f, 3) int64; method) and ``properties`` (mass from ``mesh.density_kg_m3``).

    Raises
    ------
    ExtractionError
        ``meshing_failed``.
    """
    cfg = st.cfg
    if st.box is not None:
        verts, faces = st.box.mesh()
        st.properties = mesh_properties(verts, faces, cfg.mesh.density_kg_m3)
        st.mesh = (verts, faces, "prism" if isinstance(st.box, box_prior.Prism) else "box")
        return
    guess = _back_guess(st)
    inflation = None
    if cfg.mesh.solid == "inflated" and st.fused_cam is None and st.revolution_fit is None:
        mc = cfg.mesh
        vessel = (mc.vessel_share, mc.vessel_wall_m) if mc.vessel_share is not None else None
        maps = rim_prior.inflation_maps(
            st.segment, st.intr, cfg.reflection.voxel_m, mc.cavity_depth_m, st.plane, vessel
        )
        inflation = (maps, st.plane) if maps is not None else None
    try:
        verts, faces, method = meshing.closed_mesh(
            np.concatenate([st.points, guess]),
            cfg.mesh,
            st.depth_m,
            st.intr,
            [(p.normal, p.d) for p in st.accepted],
            inflation,
            st.views if cfg.fusion.carve_views else (),
            (lambda q: _outside(st, q)) if st.silhouette is not None else None,
            _solid_of_revolution(st),
        )
        st.properties = mesh_properties(verts, faces, cfg.mesh.density_kg_m3)
    except MeshingError as e:
        raise ExtractionError("meshing_failed", str(e)) from e
    st.mesh = (verts, faces, method)


def _solid_of_revolution(st: _State):
    """``points (k, 3) m -> (k,) bool``: inside the accepted body of revolution, or None without one or with
    ``revolution.solid`` off."""
    fit = st.revolution_fit
    if fit is None or not st.cfg.revolution.solid:
        return None
    return lambda q: revolution.inside(fit, q)


def _add_closure(st: _State) -> None:
    """Add mesh samples where nothing else completed the cloud (``closure.enabled``).

    Reads ``mesh``, ``points``, ``normals``, ``point_labels``, ``rng`` (its only use: the samples). Sets
    ``closure`` ((c, 3) m, camera frame: samples farther than ``closure.gap_m`` from ``points``,
    voxel-downsampled to ``output_voxel_m``; none when disabled) and appends them, their face normals and
    SOURCE_CLOSURE to ``points``, ``normals`` and ``point_labels``; none with a fused surface unless
    ``fusion.closure``. The mesh gets area / ``closure.spacing_m``^2
    samples, clipped to [``closure.min_samples``, ``closure.max_samples``].
    """
    cc = st.cfg.closure
    st.closure = np.zeros((0, 3))
    if not cc.enabled or (st.fused_cam is not None and not st.cfg.fusion.closure):
        return
    verts, faces, _ = st.mesh
    tri = verts[faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = float(0.5 * np.linalg.norm(fn, axis=1).sum())
    n_samples = int(min(cc.max_samples, max(cc.min_samples, area / cc.spacing_m**2)))
    samples, face_idx = sample_surface_with_faces(verts, faces, n_samples, st.rng)
    far = cKDTree(st.points).query(samples)[0] > cc.gap_m
    if st.box is not None:  # the box's faces, but where the camera sees through them (a sorter's holes)
        far &= ~free_space.in_free_space(samples, st.depth_m, st.intr, st.cfg.mesh.free_space_margin_m)
    st.closure, _ = voxel_downsample(samples[far], st.cfg.output_voxel_m)
    cn = fn[face_idx[far]]
    cn /= np.maximum(np.linalg.norm(cn, axis=1, keepdims=True), 1e-30)  # 1e-30: no division by zero
    closure_nrm = np.zeros((0, 3))
    if len(st.closure):
        _, j = cKDTree(samples[far]).query(st.closure)
        closure_nrm = cn[j]
    st.points = np.concatenate([st.points, st.closure])
    st.normals = np.concatenate([st.normals, closure_nrm])
    st.point_labels = np.concatenate([st.point_labels, np.full(len(st.closure), SOURCE_CLOSURE)])


# The stages of extract_object, in order, each with the key of ``Extraction.timings_s`` its time adds to.
STAGES: tuple[tuple[str, Callable[[_State], None]], ...] = (
    ("prepare", _keep_strokes_inside_image),
    ("prepare", _prepare_region),
    ("strokes", _lift_strokes),
    ("selection", _build_hull),
    ("selection", _select_segment),
    ("selection", _find_silhouette),
    ("selection", _fit_box),
    ("reflection", _fit_symmetry_planes),
    ("reflection", _reflect),
    ("reflection", _revolve),  # symmetry completion: the mirror planes, then the axis of revolution
    ("reflection", _trim_to_outline),
    ("support", _add_contact_footprint),
    ("mls", _smooth_mls),
    ("mesh", _close_mesh),
    ("closure", _add_closure),
)


def extract_object(
    stroke_list: list[tuple[str, np.ndarray]],
    cloud_cam: np.ndarray,
    intr: camera.Intrinsics,
    plane_normal_cam: np.ndarray,
    plane_d: float,
    cfg: CatalogueConfig,
    rng: np.random.Generator,
    fused_cam: np.ndarray | None = None,
    views: tuple = (),
) -> Extraction:
    """Extract one object from its strokes (runs ``STAGES`` in order).

    Parameters
    ----------
    stroke_list : list of (kind, (k, 2) float64 px)
        The annotation's strokes, ``kind`` in {"geometric", "symmetry"}.
    cloud_cam : (h, w, 3) float64, m
        Organised cloud of the image (:func:`plausible.pipeline.geometry.camera.organized_cloud`), NaN = no reading.
    intr : Intrinsics
    plane_normal_cam, plane_d : (3,) float64, float (m)
        Support plane in the camera frame, normal pointing toward the objects (world +z).
    cfg : CatalogueConfig
    rng : numpy.random.Generator
        Drives the sampling of the mesh surface for the closure points.
    fused_cam : (f, 3) float64, m, optional
        The scene's surface fused from several views (:mod:`plausible.workers.fusion`), in this image's
        camera frame: the selected points grow over it (:func:`plausible.pipeline.catalogue.fused.grow_segment`).
        None (the default): this image's depth alone.
    views : tuple of plausible.pipeline.catalogue.fused.OtherView
        The scene's other posed images: the closed mesh is carved by what each of them saw through.

    Raises
    ------
    ExtractionError
    ValueError
        When an input array has the wrong shape (``cloud_cam`` not (h, w, 3), a stroke not (k, 2), ...).
    """
    t0 = time.perf_counter()
    cloud_cam = checks.organized_cloud("cloud_cam", cloud_cam)
    plane_normal_cam = checks.vector("plane_normal_cam", plane_normal_cam)
    fused_cam = None if fused_cam is None else checks.points("fused_cam", fused_cam)
    st = _State(stroke_list, cloud_cam, intr, plane_normal_cam, plane_d, cfg, rng, fused_cam, tuple(views))
    for key, stage in STAGES:
        t = time.perf_counter()
        stage(st)
        st.timings[key] = st.timings.get(key, 0.0) + time.perf_counter() - t
    st.timings["total"] = time.perf_counter() - t0
    return _result(st)


def _result(st: _State) -> Extraction:
    """The :class:`Extraction` of a state every stage has run on."""
    verts, faces, method = st.mesh
    return Extraction(
        points_cam=st.points,
        normals_cam=st.normals,
        points_source=st.point_labels.astype(np.uint8),
        segment_cam=st.segment,
        reflected_cam=st.reflected,
        support_cam=st.support_pts,
        closure_cam=st.closure,
        strokes=st.lifted,
        planes=st.accepted,
        all_planes=st.all_planes,
        support_plane=st.plane,
        mesh_vertices=verts,
        mesh_faces=faces,
        mesh_method=method,
        properties=st.properties,
        warnings=st.warnings,
        timings_s=st.timings,
        fused_points=st.fused_points,
    )
