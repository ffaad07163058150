"""Behaviour is pinned: the generators, the pose job and the catalogue worker give, from the same
seed, the outputs recorded in ``tests/data/reference_outputs.json`` — to within what holds on any
x86-64 machine.

Floating point is not the same everywhere: numpy picks SIMD kernels by CPU (AVX2, AVX-512; on
another CPU a sum or a sine can differ in its last bit), llvmpipe compiles its rasteriser for the
CPU it runs on, and a simulation or a particle filter amplifies those bits. So each output is
compared with the tolerance that its own computation keeps, written beside it (``TOL``):

- the cuboid generator's settled ground truth and depth: bodies settled to rest on a table,
  where a last-bit change moves a box by micrometres and a real change (layout, settling) by
  millimetres;
- the ICP baseline: deterministic numpy registration, nothing chaotic in it;
- the pipf estimates, modulo each box's symmetries: the touching scene's filter converges to the
  likelihood's optimum (estimates agree to micrometres across CPUs), the clutter scene's search at
  this small budget (8 particles, 2 iterations) ends wherever the resampling took it, within the
  posterior's width (measured: up to 1.6 mm and 0.3 deg between CPUs), so it is held to 5 mm
  and 2 deg of the reference; every estimate is also held to 5 mm and 8 deg of the truth;
- the stroke generator's strokes (drawn on rendered masks) and the catalogue's meshes (extracted
  from rendered depth): counts within a few percent, positions and sizes within a fraction of a
  pixel or millimetre.

These were checked by running the test with numpy's AVX2/FMA kernels switched off and llvmpipe
held to 128-bit vectors (``NPY_DISABLE_CPU_FEATURES="AVX2 FMA3 F16C AVX" LP_NATIVE_VECTOR_WIDTH=128``),
a stand-in for another CPU: the pipf clutter estimate then turns a square-faced box by 90 deg (a
symmetry) and moves by 0.7 mm, and every check still holds. The pipf rows were recorded again when the search
gained its object-wise sweeps (issue 22: the clutter scene's log-likelihood went from -41.8 to
-27.5, the touching scene's optimum is flat along one box's yaw and moved by 4.7 deg at equal
likelihood), on an AMD EPYC (AVX2), and passed again under that stand-in. ``python tests/test_reference_outputs.py
--record`` rewrites the whole file.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

REFERENCE = Path(__file__).parent / "data" / "reference_outputs.json"
BLOCK_PX = 16  # the depth is pinned as the median of each 16x16 block (0.1 mm units)

TOL = {
    "gt_t_m": 1e-4,  # settled ground truth: 0.1 mm ...
    "gt_R": 1e-3,  # ... and 1e-3 per rotation-matrix entry (0.06 deg)
    "depth_block_mm": 0.5,  # a block median within 0.5 mm ...
    "depth_block_share": 0.01,  # ... on all but 1 % of the blocks (an edge block whose object moved a pixel)
    "icp_t_mm": 0.01,
    "icp_R_deg": 0.01,
    "icp_loglik": 1e-6,  # relative
    "converged_t_mm": 1.0,  # the touching scene: the likelihood's optimum
    "converged_R_deg": 0.5,
    "converged_loglik": 0.01,  # relative
    "search_t_mm": 5.0,  # the clutter scene at 8 x 2: within the posterior's width, of the reference and of the truth
    "search_R_deg": 2.0,
    "search_loglik": 0.05,  # relative
    "truth_t_mm": 5.0,  # every pipf estimate at 8 x 2 against the truth (measured: at most 2.9 mm and
    "truth_R_deg": 8.0,  # 4.8 deg on three CPU set-ups): a property of the filter, not of the bits
    "count_share": 0.05,  # stroke points, catalogue point and mesh counts
    "stroke_px": 1.0,  # a stroke's mean pixel
    "mm": 0.5,  # catalogue centroid and box sizes
    "volume_share": 0.02,  # catalogue volume and mass
}
CONVERGED_SCENES = {1}  # touching; scene 2 is the clutter scene


def depth_blocks(depth_m: np.ndarray) -> list:
    """Median depth of each ``BLOCK_PX`` block, in 0.1 mm (0 where the block has no reading)."""
    h, w = (s // BLOCK_PX * BLOCK_PX for s in depth_m.shape)
    blocks = depth_m[:h, :w].reshape(h // BLOCK_PX, BLOCK_PX, w // BLOCK_PX, BLOCK_PX).transpose(0, 2, 1, 3)
    blocks = np.where(blocks > 0, blocks, np.nan).reshape(*blocks.shape[:2], -1)
    with np.errstate(all="ignore"):
        med = np.nanmedian(blocks, axis=-1)
    return np.rint(np.nan_to_num(med) * 1e4).astype(int).tolist()


def _cuboid_outputs(root: Path) -> dict:
    from plausible.datasets import bop_io

    out = {}
    for sdir in sorted((root / "test").iterdir()):
        cams = bop_io.load_scene_camera(sdir / "scene_camera.json")
        for im_id, gts in sorted(bop_io.load_scene_gt(sdir / "scene_gt.json").items()):
            depth = bop_io.load_depth(sdir / "depth" / f"{im_id:06d}.png", cams[im_id].depth_scale)
            out[f"{sdir.name}_{im_id}"] = {
                "depth_blocks": depth_blocks(depth),
                "gt": [[g.obj_id, *g.R_m2c.reshape(-1).tolist(), *g.t_m2c_m.tolist()] for g in gts],
            }
    return out


def _stroke_outputs(root: Path) -> dict:
    from plausible.datasets import strokes_io

    out = {}
    for path in strokes_io.list_stroke_files(root):
        sf = strokes_io.load_strokes(path)
        out[path.parent.name + "_" + path.stem] = [
            [a.annotation_id, s.kind, len(s.points_uv), *np.mean(s.points_uv, axis=0).tolist()]
            for a in sf.annotations
            for s in a.strokes
        ]
    return out


CATALOGUE_KEYS = (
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


def compute_outputs(tmp: Path) -> dict:
    """Every output the reference pins, computed in ``tmp``."""
    from plausible.datasets import results_io
    from plausible.datasets.stroke_dataset import StrokeDataset
    from plausible.jobs.catalogue.job import collect_items
    from plausible.jobs.catalogue.worker import CatalogueWorker
    from plausible.jobs.estimate import job as estimate_poses
    from plausible.jobs.generate.cuboids import GeneratorConfig, generate
    from plausible.jobs.generate.strokes import StrokeGeneratorConfig
    from plausible.jobs.generate.strokes import generate as generate_strokes
    from plausible.pipeline.catalogue.config import CatalogueConfig

    out: dict = {"estimates": {}, "catalogue": {}}
    root = generate(
        tmp / "cuboids",
        GeneratorConfig(scenes_per_category=1, categories=("touching", "clutter"), seed=0, profile="tabletop"),
        progress=False,
    )
    out["cuboids"] = _cuboid_outputs(root)
    for method in ("pipf", "icp"):
        config = estimate_poses.build_config(method, 0, 8, 2)
        estimate_poses.run(str(root), str(tmp / method), config, serial=True, progress=False)
        out["estimates"][method] = [
            [r["scene_id"], r["im_id"], r["obj_id"], *r["R_m2c"], *r["t_m2c_mm"], r["loglik"]]
            for r in results_io.load_all_estimates(tmp / method)  # sorted by scene and image
        ]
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
    out["strokes"] = _stroke_outputs(sroot)
    items, _ = collect_items(StrokeDataset(str(sroot), "test"))
    worker = CatalogueWorker(
        str(sroot), "test", str(tmp / "cat"), CatalogueConfig().to_dict(), 0, keep_for_recording=False
    )
    for it in items:
        row = worker.process(it)
        out["catalogue"][row["annotation_id"]] = {k: row.get(k) for k in CATALOGUE_KEYS}
    return out


# --------------------------------------------------------------------------- comparisons
def _off(what: str, got, ref, tol, relative: bool = False) -> list[str]:
    got, ref = np.asarray(got, float), np.asarray(ref, float)
    if got.shape != ref.shape:
        return [f"{what}: shape {got.shape} != {ref.shape}"]
    bound = tol * np.maximum(np.abs(ref), 1e-12) if relative else tol
    bad = np.abs(got - ref) > bound
    return [f"{what}: {got[bad].tolist()[:4]} != {ref[bad].tolist()[:4]} (tolerance {tol})"] if bad.any() else []


def _count_off(what: str, got: int | None, ref: int | None) -> list[str]:
    if got is None or ref is None:
        return [] if got == ref else [f"{what}: {got} != {ref}"]
    return [] if abs(got - ref) <= TOL["count_share"] * ref + 2 else [f"{what}: {got} != {ref}"]


def compare_cuboids(got: dict, ref: dict) -> list[str]:
    """Settled ground truth and block depths (see ``TOL``)."""
    if set(got) != set(ref):
        return [f"cuboid images {sorted(got)} != {sorted(ref)}"]
    out = []
    for k in ref:
        g, r = np.array(got[k]["gt"]), np.array(ref[k]["gt"])
        if g.shape != r.shape or (g[:, 0] != r[:, 0]).any():
            out.append(f"cuboids/{k}: objects {g[:, 0]} != {r[:, 0]}")
            continue
        out += _off(f"cuboids/{k}/R", g[:, 1:10], r[:, 1:10], TOL["gt_R"])
        out += _off(f"cuboids/{k}/t", g[:, 10:13], r[:, 10:13], TOL["gt_t_m"])
        gd, rd = np.array(got[k]["depth_blocks"]), np.array(ref[k]["depth_blocks"])
        share = np.mean(np.abs(gd - rd) > TOL["depth_block_mm"] * 10) if gd.shape == rd.shape else 1.0
        if share > TOL["depth_block_share"]:
            out.append(f"cuboids/{k}: {share:.1%} of the depth blocks differ by more than {TOL['depth_block_mm']} mm")
    return out


def _symmetries(root: Path) -> dict:
    from plausible.datasets.dataset import Dataset
    from plausible.pipeline.geometry import symmetry

    ds = Dataset(str(root), "test")
    return {i: symmetry.object_symmetries(ds.load_shape_model(i)) for i in ds.models_info}


def _pose_off(what: str, got: list, ref: list, syms: np.ndarray, t_mm: float, R_deg: float) -> list[str]:
    from plausible.pipeline.geometry import symmetry
    from plausible.pipeline.geometry.transforms import geodesic_angle

    R_got, R_ref = np.reshape(got[3:12], (3, 3)), np.reshape(ref[3:12], (3, 3))
    angle = np.degrees(geodesic_angle(R_got, symmetry.closest_symmetric_rotation(R_got, R_ref, syms)))
    dist = float(np.linalg.norm(np.subtract(got[12:15], ref[12:15])))
    return (
        [] if dist <= t_mm and angle <= R_deg else [f"{what}: {dist:.3f} mm, {angle:.3f} deg (allowed {t_mm}, {R_deg})"]
    )


def compare_estimates(got: dict, ref: dict, truth: dict, syms: dict) -> list[str]:
    """Per method and instance: ICP to the micrometre; pipf modulo symmetry, by scene (see ``TOL``)."""
    out = []
    for method in ref:
        g_rows, r_rows = got.get(method, []), ref[method]
        if [r[:3] for r in g_rows] != [r[:3] for r in r_rows]:
            out.append(f"{method}: instances {[r[:3] for r in g_rows]} != {[r[:3] for r in r_rows]}")
            continue
        for g, r in zip(g_rows, r_rows):
            what, s = f"{method}/{g[0]}_{g[1]}/obj {g[2]}", syms[g[2]]
            if method == "icp":
                out += _pose_off(what, g, r, s[:1], TOL["icp_t_mm"], TOL["icp_R_deg"])
                out += _off(f"{what}/loglik", g[15], r[15], TOL["icp_loglik"], relative=True)
                continue
            kind = "converged" if g[0] in CONVERGED_SCENES else "search"
            t_mm, R_deg = TOL[f"{kind}_t_mm"], TOL[f"{kind}_R_deg"]
            out += _pose_off(what, g, r, s, t_mm, R_deg)
            out += _off(f"{what}/loglik", g[15], r[15], TOL[f"{kind}_loglik"], relative=True)
            gt = next(x for x in truth[f"{g[0]:06d}_{g[1]}"]["gt"] if x[0] == g[2])
            gt_row = [*g[:3], *gt[1:10], *(np.array(gt[10:13]) * 1000.0)]
            out += _pose_off(f"{what} vs truth", g, gt_row, s, TOL["truth_t_mm"], TOL["truth_R_deg"])
    return out


def compare_strokes(got: dict, ref: dict) -> list[str]:
    """Same annotations and stroke kinds; point counts and mean pixels close (see ``TOL``)."""
    if set(got) != set(ref):
        return [f"stroke files {sorted(got)} != {sorted(ref)}"]
    out = []
    for k in ref:
        if [s[:2] for s in got[k]] != [s[:2] for s in ref[k]]:
            out.append(f"strokes/{k}: {[s[:2] for s in got[k]]} != {[s[:2] for s in ref[k]]}")
            continue
        for i, (g, r) in enumerate(zip(got[k], ref[k])):
            out += _count_off(f"strokes/{k}[{i}] points", g[2], r[2])
            out += _off(f"strokes/{k}[{i}] mean uv", g[3:], r[3:], TOL["stroke_px"])
    return out


def compare_catalogue(got: dict, ref: dict) -> list[str]:
    """Same status, failure and mesh method; counts, sizes and volumes close (see ``TOL``)."""
    if set(got) != set(ref):
        return [f"catalogue annotations {sorted(got)} != {sorted(ref)}"]
    out = []
    for a, r in ref.items():
        g = got[a]
        out += [
            f"catalogue/{a}/{k}: {g[k]!r} != {r[k]!r}" for k in ("status", "failure", "mesh_method") if g[k] != r[k]
        ]
        for k in ("n_points", "mesh_vertices", "mesh_faces", "n_segment_points"):
            out += _count_off(f"catalogue/{a}/{k}", g[k], r[k])
        for k in ("volume_mm3", "mass_kg"):
            if r[k] is not None:
                out += _off(f"catalogue/{a}/{k}", g[k], r[k], TOL["volume_share"], relative=True)
        for k in ("centroid_mm", "obb_size_mm"):
            if r[k] is not None:
                out += _off(f"catalogue/{a}/{k}", g[k], r[k], TOL["mm"])
    return out


def test_outputs_match_the_reference_within_what_holds_on_any_cpu(tmp_path):
    expected = json.loads(REFERENCE.read_text())
    got = json.loads(json.dumps(compute_outputs(tmp_path)))
    mismatches = (
        compare_cuboids(got["cuboids"], expected["cuboids"])
        + compare_estimates(
            got["estimates"], expected["estimates"], expected["cuboids"], _symmetries(tmp_path / "cuboids")
        )
        + compare_strokes(got["strokes"], expected["strokes"])
        + compare_catalogue(got["catalogue"], expected["catalogue"])
    )
    assert not mismatches, "\n".join(mismatches[:20])


def test_the_comparisons_catch_a_real_change():
    """Each comparison fails on a change of the size a behaviour change makes (a box moved by 2 mm,
    a turned non-symmetric estimate, a stroke point lost in ten, a mesh 5 % larger)."""
    expected = json.loads(REFERENCE.read_text())
    moved = json.loads(json.dumps(expected["cuboids"]))
    first = next(iter(moved))
    moved[first]["gt"][0][10] += 0.002
    assert compare_cuboids(moved, expected["cuboids"])
    icp = json.loads(json.dumps(expected["estimates"]))
    icp["icp"][0][12] += 0.1  # 0.1 mm
    ident = {r[2]: np.eye(3)[None] for m in expected["estimates"].values() for r in m}
    assert compare_estimates(icp, expected["estimates"], expected["cuboids"], ident)
    strokes = json.loads(json.dumps(expected["strokes"]))
    k = next(iter(strokes))
    strokes[k][0][2] = int(strokes[k][0][2] * 0.9) - 3
    assert compare_strokes(strokes, expected["strokes"])
    cat = json.loads(json.dumps(expected["catalogue"]))
    a = next(a for a, r in cat.items() if r["volume_mm3"])
    cat[a]["volume_mm3"] *= 1.05
    assert compare_catalogue(cat, expected["catalogue"])


if __name__ == "__main__" and "--record" in sys.argv:
    with tempfile.TemporaryDirectory() as d:
        REFERENCE.write_text(json.dumps(compute_outputs(Path(d)), indent=1) + "\n")
    print(f"wrote {REFERENCE}")
