"""What the catalogue costs: the same clutter set's errors with the catalogue's meshes and with the
true ones, per kind of object, side by side.

    python -m plausible.jobs.evaluate.model_gap OUT --dataset DATASET [--method pipf] [--split test]

Reads ``OUT/eval/<method>.json`` (estimated with the catalogue's models, ``OUT/models``) and
``OUT/true_models/eval/<method>.json`` (with the dataset's), as ``make run-pipeline`` writes
them. A catalogue model's frame is its mesh's principal axes, which need not come out in the
order and sense of the true mesh's, so the job also registers each true mesh onto its catalogue
mesh (ICP from the 24 axis-aligned starts: ``T_cat_true``), writes the catalogue run's
estimates re-expressed for the true models (``OUT/aligned/bop/``) and evaluates them
(``OUT/aligned/eval/``): the pose error the catalogue's meshes cost. ``OUT/pipeline.md`` (also
printed) gives per kind and overall the instances, mean position error (cm), symmetric
rotation error (deg), ADD-S and MSSD (mm): catalogue as estimated / aligned / true meshes /
gap (aligned - true), and each registration's residual.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np

from plausible.datasets import atomic, models_io, results_io
from plausible.datasets.dataset import Dataset
from plausible.jobs.common import cli
from plausible.jobs.evaluate import poses as evaluate_poses
from plausible.pipeline.geometry import box_faces
from plausible.pipeline.geometry.transforms import make_transform
from plausible.schemas import estimates as S

COLUMNS = (
    ("position_cm_mean", "pos cm"),
    ("rotation_deg_mean", "rot deg"),
    ("add_s_mm_mean", "ADD-S mm"),
    ("mssd_mm_mean", "MSSD mm"),
)


def _load(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise SystemExit(f"{path}: cannot read the evaluation ({e}); run `make eval` first") from e


def align_model(catalogue, true, samples: int = 1500) -> tuple[np.ndarray, float]:
    """``T_cat_true`` (4, 4, m): the true model's frame in the catalogue model's, and the mean
    RMS residual (mm) of true-surface points registered onto the catalogue surface (rigid ICP, the
    best of 24 axis-aligned starts).

    Parameters
    ----------
    catalogue, true : ObjectModel
    samples : int
        Surface points of each mesh.
    """
    import trimesh

    def surface(m):
        return trimesh.sample.sample_surface(trimesh.Trimesh(m.vertices, m.faces, process=False), samples, seed=0)[0]

    src, dst = surface(true), surface(catalogue)
    best = (np.eye(4), np.inf)
    for R0 in box_faces.axis_rotations().transpose(0, 2, 1):  # the 24 axis-aligned starts
        T, _, cost = trimesh.registration.icp(src, dst, initial=make_transform(R0, np.zeros(3)), max_iterations=30)
        if cost < best[1]:
            best = (np.asarray(T, np.float64), float(cost))
    return best[0], float(np.sqrt(best[1])) * 1000  # trimesh's cost is the mean squared distance


def aligned_rows(rows: list[dict], T_cat_true: dict[int, np.ndarray]) -> list[dict]:
    """The BOP CSV rows of a catalogue run as estimates of the true models:
    ``T_cam_true = T_cam_cat @ T_cat_true`` (rows of other obj_ids are dropped)."""
    out = []
    for r in rows:
        if r["obj_id"] not in T_cat_true:
            continue
        T = make_transform(r["R"], r["t_m"]) @ T_cat_true[r["obj_id"]]
        out.append(
            {
                S.STATUS: S.STATUS_OK,
                S.SCENE_ID: r["scene_id"],
                S.IM_ID: r["im_id"],
                S.OBJ_ID: r["obj_id"],
                S.SCORE: r["score"],
                S.R_M2C: T[:3, :3].reshape(-1).tolist(),
                S.T_M2C_MM: (T[:3, 3] * 1000).tolist(),
                S.TIME_S: r["time"],
            }
        )
    return out


def evaluate_aligned(out: Path, dataset: str, method: str, split: str) -> tuple[dict, dict[int, float]]:
    """Register the true models onto the catalogue's, evaluate the re-expressed estimates in
    ``OUT/aligned``; returns (the evaluation, residual mm per obj_id)."""
    ds = Dataset(dataset, split)
    catalogue = models_io.load_models(out / "models")
    transforms, residual = {}, {}
    for obj_id, model in catalogue.items():
        if obj_id in ds.models_info:
            transforms[obj_id], residual[obj_id] = align_model(model, ds.load_model(obj_id))
    csv = results_io.bop_csv_path(out, method, ds.name, split)
    aligned = out / "aligned"
    results_io.save_bop_csv(
        results_io.bop_csv_path(aligned, method, ds.name, split),
        aligned_rows(results_io.load_bop_csv(csv), transforms),
    )
    if (out / "run.json").is_file():  # the seed and world frame the estimator used
        shutil.copyfile(out / "run.json", aligned / "run.json")
    atomic.write_json(aligned / "T_cat_true.json", {str(k): T.reshape(-1).tolist() for k, T in transforms.items()})
    return evaluate_poses.evaluate(dataset, str(aligned), method, split), residual


def gap_table(catalogue: dict, aligned: dict, true: dict) -> str:
    """A Markdown table: per role and ALL, each error as catalogue / aligned / true / gap."""
    cols = [c for c in COLUMNS if c[0] in true.get("all", {})]
    head = "| kind | n | " + " | ".join(f"{name}: cat / aligned / true / gap" for _, name in cols) + " |"
    lines = [head, "|" + "---|" * (2 + len(cols))]
    roles = sorted(true["by_role"])
    groups = [(k, catalogue["by_role"].get(k, {}), aligned["by_role"].get(k, {}), true["by_role"][k]) for k in roles]
    groups.append(("ALL", catalogue.get("all", {}), aligned.get("all", {}), true.get("all", {})))
    for name, c, a, t in groups:
        cells = []
        for key, _ in cols:
            vals = [f"{d[key]:.1f}" if key in d else "-" for d in (c, a, t)]
            gap = f"{a[key] - t[key]:+.1f}" if key in a and key in t else "-"
            cells.append(" / ".join(vals + [gap]))
        lines.append(f"| {name} | {t.get('n', 0)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def build_parser(prog: str = "python -m plausible.jobs.evaluate.model_gap") -> argparse.ArgumentParser:
    """The comparison's options (``--help``)."""
    ap = cli.job_parser(prog, __doc__, show_defaults=False)
    ap.add_argument("out", help="make run-pipeline's OUT")
    ap.add_argument("--dataset", required=True, help="the clutter dataset (its models are the true ones)")
    ap.add_argument("--method", default="pipf", help="the method evaluated")
    cli.add_split(ap)
    return ap


def run_from_args(args: argparse.Namespace, progress: bool) -> int:
    """Evaluate the aligned estimates, write ``OUT/pipeline.md`` and print it."""
    out = Path(args.out)
    cat = _load(out / "eval" / f"{args.method}.json")
    true = _load(out / "true_models" / "eval" / f"{args.method}.json")
    aligned, residual = evaluate_aligned(out, args.dataset, args.method, args.split)
    names = {i: m.name for i, m in models_io.load_models(Path(args.dataset) / "models").items()}
    fits = ", ".join(f"{names.get(i, i)} {r:.1f}" for i, r in sorted(residual.items()))
    text = (
        f"# Catalogue meshes against true meshes ({args.method}, {true.get('dataset', '?')})\n\n"
        "Errors against the true meshes and their symmetries. cat: the catalogue run as estimated (its "
        "models' frames); aligned: the same estimates moved onto the true models by registering each true "
        "mesh onto its catalogue mesh; true: estimated with the true meshes; gap: aligned - true.\n\n"
        + gap_table(cat, aligned, true)
        + f"\n\nRegistration residual (RMS, mm): {fits}\n"
    )
    atomic.write_text(out / "pipeline.md", text)
    print(text)
    return cli.EXIT_OK


def main(argv: list[str] | None = None, prog: str = "python -m plausible.jobs.evaluate.model_gap") -> int:
    """Command line (:mod:`plausible.jobs.common.cli`): exit 0, 2 when the dataset is bad, 1 with
    a message when an evaluation to compare is missing."""
    return cli.run_main(build_parser(prog), argv, run_from_args)


if __name__ == "__main__":
    sys.exit(main())
