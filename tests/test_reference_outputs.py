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
likelihood), on an AMD EPYC (AVX2), and passed again under that stand-in; and again in issue 30 (the sweeps'
polish margin, the ray cast's box slabs shared with the meshes' open3d ray cast): the pipf rows did not move, the
ICP baseline's log-likelihood by 1.2e-4, the generators' and the catalogue's outputs by last bits (3e-11); and in
issue 31 (the support tree first in the search): the touching scene's log-likelihood went from -8.53 to -8.09, the
clutter scene's from -27.5 to -29.9 at this small budget, the other rows did not move, and it passed again under the
stand-in. ``python tests/test_reference_outputs.py --record`` rewrites the whole file.

Each comparison (settled truth, depth blocks, icp, pipf converged, pipf search, pipf vs truth,
log-likelihood, strokes, catalogue) is a named function in ``COMPARISONS`` with the tolerances it
applies and a change of the recorded outputs that moves what it compares by a factor of one of
them. ``test_each_comparison_fails_just_over_its_tolerance_and_passes_just_under`` (one case per
comparison and tolerance) shows each failing on the recorded outputs changed by 1.01 x the
tolerance, passing at 0.99 x, and the other comparisons passing that change;
``python tests/test_reference_outputs.py --show`` prints what each comparison says of both.
"""

from __future__ import annotations

import json
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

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
    "count_share": 0.05,  # stroke points, catalogue point and mesh counts: within 5 % ...
    "count_slack": 2,  # ... and 2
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
# Each comparison is a named function of (got, ref, symmetries) -> mismatches, over the whole
# outputs, with the tolerances of ``TOL`` it applies and a change ("nudge") of the recorded outputs
# that moves what it compares by ``factor`` times one of those tolerances (``COMPARISONS``).
def _off(what: str, got, ref, tol, relative: bool = False) -> list[str]:
    got, ref = np.asarray(got, float), np.asarray(ref, float)
    if got.shape != ref.shape:
        return [f"{what}: shape {got.shape} != {ref.shape}"]
    bound = tol * np.maximum(np.abs(ref), 1e-12) if relative else tol
    bad = np.abs(got - ref) > bound
    return [f"{what}: {got[bad].tolist()[:4]} != {ref[bad].tolist()[:4]} (tolerance {tol})"] if bad.any() else []


def _count_off(what: str, got: float | None, ref: int | None) -> list[str]:
    if got is None or ref is None:
        return [] if got == ref else [f"{what}: {got} != {ref}"]
    bound = TOL["count_share"] * ref + TOL["count_slack"]
    return [] if abs(got - ref) <= bound else [f"{what}: {got} != {ref} (allowed {bound:g})"]


def _same_keys(what: str, got: dict, ref: dict) -> list[str]:
    return [] if set(got) == set(ref) else [f"{what} {sorted(got)} != {sorted(ref)}"]


def _truth_pairs(got: dict, ref: dict) -> tuple[list, list[str]]:
    """``(key, got gt array, ref gt array)`` per cuboid image whose objects agree, and the mismatches."""
    g_c, r_c = got["cuboids"], ref["cuboids"]
    if bad := _same_keys("cuboid images", g_c, r_c):
        return [], bad
    pairs, out = [], []
    for k in r_c:
        g, r = np.array(g_c[k]["gt"]), np.array(r_c[k]["gt"])
        if g.shape != r.shape or (g[:, 0] != r[:, 0]).any():
            out.append(f"cuboids/{k}: objects {g[:, 0]} != {r[:, 0]}")
        else:
            pairs.append((k, g, r))
    return pairs, out


def compare_settled_truth(got: dict, ref: dict, syms: dict) -> list[str]:
    """The generator's settled ground truth: the same objects, rotation entries and positions close."""
    pairs, out = _truth_pairs(got, ref)
    for k, g, r in pairs:
        out += _off(f"cuboids/{k}/R", g[:, 1:10], r[:, 1:10], TOL["gt_R"])
        out += _off(f"cuboids/{k}/t", g[:, 10:13], r[:, 10:13], TOL["gt_t_m"])
    return out


def compare_depth_blocks(got: dict, ref: dict, syms: dict) -> list[str]:
    """The rendered depth: all but ``depth_block_share`` of each image's block medians close."""
    g_c, r_c = got["cuboids"], ref["cuboids"]
    out = _same_keys("cuboid images", g_c, r_c)
    for k in r_c if not out else ():
        gd, rd = np.array(g_c[k]["depth_blocks"]), np.array(r_c[k]["depth_blocks"])
        share = np.mean(np.abs(gd - rd) > TOL["depth_block_mm"] * 10) if gd.shape == rd.shape else 1.0
        if share > TOL["depth_block_share"]:
            out.append(f"cuboids/{k}: {share:.2%} of the depth blocks differ by more than {TOL['depth_block_mm']} mm")
    return out


def _kind(row: list) -> str:
    """Which pipf tolerance an estimate row is held to: ``converged`` (the touching scene) or ``search``."""
    return "converged" if row[0] in CONVERGED_SCENES else "search"


def _rows(got: dict, ref: dict, method: str, kind: str | None = None) -> tuple[list, list[str]]:
    """The (got, ref) estimate rows of ``method`` (of one ``kind`` of scene), and the mismatches of
    the instances themselves."""
    g_rows, r_rows = got["estimates"].get(method, []), ref["estimates"][method]
    if [r[:3] for r in g_rows] != [r[:3] for r in r_rows]:
        return [], [f"{method}: instances {[r[:3] for r in g_rows]} != {[r[:3] for r in r_rows]}"]
    return [(g, r) for g, r in zip(g_rows, r_rows) if kind in (None, _kind(g))], []


def _what(method: str, row: list) -> str:
    return f"{method}/{row[0]}_{row[1]}/obj {row[2]}"


def _pose_off(what: str, got: list, ref: list, syms: np.ndarray, t_mm: float, R_deg: float) -> list[str]:
    from plausible.pipeline.geometry import symmetry
    from plausible.pipeline.geometry.transforms import geodesic_angle

    R_got, R_ref = np.reshape(got[3:12], (3, 3)), np.reshape(ref[3:12], (3, 3))
    angle = np.degrees(geodesic_angle(R_got, symmetry.closest_symmetric_rotation(R_got, R_ref, syms)))
    dist = float(np.linalg.norm(np.subtract(got[12:15], ref[12:15])))
    return (
        [] if dist <= t_mm and angle <= R_deg else [f"{what}: {dist:.4f} mm, {angle:.4f} deg (allowed {t_mm}, {R_deg})"]
    )


def compare_icp(got: dict, ref: dict, syms: dict) -> list[str]:
    """The ICP baseline to the micrometre, no symmetry allowed, and its log-likelihood."""
    pairs, out = _rows(got, ref, "icp")
    for g, r in pairs:
        out += _pose_off(_what("icp", g), g, r, np.eye(3)[None], TOL["icp_t_mm"], TOL["icp_R_deg"])
        out += _off(f"{_what('icp', g)}/loglik", g[15], r[15], TOL["icp_loglik"], relative=True)
    return out


def _compare_pipf(got: dict, ref: dict, syms: dict, kind: str) -> list[str]:
    pairs, out = _rows(got, ref, "pipf", kind)
    for g, r in pairs:
        out += _pose_off(_what("pipf", g), g, r, syms[g[2]], TOL[f"{kind}_t_mm"], TOL[f"{kind}_R_deg"])
    return out


def compare_pipf_converged(got: dict, ref: dict, syms: dict) -> list[str]:
    """The touching scene's pipf estimates (the likelihood's optimum), modulo each box's symmetries."""
    return _compare_pipf(got, ref, syms, "converged")


def compare_pipf_search(got: dict, ref: dict, syms: dict) -> list[str]:
    """The clutter scene's pipf estimates (the search at 8 x 2), modulo each box's symmetries."""
    return _compare_pipf(got, ref, syms, "search")


def compare_loglik(got: dict, ref: dict, syms: dict) -> list[str]:
    """The pipf estimates' log-likelihoods, relative, by kind of scene."""
    pairs, out = _rows(got, ref, "pipf")
    for g, r in pairs:
        out += _off(f"{_what('pipf', g)}/loglik", g[15], r[15], TOL[f"{_kind(g)}_loglik"], relative=True)
    return out


def _truth_row(truth: dict, row: list) -> list:
    """The ground truth of an estimate row's instance, as an estimate row (mm)."""
    gt = next(x for x in truth[f"{row[0]:06d}_{row[1]}"]["gt"] if x[0] == row[2])
    return [*row[:3], *gt[1:10], *(np.array(gt[10:13]) * 1000.0)]


def compare_pipf_truth(got: dict, ref: dict, syms: dict) -> list[str]:
    """Every pipf estimate against the reference's ground truth, modulo symmetries."""
    pairs, out = _rows(got, ref, "pipf")
    for g, _ in pairs:
        t = _truth_row(ref["cuboids"], g)
        out += _pose_off(f"{_what('pipf', g)} vs truth", g, t, syms[g[2]], TOL["truth_t_mm"], TOL["truth_R_deg"])
    return out


def compare_strokes(got: dict, ref: dict, syms: dict) -> list[str]:
    """Same annotations and stroke kinds; point counts and mean pixels close."""
    g_s, r_s = got["strokes"], ref["strokes"]
    out = _same_keys("stroke files", g_s, r_s)
    for k in r_s if not out else ():
        if [s[:2] for s in g_s[k]] != [s[:2] for s in r_s[k]]:
            out.append(f"strokes/{k}: {[s[:2] for s in g_s[k]]} != {[s[:2] for s in r_s[k]]}")
            continue
        for i, (g, r) in enumerate(zip(g_s[k], r_s[k])):
            out += _count_off(f"strokes/{k}[{i}] points", g[2], r[2])
            out += _off(f"strokes/{k}[{i}] mean uv", g[3:], r[3:], TOL["stroke_px"])
    return out


CATALOGUE_CLOSE = {"volume_mm3": "volume_share", "mass_kg": "volume_share", "centroid_mm": "mm", "obb_size_mm": "mm"}


def _catalogue_row_off(a: str, g: dict, r: dict) -> list[str]:
    out = [f"catalogue/{a}/{k}: {g[k]!r} != {r[k]!r}" for k in ("status", "failure", "mesh_method") if g[k] != r[k]]
    for k in ("n_points", "mesh_vertices", "mesh_faces", "n_segment_points"):
        out += _count_off(f"catalogue/{a}/{k}", g[k], r[k])
    for k, tol in CATALOGUE_CLOSE.items():  # volumes relative, millimetres absolute
        if r[k] is not None:
            out += _off(f"catalogue/{a}/{k}", g[k], r[k], TOL[tol], relative=tol == "volume_share")
    return out


def compare_catalogue(got: dict, ref: dict, syms: dict) -> list[str]:
    """Same status, failure and mesh method; counts, sizes and volumes close."""
    g_c, r_c = got["catalogue"], ref["catalogue"]
    out = _same_keys("catalogue annotations", g_c, r_c)
    for a in r_c if not out else ():
        out += _catalogue_row_off(a, g_c[a], r_c[a])
    return out


# --------------------------------------------------------------------------- nudges
# ``nudge(outputs, key, factor, syms)`` moves, in place, one recorded output by ``factor`` times
# ``TOL[key]`` in what that tolerance bounds, and in a way the other comparisons do not see.
def _first(d: dict):
    return d[next(iter(d))]


def nudge_settled_truth(out: dict, key: str, factor: float, syms: dict) -> None:
    """The first image's first object: its x (``gt_t_m``) or its R[0, 0] (``gt_R``)."""
    _first(out["cuboids"])["gt"][0][10 if key == "gt_t_m" else 1] += factor * TOL[key]


def nudge_depth_blocks(out: dict, key: str, factor: float, syms: dict) -> None:
    """The first image: every block by ``factor`` x 0.5 mm, or ``factor`` x 1 % of its blocks by 10 mm."""
    image = _first(out["cuboids"])
    blocks = np.array(image["depth_blocks"], float)
    if key == "depth_block_mm":
        blocks += factor * TOL[key] * 10  # 0.1 mm units
    else:
        blocks.flat[: int(np.ceil(factor * TOL[key] * blocks.size))] += 100
    image["depth_blocks"] = blocks.tolist()


def _turn(row: list, deg: float, axis) -> None:
    """Turn an estimate row's rotation by ``deg`` about the model-frame ``axis``."""
    from scipy.spatial.transform import Rotation

    turn = Rotation.from_rotvec(np.radians(deg) * np.asarray(axis, float) / np.linalg.norm(axis)).as_matrix()
    row[3:12] = (np.reshape(row[3:12], (3, 3)) @ turn).reshape(-1).tolist()


def nudge_icp(out: dict, key: str, factor: float, syms: dict) -> None:
    """The first ICP estimate: along x, about z, or its log-likelihood."""
    row, amount = out["estimates"]["icp"][0], factor * TOL[key]
    if key == "icp_t_mm":
        row[12] += amount
    elif key == "icp_R_deg":
        _turn(row, amount, (0.0, 0.0, 1.0))
    else:
        row[15] *= 1 + amount


def _towards(row: list, target: list, syms: np.ndarray, mm: float = 0.0, deg: float = 0.0) -> None:
    """Move an estimate row by ``mm`` towards ``target``'s position and turn it by ``deg`` towards its
    closest symmetric rotation (negative: away from it)."""
    from scipy.spatial.transform import Rotation

    from plausible.pipeline.geometry import symmetry

    t, t_target = np.array(row[12:15]), np.array(target[12:15])
    row[12:15] = (t + mm * (t_target - t) / np.linalg.norm(t_target - t)).tolist()
    R = np.reshape(row[3:12], (3, 3))
    R_target = symmetry.closest_symmetric_rotation(R, np.reshape(target[3:12], (3, 3)), syms)
    _turn(row, deg, Rotation.from_matrix(R.T @ R_target).as_rotvec())


def _nudge_pipf(out: dict, key: str, factor: float, syms: dict) -> None:
    """The first estimate of the key's kind of scene, moved or turned towards the truth (so that the
    check against the truth does not see it)."""
    kind = key.split("_")[0]
    row = next(r for r in out["estimates"]["pipf"] if _kind(r) == kind)
    step = {"mm" if key.endswith("_t_mm") else "deg": factor * TOL[key]}
    _towards(row, _truth_row(out["cuboids"], row), syms[row[2]], **step)


def _truth_gap(row: list, truth: dict, syms: dict) -> tuple[float, float]:
    from plausible.pipeline.geometry import symmetry
    from plausible.pipeline.geometry.transforms import geodesic_angle

    t = _truth_row(truth, row)
    R, R_t = np.reshape(row[3:12], (3, 3)), np.reshape(t[3:12], (3, 3))
    deg = np.degrees(geodesic_angle(R, symmetry.closest_symmetric_rotation(R, R_t, syms[row[2]])))
    return float(np.linalg.norm(np.subtract(row[12:15], t[12:15]))), float(deg)


def nudge_pipf_truth(out: dict, key: str, factor: float, syms: dict) -> None:
    """The clutter scene's estimate farthest from the truth, put ``factor`` x the tolerance from it
    (away from the truth along the line, or the geodesic, through the recorded estimate)."""
    axis = 0 if key == "truth_t_mm" else 1
    rows = [r for r in out["estimates"]["pipf"] if _kind(r) == "search"]
    row = max(rows, key=lambda r: _truth_gap(r, out["cuboids"], syms)[axis])
    gap = _truth_gap(row, out["cuboids"], syms)[axis]
    step = {"mm" if axis == 0 else "deg": gap - factor * TOL[key]}  # negative: away
    _towards(row, _truth_row(out["cuboids"], row), syms[row[2]], **step)


def nudge_loglik(out: dict, key: str, factor: float, syms: dict) -> None:
    """The first log-likelihood of the key's kind of scene, relative."""
    row = next(r for r in out["estimates"]["pipf"] if _kind(r) == key.split("_")[0])
    row[15] *= 1 + factor * TOL[key]


def nudge_strokes(out: dict, key: str, factor: float, syms: dict) -> None:
    """The first stroke: its point count (``count_share`` and ``count_slack``) or its mean u."""
    stroke = _first(out["strokes"])[0]
    if key == "count_share":
        stroke[2] += factor * (TOL["count_share"] * stroke[2] + TOL["count_slack"])
    else:
        stroke[3] += factor * TOL[key]


def nudge_catalogue(out: dict, key: str, factor: float, syms: dict) -> None:
    """The first meshed annotation: its point count, its centroid's x or its volume."""
    row = next(r for r in out["catalogue"].values() if r["volume_mm3"])
    if key == "count_share":
        row["n_points"] += factor * (TOL["count_share"] * row["n_points"] + TOL["count_slack"])
    elif key == "mm":
        row["centroid_mm"][0] += factor * TOL[key]
    else:
        row["volume_mm3"] *= 1 + factor * TOL[key]


@dataclass(frozen=True)
class Comparison:
    compare: Callable[[dict, dict, dict], list[str]]  # (got, ref, symmetries) -> mismatches
    tolerances: tuple[str, ...]  # the keys of TOL it applies
    nudge: Callable[[dict, str, float, dict], None]  # see "nudges" above


COMPARISONS = {
    "settled truth": Comparison(compare_settled_truth, ("gt_t_m", "gt_R"), nudge_settled_truth),
    "depth blocks": Comparison(compare_depth_blocks, ("depth_block_mm", "depth_block_share"), nudge_depth_blocks),
    "icp": Comparison(compare_icp, ("icp_t_mm", "icp_R_deg", "icp_loglik"), nudge_icp),
    "pipf converged": Comparison(compare_pipf_converged, ("converged_t_mm", "converged_R_deg"), _nudge_pipf),
    "pipf search": Comparison(compare_pipf_search, ("search_t_mm", "search_R_deg"), _nudge_pipf),
    "pipf vs truth": Comparison(compare_pipf_truth, ("truth_t_mm", "truth_R_deg"), nudge_pipf_truth),
    "log-likelihood": Comparison(compare_loglik, ("converged_loglik", "search_loglik"), nudge_loglik),
    "strokes": Comparison(compare_strokes, ("count_share", "stroke_px"), nudge_strokes),
    "catalogue": Comparison(compare_catalogue, ("count_share", "mm", "volume_share"), nudge_catalogue),
}
CASES = [(name, key) for name, c in COMPARISONS.items() for key in c.tolerances]
# Where a change just over a tolerance is also over another comparison's: the truth's rotation
# bound (8 deg) is looser than the clutter estimates' bound to the reference (2 deg) plus their
# recorded distance to the truth (at most 4.8 deg), so an estimate 8 deg off the truth is always
# also over 2 deg off the reference.
ALSO_OVER = {("pipf vs truth", "truth_R_deg"): {"pipf search"}}


def reference_symmetries() -> dict:
    """Each tabletop box's symmetries ``(k, 3, 3)``, by obj_id (what the dataset's models give)."""
    from plausible.pipeline.geometry.symmetry import box_symmetries
    from plausible.pipeline.synth.cuboid_scenes import BOXES_MM, box_size_m

    return {i: box_symmetries(box_size_m(i)) for i in BOXES_MM}


def _dataset_symmetries(root: Path) -> dict:
    """Each model's symmetries as the generated dataset's models give them (what the evaluation uses)."""
    from plausible.datasets.dataset import Dataset
    from plausible.pipeline.geometry import symmetry

    ds = Dataset(str(root), "test")
    return {i: symmetry.object_symmetries(ds.load_shape_model(i)) for i in ds.models_info}


def _same_rotations(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two sets of rotations ``(k, 3, 3)`` are the same set."""
    return len(a) == len(b) and all(np.abs(b - R).max(axis=(1, 2)).min() < 1e-9 for R in a)


def mismatches(got: dict, ref: dict, syms: dict) -> dict[str, list[str]]:
    """What each comparison says of ``got`` against ``ref``: name -> mismatches."""
    return {name: c.compare(got, ref, syms) for name, c in COMPARISONS.items()}


def nudged(ref: dict, name: str, key: str, factor: float, syms: dict) -> dict:
    """A copy of the recorded outputs ``ref`` with comparison ``name``'s nudge of ``factor`` x ``TOL[key]``."""
    out = json.loads(json.dumps(ref))
    COMPARISONS[name].nudge(out, key, factor, syms)
    return out


def verdicts(ref: dict, name: str, key: str, syms: dict) -> dict:
    """What the comparisons say of the recorded outputs nudged just over (x1.01) and just under
    (x0.99) ``TOL[key]``: this comparison's mismatches at each, and the other comparisons over."""
    over, under = (mismatches(nudged(ref, name, key, f, syms), ref, syms) for f in (1.01, 0.99))
    return {"over": over.pop(name), "under": under.pop(name), "others_over": {n for n, m in over.items() if m}}


def test_outputs_match_the_reference_within_what_holds_on_any_cpu(tmp_path):
    expected = json.loads(REFERENCE.read_text())
    got = json.loads(json.dumps(compute_outputs(tmp_path)))
    syms = reference_symmetries()
    from_models = _dataset_symmetries(tmp_path / "cuboids")
    assert all(_same_rotations(syms[i], from_models[i]) for i in from_models)
    said = [f"{name}: {m}" for name, ms in mismatches(got, expected, syms).items() for m in ms]
    assert not said, "\n".join(said[:20])


@pytest.fixture(scope="module")
def reference() -> dict:
    return json.loads(REFERENCE.read_text())


def test_the_recorded_outputs_pass_every_comparison(reference):
    assert mismatches(reference, reference, reference_symmetries()) == {name: [] for name in COMPARISONS}


@pytest.mark.parametrize(("name", "key"), CASES, ids=[f"{n}[{k}]" for n, k in CASES])
def test_each_comparison_fails_just_over_its_tolerance_and_passes_just_under(reference, name, key):
    """The recorded outputs changed by 1.01 x a tolerance fail that comparison, by 0.99 x pass it;
    the other comparisons pass the change (but where ``ALSO_OVER`` says why not)."""
    v = verdicts(reference, name, key, reference_symmetries())
    assert v["over"], f"{name} does not see a change of 1.01 x {key} = {1.01 * TOL[key]:g}"
    assert not v["under"], f"{name} fails on a change of 0.99 x {key}: {v['under']}"
    assert v["others_over"] == ALSO_OVER.get((name, key), set())


def show_verdicts() -> str:
    """Per comparison and tolerance, what it says of the recorded outputs nudged just over and under."""
    ref, syms = json.loads(REFERENCE.read_text()), reference_symmetries()
    lines = []
    for name, key in CASES:
        v = verdicts(ref, name, key, syms)
        lines.append(f"{name} [{key} = {TOL[key]:g}]")
        lines.append(f"  x1.01: FAILS: {'; '.join(v['over'])}" if v["over"] else "  x1.01: passes (!)")
        lines.append(f"  x0.99: {'passes' if not v['under'] else 'FAILS (!): ' + '; '.join(v['under'])}")
        lines.append(f"  other comparisons over at x1.01: {', '.join(sorted(v['others_over'])) or 'none'}")
    return "\n".join(lines)


if __name__ == "__main__" and "--record" in sys.argv:
    with tempfile.TemporaryDirectory() as d:
        REFERENCE.write_text(json.dumps(compute_outputs(Path(d)), indent=1) + "\n")
    print(f"wrote {REFERENCE}")
elif __name__ == "__main__" and "--show" in sys.argv:
    print(show_verdicts())
