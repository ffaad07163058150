"""Configuration of sketch-based geometry extraction (the catalogue job): frozen dataclasses with defaults.

Lengths are metres, angles degrees, counts plain integers. ``CatalogueConfig.digest()`` names
a configuration so that a rerun of the job only skips annotations made with the same one.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field

from plausible.pipeline.config_overrides import with_overrides


@dataclass(frozen=True)
class StrokeConfig:
    """Lifting 2D strokes onto the organised cloud (``pipeline/strokes.py``)."""

    snap_radius_px: int = 7  # a stroke point may be moved this far (px) onto the object it aims at
    table_clearance_m: float = 0.006  # pixels lower than this above the support plane are the table
    depth_edge_m: float = 0.03  # a depth step larger than this separates foreground from background
    depth_outlier_m: float = 0.04  # a point this far in depth from its stroke's running median is re-snapped
    median_window: int = 9  # points in the running median along a stroke
    smooth_sigma_m: float = 0.003  # Gaussian smoothing of the 3D stroke along its arc length
    spacing_m: float = 0.002  # resampling step along the smoothed 3D stroke
    max_gap_m: float = 0.03  # a 3D stroke is split where consecutive points are farther apart than this
    stable_step_divisor: float = 3.0  # a reading is stable (not a flying pixel) when within depth_edge_m / this (m)
    #                                   of its 3x3 median (pipeline/catalogue/strokes.py: stable_depth)
    min_lifted_points: int = 4  # fewer geometric stroke points with depth on an object than this is a failure


@dataclass(frozen=True)
class SelectionConfig:
    """Hull and stroke-distance selection, support-plane removal (``pipeline/selection.py``)."""

    epsilon_m: float = 0.008  # keep cloud points within this distance of a geometric stroke
    hull_tolerance_m: float = 0.003  # points this far outside the strokes' hull still count as on it
    hull_view_extension: float = 1.0  # the hull also spans the strokes moved toward the camera by this many
    #                                   times their extent (0 = the paper's hull; see pipeline/selection.py)
    hull_back_extension_m: float = 0.04  # ... and moved this far away from it (0 = not): the visible flank
    #                                      curves away behind an outline traced just inside the silhouette
    min_hull_thickness_m: float = 0.002  # a hull thinner than this (RMS across its flattest axis) is degenerate
    plane_clearance_m: float = 0.006  # points lower than this above the support plane are removed
    plane_refine_band_m: float = 0.015  # points this close to the support plane refine it locally
    component_radius_m: float = 0.007  # points closer than this are connected
    min_component_fraction: float = 0.15  # components smaller than this share of the largest are dropped
    #                                       (unless inside a closed outline), and ...
    max_gap_m: float = 0.03  # ... every one farther than this from the largest
    roi_margin_px: int = 12  # image margin kept around the strokes' bounding box ...
    roi_snap_pad_px: int = 2  # ... at least the strokes' snap_radius_px plus this many px
    plane_window_divisor: int = 2  # the table window refining the support plane pads the strokes' bounding box
    #                                by the region of interest's longer side (px) // this
    min_segment_points: int = 50  # fewer selected points than this is a failure


@dataclass(frozen=True)
class ReflectionConfig:
    """Symmetry-plane fit and reflection (``pipeline/reflection.py``)."""

    straight_ratio: float = 0.15  # second/first singular value of a stroke below which it is 'straight'
    point_sigma_m: float = 0.002  # expected scatter of stroke points about the plane
    normal_sigma: float = 0.25  # expected sin(angle) between a surface normal and the plane
    min_length_m: float = 0.005  # a symmetry stroke shorter than this (RMS extent, ~ length / 3.5) is skipped
    trim_sigma: float = 3.0  # stroke points farther than this many sigmas from the fit are dropped, refit
    free_space_margin_m: float = 0.008  # a reflected point this far in front of the observed depth is impossible
    max_free_space_fraction: float = 0.55  # a plane with more impossible reflections than this is rejected
    voxel_m: float = 0.002  # voxel size of the downsampling after each reflection
    refine: bool = True  # move each stroke's plane to where its mirror image agrees best with the depth ...
    refine_max_tilt_deg: float = 8.0  # ... within this tilt ...
    refine_max_shift_m: float = 0.012  # ... and this shift of the stroke's fit
    refine_tau_m: float = 0.008  # a visible reflection this far from the observed surface costs the most
    refine_hidden_cost: float = 0.25  # cost of a reflection that cannot be checked (hidden), same units
    refine_stroke_weight: float = 0.1  # weight of the stroke points' misfit (in (2 point_sigma)^2)
    normal_neighbours: int = 16  # neighbours of the normals estimated on the selected points for the plane fit
    stroke_surface_m: float = 0.005  # a symmetry stroke point this close to a selected point takes its normal ...
    min_surface_points: int = 3  # ... when at least this many do (else the stroke is fitted without normals)
    min_view_weight: float = 0.05  # floor of a stroke point's fit weight |normal . viewing ray| (grazing views)


@dataclass(frozen=True)
class SupportConfig:
    """Completion of the face resting on the support plane (``pipeline/selection.py``)."""

    enabled: bool = True  # add points where the object meets the support plane
    contact_height_m: float = 0.012  # points lower than this above the plane mark the contact footprint ...
    wall_max_cos: float = 0.35  # ... when their surface is a wall: |normal . up| below this (not a curved bottom)
    min_contact_points: int = 20  # fewer contact points than this: no footprint
    spacing_m: float = 0.003  # grid step of the added footprint points
    seen_tolerance_m: float = 0.004  # a footprint point whose pixel shows the table this close to it is
    wall_gap_m: float = 0.006  # ... not under the object, unless this close to the cloud (a wall's foot)
    normal_neighbours: int = 16  # neighbours of the normals of the completed cloud that tell walls (wall_max_cos)
    resting_point: bool = False  # a cloud that stops short of the plane touches it below its centroid:
    #                              for mesh.solid = "hull" (the inflated solid reaches the table itself)


@dataclass(frozen=True)
class ClosureConfig:
    """Closing what nothing else completed: samples of the closed mesh where the cloud has holes."""

    enabled: bool = True
    rim_reflection: bool = True  # the mesh also spans the cloud mirrored through its silhouette rim's plane
    #                              where nothing else reached (a front-back symmetry prior, see
    #                              pipeline/rim_prior.py) ...
    rim_max_planes: int = 0  # ... when at most this many mirror planes were accepted (more complete better)
    gap_m: float = 0.004  # mesh samples farther than this from the cloud are added
    spacing_m: float = 0.002  # sampling step on the mesh surface (area / spacing_m^2 samples ...)
    min_samples: int = 100  # ... but at least this many ...
    max_samples: int = 200000  # ... and at most this many


@dataclass(frozen=True)
class MLSConfig:
    """Moving least squares (``pipeline/mls.py``)."""

    radius_m: float = 0.008  # Gaussian support radius of the local fit
    neighbours: int = 24  # neighbours used per point
    min_neighbours: int = 6  # fewer neighbours within radius: the point is an outlier
    order: int = 2  # polynomial order of the local height field (1 = plane, 2 = quadric)
    outlier_factor: float = 3.0  # residual above this many local RMS residuals: the point is dropped
    outlier_floor_m: float = 0.002  # ... unless it is below this
    statistical_k: int = 12  # statistical outlier removal: neighbours
    statistical_std: float = 2.5  # ... mean-distance threshold in standard deviations


@dataclass(frozen=True)
class MeshConfig:
    """Closed mesh and physical properties (``pipeline/meshing.py``)."""

    voxel_m: float = 0.0025  # voxel size of the solid (grown when the object is large)
    max_cells: int = 96  # the solid's grid has at most this many voxels along its longest side
    closing_voxels: int = 2  # morphological closing radius of the surface voxels
    smooth_sigma_voxels: float = 0.8  # Gaussian smoothing of the occupancy before iso-surfacing
    free_space_margin_m: float = 0.008  # voxels this far in front of the observed depth are carved ...
    table_tolerance_m: float = 0.003  # ... and, over a reading this close to the support plane (the table),
    #                                   every voxel above the table in front of it (directly or mirrored)
    solid: str = "inflated"  # what closes an open shell: "inflated" (front to inflated back, pixel by pixel)
    #                          or "hull" (the convex hull); both minus free space (pipeline/meshing.py)
    cavity_depth_m: float | None = 0.003  # a pit in the observed depth deeper than this is a cavity seen into
    #                                       (a cup's inside): inflated from its opening (pipeline/rim_prior.py);
    #                                       None: off; the pits are of the height above the table
    vessel_share: float | None = 0.25  # a cavity this large a share of the object's image makes it a vessel ...
    vessel_wall_m: float = 0.008  # ... no thicker than this behind what the camera sees (None above: no vessels)
    density_kg_m3: float = 500.0  # mass estimate = volume * density (FORMATS.md default)

    def __post_init__(self):
        if self.solid not in ("inflated", "hull"):
            raise ValueError(f"mesh.solid must be 'inflated' or 'hull', not {self.solid!r}")
        if self.cavity_depth_m is not None and not self.cavity_depth_m > 0:
            raise ValueError(f"mesh.cavity_depth_m must be positive or null, not {self.cavity_depth_m!r}")


@dataclass(frozen=True)
class BoxPriorConfig:
    """A box seen from one side is still a box (``pipeline/catalogue/box_prior.py``)."""

    enabled: bool = True
    top_band_m: float = 0.01  # selected points this close below the top are the top face ...
    min_top_cover: float = 0.85  # ... which covers this share of the footprint's rectangle (a disc: 0.785)
    tolerance_m: float = 0.008  # a selected point this close to the box's surface is explained by it ...
    min_inliers: float = 0.85  # ... and at least this share must be
    prisms: bool = True  # not a box: an upright prism, its top face extruded to the table, when that face ...
    prism_top_cover: float = 0.85  # ... covers this share of the footprint's convex hull (and the inliers as above)


@dataclass(frozen=True)
class RevolutionConfig:
    """A body of revolution completed about its axis (``pipeline/catalogue/revolution.py``)."""

    enabled: bool = True
    bin_m: float = 0.004  # the visible points are cut into slices this thick along the axis, a circle each
    noise_m: float = 0.0015  # the depth noise at 1 m: the scale of the fit's robust loss
    max_rms_m: float = 0.0025  # the inliers lie this close to their circles (RMS) ...
    max_rms_ratio: float = 0.03  # ... and this close relative to the circles' mean radius (or noise_m at the
    #                              object's depth: the noise grows with the square of the depth) ...
    min_inliers: float = 0.85  # ... at least this share of the outer side's points (a mug's handle is not) ...
    min_arc_deg: float = 70.0  # ... over at least this arc about the axis ...
    max_radius_m: float = 0.25  # ... on circles no wider than this
    spacing_m: float = 0.002  # spacing of the completed circles' points
    replace_reflections: bool = True  # an accepted body of revolution replaces the mirror planes' reflections
    solid: bool = True  # its open shell is closed by the solid of revolution (minus free space), not the convex
    #                     hull: a bottle's shoulder, a bowl's flared wall, a cone are not filled out


@dataclass(frozen=True)
class FusionConfig:
    """Several views of a scene fused (``workers/fusion.py``, ``pipeline/catalogue/fused.py``)."""

    views: int = 0  # images of the scene whose depth is fused, the annotated one first (0, the default: every
    #                 image of the scene with a known camera pose; 1: the annotated image alone)
    voxel_m: float = 0.003  # TSDF voxel size
    sdf_trunc_m: float = 0.009  # TSDF truncation distance: twice the depth noise at 1.5 m; a thin plate's faces
    #                             closer than this erode each other (0.016 lost 1.5 % on the tuning scenes)
    max_depth_m: float = 3.0  # readings farther than this are not integrated
    grow_radius_m: float = 0.008  # fused points closer than this connect, and join the selected points
    reach_m: float = 0.3  # fused points farther than this from the selected points' bounding sphere: not it
    min_height_m: float = 0.003  # readings lower than this above the table are not integrated
    reflect: bool = False  # with a fused surface, still reflect through the symmetry strokes' planes
    closure: bool = True  # ... and add mesh samples where the cloud has holes (under the object)
    carve_views: bool = True  # the closed mesh is carved by what every other view saw through too

    def __post_init__(self):
        if int(self.views) < 0:
            raise ValueError(f"fusion.views must be 0 (every posed image) or more, not {self.views!r}")


@dataclass(frozen=True)
class OutlineConfig:
    """Where the annotated view says the object is not (``pipeline/catalogue/outline.py``)."""

    enabled: bool = True  # completions stay inside the object's silhouette (unless hidden) and above the table
    grow_px: int = 15  # the silhouette grows this many px over the object's readings beyond the selected points
    #                    (an outline drawn inside the object), and those readings join the selection ...
    inside_drawn: bool = True  # ... and anywhere inside a closed outline drawn (a loose outline lifts onto the
    #                            table: the strokes' hull catches only part of the object) ...
    grow_segment: bool = True  # ... (False: the silhouette grows, the selection does not)
    step_m: float = 0.01  # ... over readings whose depth differs less than this from a neighbour in it
    margin_px: int = 3  # the silhouette is then dilated this much
    hidden_margin_m: float = 0.01  # outside it, a point is hidden when the reading there is this much nearer
    below_m: float = 0.004  # a point this far below the support plane is outside
    refuse_share: float = 0.1  # a completion (a plane's reflections, a revolution, a box) with more of its
    #                            points outside than this is refused; with fewer, those points are trimmed


@dataclass(frozen=True)
class CatalogueConfig:
    """Everything that changes what the catalogue job computes."""

    strokes: StrokeConfig = field(default_factory=StrokeConfig)
    selection: SelectionConfig = field(default_factory=SelectionConfig)
    reflection: ReflectionConfig = field(default_factory=ReflectionConfig)
    support: SupportConfig = field(default_factory=SupportConfig)
    mls: MLSConfig = field(default_factory=MLSConfig)
    mesh: MeshConfig = field(default_factory=MeshConfig)
    closure: ClosureConfig = field(default_factory=ClosureConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    box: BoxPriorConfig = field(default_factory=BoxPriorConfig)
    revolution: RevolutionConfig = field(default_factory=RevolutionConfig)
    outline: OutlineConfig = field(default_factory=OutlineConfig)
    output_voxel_m: float = 0.0015  # voxel downsampling of the saved completed cloud

    def to_dict(self) -> dict:
        """Plain nested dict (JSON-serialisable)."""
        return dataclasses.asdict(self)

    def digest(self) -> str:
        """Short stable hash of the configuration."""
        text = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.sha1(text.encode()).hexdigest()[:12]

    @classmethod
    def from_dict(cls, d: dict) -> CatalogueConfig:
        """Inverse of :meth:`to_dict`; missing keys keep their defaults, unknown keys raise ConfigError."""
        return with_overrides(cls(), d)
