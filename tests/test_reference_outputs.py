"""Behaviour is pinned: the generators, the pose job and the catalogue worker give, from the same
seed, the outputs recorded in ``tests/data/reference_outputs.json``.

The cuboid generator's outputs were recorded before the code was moved into the ``plausible``
package and have not changed since. The pose estimates were re-recorded when the physical
projection and the likelihood render changed on purpose (analytic drop and topple, restored world
state, ray-cast boxes); the stroke generator's and the catalogue's when pybullet bodies whose
centre of mass is off their model origin were placed by their origin instead of their centre of
mass (a fix: their meshes settled up to the offset into the table). Both were re-recorded again
when the estimator learnt contact-rich clutter (planar-patch placements, the robust pixel model,
only what stands over the table taken for objects) and the catalogue its flat-faced prior (a box
seen from one side is closed as a box); the generators' own outputs (the ``tabletop`` and
``close`` profiles) did not change. ``python tests/test_reference_outputs.py --record``
rewrites the whole file.
"""

from __future__ import annotations

import hashlib
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

REFERENCE = Path(__file__).parent / "data" / "reference_outputs.json"


def _digest(arr) -> str:
    return hashlib.sha256(np.ascontiguousarray(arr).tobytes()).hexdigest()[:16]


def compute_outputs(tmp: Path) -> dict:
    """Every output the reference pins, computed in ``tmp``."""
    from plausible.datasets import bop_io, strokes_io
    from plausible.datasets.stroke_dataset import StrokeDataset
    from plausible.jobs import estimate_poses
    from plausible.jobs.build_catalogue import collect_items
    from plausible.jobs.catalogue_worker import CatalogueWorker
    from plausible.jobs.synth_cuboids import GeneratorConfig, generate
    from plausible.jobs.synth_strokes import StrokeGeneratorConfig
    from plausible.jobs.synth_strokes import generate as generate_strokes
    from plausible.pipeline.catalogue.config import CatalogueConfig

    out: dict = {"cuboids": {}, "estimates": {}, "strokes": {}, "catalogue": {}}
    root = generate(
        tmp / "cuboids",
        GeneratorConfig(scenes_per_category=1, categories=("touching", "clutter"), seed=0, profile="tabletop"),
        progress=False,
    )
    for sdir in sorted((root / "test").iterdir()):
        cams = bop_io.load_scene_camera(sdir / "scene_camera.json")
        for im_id, gts in sorted(bop_io.load_scene_gt(sdir / "scene_gt.json").items()):
            depth = bop_io.load_depth(sdir / "depth" / f"{im_id:06d}.png", cams[im_id].depth_scale)
            out["cuboids"][f"{sdir.name}_{im_id}"] = {
                "depth": _digest(depth),
                "gt": [[g.obj_id, *g.R_m2c.reshape(-1).tolist(), *g.t_m2c_m.tolist()] for g in gts],
            }
    for method in ("pipf", "icp"):
        config = estimate_poses.build_config(method, 0, 8, 2)
        estimate_poses.run(str(root), str(tmp / method), config, serial=True, progress=False)
        from plausible.datasets import results_io

        rows = []
        for r in results_io.load_all_estimates(tmp / method):  # sorted by scene and image
            rows.append([r["scene_id"], r["im_id"], r["obj_id"], *r["R_m2c"], *r["t_m2c_mm"], r["loglik"]])
        out["estimates"][method] = rows
    sroot = generate_strokes(
        tmp / "strokes",
        StrokeGeneratorConfig(
            annotations=3,
            kinds=("box", "cylinder", "duck"),
            objects_per_scene=(1, 2),
            width=320,
            height=240,
            min_pixels=150,
            seed=5,
        ),
        progress=False,
    )
    for path in strokes_io.list_stroke_files(sroot):
        out["strokes"][path.parent.name + "_" + path.stem] = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    items, _ = collect_items(StrokeDataset(str(sroot), "test"))
    worker = CatalogueWorker(
        str(sroot), "test", str(tmp / "cat"), CatalogueConfig().to_dict(), 0, keep_for_recording=False
    )
    for it in items:
        row = worker.process(it)
        out["catalogue"][row["annotation_id"]] = {
            k: row.get(k)
            for k in (
                "status",
                "failure",
                "n_points",
                "mesh_vertices",
                "mesh_faces",
                "volume_mm3",
                "mass_kg",
                "centroid_mm",
                "obb_size_mm",
                "mesh_method",
                "n_segment_points",
            )
        }
    return out


def _close(a, b, path="") -> list[str]:
    if isinstance(a, dict):
        if set(a) != set(b):
            return [f"{path}: keys {sorted(a)} != {sorted(b)}"]
        return [m for k in a for m in _close(a[k], b[k], f"{path}/{k}")]
    if isinstance(a, list):
        if len(a) != len(b):
            return [f"{path}: {len(a)} items != {len(b)}"]
        return [m for i, (x, y) in enumerate(zip(a, b)) for m in _close(x, y, f"{path}[{i}]")]
    if isinstance(a, float) and isinstance(b, (int, float)):
        return [] if np.isclose(a, b, rtol=1e-6, atol=1e-6) else [f"{path}: {a} != {b}"]
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]


def test_outputs_match_the_reference_recorded_before_the_move(tmp_path):
    expected = json.loads(REFERENCE.read_text())
    got = json.loads(json.dumps(compute_outputs(tmp_path)))
    mismatches = _close(got, expected)
    assert not mismatches, "\n".join(mismatches[:20])


if __name__ == "__main__" and "--record" in sys.argv:
    with tempfile.TemporaryDirectory() as d:
        REFERENCE.write_text(json.dumps(compute_outputs(Path(d)), indent=1) + "\n")
    print(f"wrote {REFERENCE}")
