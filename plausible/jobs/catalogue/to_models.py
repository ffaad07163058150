"""The catalogue as a model source: its accepted meshes as a BOP ``models/`` folder.

    plausible catalogue-to-models CATALOGUE_OUT OUT_MODELS [--mapping FILE.json] [--density KG_M3]

For each ``obj_id`` (the annotation's ``obj_id``, or a mapping file ``{"<annotation_id>":
obj_id}``, which then alone decides) one ``status = ok`` annotation's mesh (of several, the
one of median volume) is moved from its camera frame into its own model frame (principal
axes, bounding-box centre: :func:`plausible.jobs.common.model_geometry.canonical_frame`) and written
as ``OUT_MODELS/obj_XXXXXX.ply`` (mm) with ``models_info.json`` (size, diameter, min,
``symmetries_discrete``: the half turns that pairs of perpendicular accepted mirror planes
give, ``symmetries_continuous``: the principal axes the mesh is rotationally symmetric about,
each checked on the mesh), ``models_physics.json`` (mass = volume x density, friction 0.5)
and ``models_sources.json`` (the annotation and ``T_cam_model`` of each model, mm).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

import numpy as np

from plausible.datasets import catalogue_io, models_io
from plausible.datasets.bop_io import MM_PER_M, DatasetError
from plausible.datasets.dataset import DEFAULT_DENSITY_KG_M3, DEFAULT_FRICTION
from plausible.jobs.common import cli, model_geometry
from plausible.schemas import catalogue as S

log = logging.getLogger(__name__)


def catalogue_file(catalogue_out: str | Path) -> Path:
    """``CATALOGUE_OUT/catalogue/catalogue.parquet`` (or ``CATALOGUE_OUT/catalogue.parquet``)."""
    root = Path(catalogue_out)
    for p in (catalogue_io.catalogue_path(root), root / "catalogue.parquet"):
        if p.is_file():
            return p
    raise DatasetError(f"{catalogue_io.catalogue_path(root)}: file not found (run `plausible catalogue` first)")


def load_mapping(path: str | Path | None) -> dict[str, int] | None:
    """``{"<annotation_id>": obj_id}`` from a JSON file, or None."""
    if path is None:
        return None
    path = Path(path)
    try:
        raw = json.loads(path.read_text())
        return {str(k): int(v) for k, v in raw.items()}
    except (OSError, ValueError, AttributeError, TypeError) as e:
        raise DatasetError(f"{path}: expected a JSON object {{annotation_id: obj_id}} ({e})") from e


def choose_rows(rows: list[dict], mapping: dict[str, int] | None) -> dict[int, dict]:
    """One accepted row per obj_id: of several, the one of median mesh volume."""
    by_obj: dict[int, list[dict]] = {}
    for r in rows:
        if r[S.STATUS] != S.STATUS_OK:
            continue
        obj_id = mapping.get(r[S.ANNOTATION_ID]) if mapping is not None else r[S.OBJ_ID]
        if obj_id is not None:
            by_obj.setdefault(int(obj_id), []).append(r)
    out = {}
    for obj_id, group in sorted(by_obj.items()):
        group = sorted(group, key=lambda r: (r[S.VOLUME_MM3], r[S.ANNOTATION_ID]))
        out[obj_id] = group[(len(group) - 1) // 2]
    return out


def model_entry(obj_id: int, row: dict, catalogue_dir: Path, density_kg_m3: float | None) -> models_io.ModelEntry:
    """A catalogue row's mesh as a model in its own frame, with symmetries and physics."""
    mesh = catalogue_io.load_mesh(catalogue_dir / row[S.MESH_PATH])
    T_cam_model = model_geometry.canonical_frame(mesh.vertices, mesh.faces)
    R, t = T_cam_model[:3, :3], T_cam_model[:3, 3]
    v_model = (np.asarray(mesh.vertices) - t) @ R
    faces = np.asarray(mesh.faces, np.int64)
    normals = np.array([np.asarray(p["normal"], np.float64) @ R for p in (row[S.SYMMETRY_PLANES] or [])])
    discrete, continuous = model_geometry.rotational_symmetries(v_model, faces, normals.reshape(-1, 3))
    density = density_kg_m3 or row.get(S.DENSITY) or DEFAULT_DENSITY_KG_M3
    volume_m3 = abs(mesh.volume) if mesh.is_watertight else mesh.convex_hull.volume
    T_mm = T_cam_model.copy()
    T_mm[:3, 3] *= MM_PER_M
    return models_io.ModelEntry(
        obj_id=obj_id,
        vertices_m=v_model,
        faces=faces,
        name=f"catalogue_{row[S.ANNOTATION_ID]}",
        mass_kg=float(volume_m3 * density),
        friction=DEFAULT_FRICTION,
        symmetries_discrete=tuple(
            np.block([[D, np.zeros((3, 1))], [np.zeros((1, 3)), np.ones((1, 1))]]) for D in discrete
        ),
        symmetries_continuous=tuple((a, np.zeros(3)) for a in continuous),
        source={
            "annotation_id": row[S.ANNOTATION_ID],
            "scene_id": int(row[S.SCENE_ID]),
            "im_id": int(row[S.IM_ID]),
            "T_cam_model": [float(x) for x in T_mm.reshape(-1)],  # mm, camera frame of the annotated image
        },
    )


def convert(
    catalogue_out: str | Path, models_dir: str | Path, mapping: str | Path | None = None, density: float | None = None
) -> list[models_io.ModelEntry]:
    """Write the catalogue's models into ``models_dir``; returns what was written."""
    path = catalogue_file(catalogue_out)
    chosen = choose_rows(catalogue_io.load_catalogue(path), load_mapping(mapping))
    if not chosen:
        raise DatasetError(f"{path}: no accepted annotation with an obj_id (give --mapping FILE.json)")
    entries = [model_entry(obj_id, row, path.parent, density) for obj_id, row in chosen.items()]
    models_io.save_models(models_dir, entries)
    return entries


def build_parser(prog: str = "plausible catalogue-to-models") -> argparse.ArgumentParser:
    """The conversion's options (``--help``); ``-q``: no summary lines."""
    ap = cli.job_parser(prog, __doc__, show_defaults=False)
    ap.add_argument("catalogue_out", help="the catalogue job's OUT (holding catalogue/catalogue.parquet)")
    ap.add_argument("models_out", help="the models folder to write (obj_XXXXXX.ply, models_info.json, ...)")
    ap.add_argument("--mapping", default=None, help='JSON {"<annotation_id>": obj_id}: which annotations, as what')
    ap.add_argument("--density", type=float, default=None, help="kg/m^3 (default: the catalogue's, else 500)")
    return ap


def run_from_args(args: argparse.Namespace, progress: bool) -> int:
    """Convert, then (unless ``-q``) one line per model written and where they went."""
    entries = convert(args.catalogue_out, args.models_out, args.mapping, args.density)
    for e in entries:
        size = np.ptp(e.vertices_m, axis=0) * MM_PER_M
        log.info(
            f"obj {e.obj_id:3d} <- {e.source['annotation_id']}: {size.round(1).tolist()} mm, "
            f"{e.mass_kg * 1000:.0f} g, {len(e.symmetries_discrete)} discrete, "
            f"{len(e.symmetries_continuous)} continuous symmetries"
        )
    if not args.quiet:
        print(f"wrote {len(entries)} models to {args.models_out}")
    return cli.EXIT_OK


def main(argv: list[str] | None = None, prog: str = "plausible catalogue-to-models") -> int:
    """Command line (:mod:`plausible.jobs.common.cli`): exit 0, or 2 (``<prog>: <why>``) when the
    catalogue has nothing to convert or cannot be read."""
    return cli.run_main(build_parser(prog), argv, run_from_args, error_prefix=f"{prog}: ")


if __name__ == "__main__":
    sys.exit(main())
