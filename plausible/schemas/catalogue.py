"""Arrow schema of ``OUT/catalogue/catalogue.parquet``: one row per annotation, failures included.

Lengths are millimetres (camera frame of the annotated image), as everywhere on disk; mass is
kilograms, inertia kilogram square metres. A failed row has ``status = "failed"``, a
``failure`` code and a ``reason``, and nulls where an ok row has geometry.
"""

from __future__ import annotations

import pyarrow as pa

from plausible.schemas.validation import SchemaError, check_table  # noqa: F401  (SchemaError is part of this API)

STATUS_OK = "ok"
STATUS_FAILED = "failed"
# Failure codes: the pipeline's (plausible.pipeline.catalogue.extraction.FAILURES) and the job's own.
FAILURE_CODES = (
    "no_geometric_stroke",
    "strokes_off_image",
    "no_depth_under_strokes",
    "degenerate_hull",
    "empty_segment",
    "meshing_failed",
    "bad_annotation",  # the stroke file's entry is malformed or its id repeats another file's
    "strokes_too_short",  # every geometric stroke has fewer than 3 points: nothing to outline or scribble
    "bad_image",  # the image's camera, depth or rgb cannot be read
    "error",  # an unexpected exception (a bug): the message says which
)

# Field names, in schema order.
ANNOTATION_ID, SCENE_ID, IM_ID, OBJ_ID = "annotation_id", "scene_id", "im_id", "obj_id"
STATUS, FAILURE, REASON = "status", "failure", "reason"
N_GEOMETRIC, N_SYMMETRY = "n_geometric_strokes", "n_symmetry_strokes"
N_SEGMENT, N_REFLECTED, N_SUPPORT, N_POINTS = "n_segment_points", "n_reflected_points", "n_support_points", "n_points"
POINTS_PATH, MESH_PATH = "points_path", "mesh_path"
MESH_METHOD, WATERTIGHT, N_VERTICES, N_FACES = "mesh_method", "mesh_watertight", "mesh_vertices", "mesh_faces"
BBOX_MIN_MM, BBOX_SIZE_MM, OBB_SIZE_MM = "bbox_min_mm", "bbox_size_mm", "obb_size_mm"
VOLUME_MM3, CENTROID_MM = "volume_mm3", "centroid_mm"
PRINCIPAL_AXES, PRINCIPAL_MOMENTS = "principal_axes", "principal_moments_kg_m2"
MASS_KG, DENSITY = "mass_kg", "density_kg_m3"
SYMMETRY_PLANES, N_PLANES_REJECTED = "symmetry_planes", "n_symmetry_planes_rejected"
SUPPORT_PLANE = "support_plane"
VIEWS = "views"
FUSED_POINTS = "fused_points"
WARNINGS, WALL_TIME_S, CONFIG_DIGEST, SEED = "warnings", "wall_time_s", "config_digest", "seed"

PLANE_TYPE = pa.struct(
    [
        pa.field("normal", pa.list_(pa.float64())),  # 3 numbers, unit, camera frame
        pa.field("offset_mm", pa.float64()),  # normal . x + offset_mm = 0 for x in mm
        pa.field("straight", pa.bool_()),  # the stroke was nearly straight: surface normals chose the plane
    ]
)

CATALOGUE_SCHEMA = pa.schema(
    [
        pa.field(ANNOTATION_ID, pa.string(), nullable=False),  # names the PLY files
        pa.field(SCENE_ID, pa.int32(), nullable=False),
        pa.field(IM_ID, pa.int32(), nullable=False),
        pa.field(OBJ_ID, pa.int32()),  # from the annotation, when given (evaluation only)
        pa.field(STATUS, pa.string(), nullable=False),  # "ok" | "failed"
        pa.field(FAILURE, pa.string()),  # a FAILURE_CODES entry; null when ok
        pa.field(REASON, pa.string()),  # what went wrong, naming the file or stroke; null when ok
        pa.field(N_GEOMETRIC, pa.int32(), nullable=False),
        pa.field(N_SYMMETRY, pa.int32(), nullable=False),
        pa.field(N_SEGMENT, pa.int32()),  # observed points selected (2 mm voxels)
        pa.field(N_REFLECTED, pa.int32()),  # points added by reflection
        pa.field(N_SUPPORT, pa.int32()),  # points added on the contact footprint
        pa.field(N_POINTS, pa.int32()),  # points in points/<annotation_id>.ply
        pa.field(POINTS_PATH, pa.string()),  # relative to OUT/catalogue
        pa.field(MESH_PATH, pa.string()),  # relative to OUT/catalogue
        pa.field(
            MESH_METHOD, pa.string()
        ),  # "shell" | "inflated" | "carved_hull" | "revolved" | "convex_hull" | "box" | "prism"
        pa.field(WATERTIGHT, pa.bool_()),
        pa.field(N_VERTICES, pa.int32()),
        pa.field(N_FACES, pa.int32()),
        # Variable-size lists, lengths checked by validate(): pyarrow 20 cannot read back a null
        # fixed-size list from Parquet (failed rows have none).
        pa.field(BBOX_MIN_MM, pa.list_(pa.float64())),  # 3: axis-aligned box of the mesh, camera frame
        pa.field(BBOX_SIZE_MM, pa.list_(pa.float64())),  # 3
        pa.field(OBB_SIZE_MM, pa.list_(pa.float64())),  # 3: extents along the principal axes
        pa.field(VOLUME_MM3, pa.float64()),
        pa.field(CENTROID_MM, pa.list_(pa.float64())),  # 3: centre of mass (uniform density)
        pa.field(PRINCIPAL_AXES, pa.list_(pa.float64())),  # 9: row-major, rows = axes, increasing moment
        pa.field(PRINCIPAL_MOMENTS, pa.list_(pa.float64())),  # 3: about the axes through the centroid
        pa.field(MASS_KG, pa.float64()),  # volume * density
        pa.field(DENSITY, pa.float64()),  # the density assumed
        pa.field(SYMMETRY_PLANES, pa.list_(PLANE_TYPE)),  # accepted mirror planes
        pa.field(N_PLANES_REJECTED, pa.int32()),  # symmetry strokes whose plane was not used
        pa.field(SUPPORT_PLANE, pa.list_(pa.float64())),  # 4: (n, offset_mm), n toward the object
        pa.field(VIEWS, pa.int32()),  # images whose depth the extraction used (1: the annotated one alone)
        pa.field(FUSED_POINTS, pa.int32()),  # points the other views' fused surface added to the selected ones
        pa.field(WARNINGS, pa.list_(pa.string())),
        pa.field(WALL_TIME_S, pa.float64(), nullable=False),  # this annotation's processing time
        pa.field(CONFIG_DIGEST, pa.string(), nullable=False),  # CatalogueConfig.digest()
        pa.field(SEED, pa.int64(), nullable=False),  # the run's seed
    ]
)

LIST_LENGTHS = {
    BBOX_MIN_MM: 3,
    BBOX_SIZE_MM: 3,
    OBB_SIZE_MM: 3,
    CENTROID_MM: 3,
    PRINCIPAL_AXES: 9,
    PRINCIPAL_MOMENTS: 3,
    SUPPORT_PLANE: 4,
}
OK_REQUIRED = (N_SEGMENT, N_POINTS, POINTS_PATH, MESH_PATH, MESH_METHOD, WATERTIGHT, VOLUME_MM3, CENTROID_MM, MASS_KG)


def validate(table: pa.Table) -> pa.Table:
    """Check names, types, nulls, list lengths and the ok/failed invariants; return the table."""
    check_table(table, CATALOGUE_SCHEMA, LIST_LENGTHS)
    ids = table.column(ANNOTATION_ID).to_pylist()
    if len(set(ids)) != len(ids):
        dup = sorted({i for i in ids if ids.count(i) > 1})
        raise SchemaError(f"field {ANNOTATION_ID}: repeated ids {dup[:5]}")
    status = table.column(STATUS).to_pylist()
    failure = table.column(FAILURE).to_pylist()
    reason = table.column(REASON).to_pylist()
    required = {name: table.column(name).to_pylist() for name in OK_REQUIRED}
    for i, (s, f, r) in enumerate(zip(status, failure, reason)):
        if s == STATUS_OK:
            if f is not None or r is not None:
                raise SchemaError(f"row {i} ({ids[i]}): ok rows have no failure or reason")
            missing = [n for n, col in required.items() if col[i] is None]
            if missing:
                raise SchemaError(f"row {i} ({ids[i]}): ok row lacks {missing}")
        elif s == STATUS_FAILED:
            if f not in FAILURE_CODES or not r:
                raise SchemaError(f"row {i} ({ids[i]}): failed rows need a failure code and a reason, got {f!r}")
        else:
            raise SchemaError(f"row {i} ({ids[i]}): unknown status {s!r}")
    return table
