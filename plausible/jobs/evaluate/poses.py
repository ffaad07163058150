"""Evaluation of pose estimates read from a BOP results CSV, so it works on any method's output.

    plausible evaluate --dataset DATASET --out OUT [--method pipf]

Per category and per object role (from ``dataset_info.json`` when the generator wrote it):
position error (cm) and roll / pitch / yaw error (deg) as mean and variance, as in the
paper's Table I, against the ground-truth rotation closest to the estimate among the
model's symmetries; the symmetric geodesic rotation error; ADD-S; the share within 1 cm and
5 degrees; physical plausibility of each estimated scene (largest penetration, displacement
after 1 s of simulation, unsupported objects); wall time and particle evaluations per image.
On a sequence dataset whose scenes have ``scene_events.json`` (FORMATS.md, "Sequences"), also
event detection (per event kind and per action: true and false positives, false negatives,
precision, recall; an event counts as detected only in the frame it happens, so one reported a
frame late is a miss and an invented event) and presence (instances reported present that the
frame's ground truth does not hold, and instances it holds reported away), from the estimates
rows (:mod:`plausible.pipeline.evaluation.events`).
Writes ``OUT/eval/<method>.json`` and prints the table.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from plausible.datasets import atomic, bop_io, models_io, results_io
from plausible.datasets.bop_io import DatasetError
from plausible.datasets.dataset import Dataset, in_shape_frame
from plausible.jobs.common import cli, world_frame
from plausible.jobs.evaluate.labels import LabelChecks
from plausible.jobs.evaluate.search_gap import GapScorer, failure_counts, instance_right, outcome
from plausible.pipeline.evaluation import events as event_counts
from plausible.pipeline.evaluation import pose_errors
from plausible.pipeline.geometry.transforms import make_transform, matrix_to_pose7
from plausible.pipeline.pose.config import PhysicsConfig
from plausible.pipeline.types import ImageKey

UNSUPPORTED_GAP_M = 0.005  # an object farther than this from everything else floats
AMBIGUOUS_BELOW = 0.9  # an instance whose confidence is below this could as well be elsewhere
LOW_EXPLAINED = 0.9  # images whose estimate explains less of the depth on the table are listed


def run_settings(out_dir: str | Path) -> tuple[int, bool]:
    """The run seed and ``refine_given_plane`` of the run in ``out_dir`` (its run.json), else the
    defaults (seed 0, refine): the world frame the estimator used is rebuilt from them."""
    path = Path(out_dir) / "run.json"
    try:
        cfg = json.loads(path.read_text())["config"]
        return int(cfg["seed"]), bool(cfg.get("refine_given_plane", True))
    except (OSError, ValueError, KeyError, TypeError):
        return 0, True


def load_image_with_frame(ds: Dataset, key: ImageKey, settings: tuple[int, bool] = (0, True)):
    """An image in the world frame the estimator used (:func:`plausible.jobs.common.world_frame.framed_image`)."""
    return world_frame.framed_image(ds, key, *settings)


def evaluate(
    dataset_dir: str,
    out_dir: str,
    method: str = "pipf",
    split: str = "test",
    plausibility: bool = True,
    search_gap: bool = True,
) -> dict:
    """Evaluate ``OUT/bop/<method>_<dataset>-<split>.csv`` against the dataset's ground truth.

    Returns the report also written to ``OUT/eval/<method>.json``: ``by_category``,
    ``by_role`` and ``all`` summaries, and the ``instances`` and ``images`` they summarise. With
    ``search_gap``, each image also has the ground truth's and the estimate's log-likelihood
    and its ``outcome`` (right, search or model failure: :mod:`plausible.jobs.evaluate.search_gap`).
    When the dataset's scenes have ``scene_events.json``, also ``events`` and ``presence``
    (:func:`sequence_summaries`). Where a scene has ``boxes2d_eval_only.json``, its images have
    ``on_box``, ``labelled_boxes`` and ``box_iou_min`` and the report ``boxes2d`` (one row per
    estimated instance and per labelled object left without one, with its IoU); where
    ``dataset_info.json`` states ``relations``, each image has them checked
    (:mod:`plausible.jobs.evaluate.labels`).
    Raises FileNotFoundError naming the CSV when there is none.
    """
    ds = Dataset(dataset_dir, split)
    csv_path = results_io.bop_csv_path(out_dir, method, ds.name, split)
    by_image = rows_by_image(results_io.load_bop_csv(csv_path))
    scenes = scene_info(ds)
    settings = run_settings(out_dir)
    estimates = results_io.estimates_by_image(out_dir)  # the committed estimates, read once
    models = _Models(ds)
    physics = _Plausibility() if plausibility else None
    gaps = GapScorer(ds, out_dir, models.shape) if search_gap else None
    labels = LabelChecks(ds, models.model)
    instances, images, boxes = [], [], []
    try:
        for (scene_id, im_id), est in sorted(by_image.items()):
            rec = load_image_with_frame(ds, ImageKey(scene_id, im_id), settings)
            meta = scenes.get(str(scene_id), {})
            er = estimates.get((scene_id, im_id))
            rows = instance_rows(ds, rec, meta, est, er, models)
            instances += rows
            image = image_row(rec.key, meta, est, er)
            checked, box_rows = labels.of_image(rec, est, er)
            image.update(checked)
            boxes += box_rows
            if physics is not None:
                image.update(physics.of_image(rec, est, models))
            if gaps is not None and rec.gt:
                image.update(_gap_of_image(gaps, rec, est, rows, models))
            images.append(image)
    finally:
        for worker in (physics, gaps, labels):
            if worker is not None:
                worker.close()
    report = {"method": method, "dataset": ds.name, "split": split, "csv": str(csv_path)}
    report.update(summaries(instances, images))
    report.update(sequence_summaries(ds, estimates))
    if boxes:
        report["boxes2d"] = boxes
    atomic.write_json(Path(out_dir) / "eval" / f"{method}.json", report)
    return report


def scene_info(ds: Dataset) -> dict:
    """``dataset_info.json``'s ``scenes`` (category and object roles per scene id), ``{}`` without one."""
    info_path = ds.root / "dataset_info.json"
    return json.loads(info_path.read_text()).get("scenes", {}) if info_path.exists() else {}


def scene_events(ds: Dataset) -> dict[int, dict]:
    """``scene_id -> {"<im_id>": [{"obj_id", "event", "action"}]}`` of every scene of the split that
    has a ``scene_events.json`` (the sequence generator's; FORMATS.md, "Sequences"), ``{}`` when none has."""
    split = ds.root / ds.split
    out = {}
    for path in sorted(split.glob("*/scene_events.json")):
        if not path.parent.name.isdigit():
            continue
        try:
            events = json.loads(path.read_text())
        except ValueError as e:
            raise DatasetError(f"{path}: not valid JSON ({e})") from e
        if not isinstance(events, dict) or not all(isinstance(v, list) for v in events.values()):
            raise DatasetError(f'{path}: expected {{"<im_id>": [{{"obj_id", "event", "action"}}, ...]}}')
        out[int(path.parent.name)] = events
    return out


def sequence_summaries(ds: Dataset, estimates: dict[tuple[int, int], list[dict]]) -> dict:
    """``events`` (:func:`plausible.pipeline.evaluation.events.event_summary`) and ``presence``
    (:func:`~plausible.pipeline.evaluation.events.presence_summary`) of the frames of the scenes
    with a ``scene_events.json`` that the run has estimates rows for (an image that failed: its
    events missed, its instances unreported); ``{}`` when no scene has one."""
    truth = scene_events(ds)
    frames = {k for k in estimates if k[0] in truth}
    if not frames:
        return {}
    rows = [r for k in sorted(frames) for r in estimates[k]]
    held = {}
    for scene_id in sorted({s for s, _ in frames}):
        path = ds.scene_dir(scene_id) / "scene_gt.json"
        gt = bop_io.load_scene_gt(path) if path.exists() else {}
        held.update({(s, i): [g.obj_id for g in gt.get(i, [])] for s, i in frames if s == scene_id})
    events = event_counts.event_summary(event_counts.truth_events(truth, frames), event_counts.reported_events(rows))
    return {"events": events, "presence": event_counts.presence_summary(held, rows)}


def rows_by_image(rows: list[dict]) -> dict[tuple[int, int], list[dict]]:
    """BOP CSV rows grouped by ``(scene_id, im_id)``, in file order within an image."""
    by_image: dict = {}
    for r in rows:
        by_image.setdefault((r["scene_id"], r["im_id"]), []).append(r)
    return by_image


class _Models:
    """The dataset's models by obj_id, each loaded once, and each in its shape's frame (physics)."""

    def __init__(self, ds: Dataset):
        self.ds = ds
        self._models: dict = {}
        self._shapes: dict = {}

    def model(self, obj_id: int):
        """The model of ``obj_id`` as the dataset gives it."""
        if obj_id not in self._models:
            self._models[obj_id] = self.ds.load_model(obj_id)
        return self._models[obj_id]

    def shape(self, obj_id: int):
        """The model of ``obj_id`` in its shape's own frame: a box turned against its sides is still an exact box."""
        if obj_id not in self._shapes:
            self._shapes[obj_id] = in_shape_frame(self.model(obj_id))
        return self._shapes[obj_id]


def instance_rows(ds: Dataset, rec, meta: dict, est: list[dict], er: list[dict] | None, models: _Models) -> list[dict]:
    """One row per estimate matched to a ground-truth instance of image ``rec``: its category,
    role, confidence and errors (:func:`pose_errors.instance_errors`).

    ``meta``: the scene's ``dataset_info`` entry; ``est``: the image's BOP CSV rows; ``er``: its
    estimates rows (None when the run has none)."""
    roles = meta.get("roles", ["object"] * len(rec.gt))
    rows = []
    for ei, gi in pose_errors.match_instances(est, rec.gt):
        e, g, model = est[ei], rec.gt[gi], models.model(est[ei]["obj_id"])
        rows.append(
            {
                "scene_id": rec.key.scene_id,
                "im_id": rec.key.im_id,
                "obj_id": g.obj_id,
                "category": meta.get("category", "all"),
                "role": roles[gi],
                "confidence": _estimate_row_value(er, e, "confidence"),
                "diameter_mm": float(model.diameter * 1000.0),
                **pose_errors.instance_errors(
                    e["R"],
                    e["t_m"],
                    g.R_m2c,
                    g.t_m2c_m,
                    model,
                    rec.T_world_cam,
                    models_io.continuous_symmetries(ds.models_info.get(g.obj_id, {})),
                ),
            }
        )
    return rows


def _gap_of_image(gaps: GapScorer, rec, est: list[dict], rows: list[dict], models: _Models) -> dict:
    """The image's search gap (:meth:`GapScorer.of_image`) and its ``outcome``."""
    right = len(rows) == len(est) and all(instance_right(r, models.model(r["obj_id"]).diameter * 1000) for r in rows)
    got = gaps.of_image(rec.key, est)
    return {**got, "outcome": outcome(right, got["search_gap"])}


def image_row(key: ImageKey, meta: dict, est: list[dict], er: list[dict] | None) -> dict:
    """An image's row: category, time, and the search's evaluations, iterations and explained share."""
    image = {
        "scene_id": key.scene_id,
        "im_id": key.im_id,
        "category": meta.get("category", "all"),
        "time_s": est[0]["time"],
    }
    if er:
        first = next((r for r in er if r.get("evaluations") is not None), er[0])  # rows away have none
        image["evaluations"] = int(first["evaluations"] or 0)
        image["iterations"] = int(first["iterations"] or 0)
        image["explained_share"] = first.get("explained_share")
        image["latency_s"] = first.get("latency_s")
    return image


class _Plausibility:
    """Physical plausibility of estimated scenes: penetration, support and 1 s of simulation."""

    def __init__(self):
        from plausible.workers.physics.world import PhysicsWorld

        self.world = PhysicsWorld(PhysicsConfig.plain(max_time_s=1.0, min_time_s=1.0))

    def of_image(self, rec, est: list[dict], models: _Models) -> dict:
        """``max_penetration_mm``, ``max_displacement_mm`` (after 1 s) and ``unsupported`` (objects
        more than :data:`UNSUPPORTED_GAP_M` from anything below) of the image's estimates ``est``."""
        shapes = [models.shape(e["obj_id"]) for e in est]
        states = np.stack(
            [
                matrix_to_pose7(m.T_model_to_shape(rec.T_world_cam @ make_transform(e["R"], e["t_m"])))
                for m, e in zip(shapes, est)
            ]
        )
        self.world.set_bodies([self.world.shapes.body_spec(m) for m in shapes])
        pen = self.world.penetration_depths(states)
        gaps = self.world.support_gaps(states)
        after, _, _ = self.world.project(states)
        disp = np.linalg.norm(after[:, :3] - states[:, :3], axis=1)
        return {
            "max_penetration_mm": float(pen.max() * 1000),
            "max_displacement_mm": float(disp.max() * 1000),
            "unsupported": int(np.count_nonzero(gaps > UNSUPPORTED_GAP_M)),
        }

    def close(self) -> None:
        self.world.close()


def image_summary(group: list[dict]) -> dict:
    """Means over a group of image rows: time, explained share (and its minimum), evaluations and,
    when checked, the plausibility figures and the count of implausible images, and with the search
    gap the images right and the search and model failures (:func:`failure_counts`)."""
    out = {"images": len(group), "time_s_mean": float(np.mean([x["time_s"] for x in group]))}
    out.update(failure_counts(group))
    shares = [x["explained_share"] for x in group if x.get("explained_share") is not None]
    if shares:
        out["explained_share_mean"] = float(np.mean(shares))
        out["explained_share_min"] = float(np.min(shares))
    if group and "evaluations" in group[0]:
        out["evaluations_mean"] = float(np.mean([x["evaluations"] for x in group]))
    out.update(label_summary(group))
    if group and "max_penetration_mm" in group[0]:
        out.update(
            {
                "max_penetration_mm_mean": float(np.mean([x["max_penetration_mm"] for x in group])),
                "displacement_1s_mm_mean": float(np.mean([x["max_displacement_mm"] for x in group])),
                "unsupported_objects": int(sum(x["unsupported"] for x in group)),
                "implausible_images": int(
                    sum(
                        x["max_penetration_mm"] > 5 or x["max_displacement_mm"] > 10 or x["unsupported"] > 0
                        for x in group
                    )
                ),
            }
        )
    return out


def label_summary(group: list[dict]) -> dict:
    """Sums over image rows of the labelled-box and relation checks (:mod:`plausible.jobs.evaluate.labels`):
    ``labelled_boxes``, ``on_box``, ``box_iou_min``; ``relations_stated``, ``relations_held``; ``{}``
    without either."""
    out = {}
    boxed = [x for x in group if "labelled_boxes" in x]
    if boxed:
        mins = [x["box_iou_min"] for x in boxed if x["box_iou_min"] is not None]
        out["labelled_boxes"] = int(sum(x["labelled_boxes"] for x in boxed))
        out["on_box"] = int(sum(x["on_box"] for x in boxed))
        out["box_iou_min"] = float(min(mins)) if mins else None
    related = [x for x in group if "relations_stated" in x]
    if related:
        out["relations_stated"] = int(sum(x["relations_stated"] for x in related))
        out["relations_held"] = int(sum(x["relations_held"] for x in related))
    return out


def label_lines(images: list[dict]) -> list[str]:
    """Per image with labelled boxes or stated relations: the objects on their box and the relations held."""
    lines = []
    for x in images:
        parts = []
        if "labelled_boxes" in x:
            low = "-" if x["box_iou_min"] is None else f"{x['box_iou_min']:.2f}"
            parts.append(f"{x['on_box']}/{x['labelled_boxes']} on box (min IoU {low})")
        if "relations_stated" in x:
            broken = [f"{r['obj_id']} on {r['on']}" for r in x["relations"] if not r["held"]]
            parts.append(f"{x['relations_held']}/{x['relations_stated']} relations held" + (
                f" (not: {', '.join(broken)})" if broken else ""))  # fmt: skip
        if parts:
            lines.append(f"{x['scene_id']:06d}_{x['im_id']:06d}: " + ", ".join(parts))
    if lines:
        lines.insert(
            0,
            "labels: on box = the box around the estimate's visible silhouette overlaps the labelled box "
            "with IoU >= 0.5 (an object with no estimate: IoU 0); relations = dataset_info's, in supported_by",
        )
    return lines


def summaries(instances: list[dict], images: list[dict]) -> dict:
    """The report's ``by_category``, ``by_role`` and ``all`` summaries, then the rows themselves."""

    def errors(group: list[dict]) -> dict:
        return {**pose_errors.summarize(group), **confidence_summary(group)}

    cats = sorted({x["category"] for x in instances})
    return {
        "by_category": {
            c: {
                **errors([x for x in instances if x["category"] == c]),
                **image_summary([x for x in images if x["category"] == c]),
            }
            for c in cats
        },
        "by_role": {
            k: errors([x for x in instances if x["role"] == k]) for k in sorted({x["role"] for x in instances})
        },
        "all": {**errors(instances), **image_summary(images)},
        "instances": instances,
        "images": images,
    }


def _estimate_row_value(rows: list[dict] | None, bop_row: dict, field: str):
    """``field`` of the estimates row a BOP CSV row came from (same obj_id, nearest translation);
    None when there is none or it has no value."""
    cands = [
        r
        for r in rows or []
        if r.get("status") == "ok" and r.get("obj_id") == bop_row["obj_id"] and r.get("t_m2c_mm") is not None
    ]
    if not cands:
        return None
    t_mm = np.asarray(bop_row["t_m"]) * 1000.0
    best = min(cands, key=lambda r: float(np.linalg.norm(np.asarray(r["t_m2c_mm"]) - t_mm)))
    return best.get(field)


def confidence_summary(group: list[dict]) -> dict:
    """Mean confidence of the instances that have one, and how many are below 0.9 (ambiguous)."""
    c = [x["confidence"] for x in group if x.get("confidence") is not None]
    if not c:
        return {}
    return {"confidence_mean": float(np.mean(c)), "ambiguous": int(sum(v < AMBIGUOUS_BELOW for v in c))}


def format_table(report: dict) -> str:
    """The report as a plain-text table."""
    head = (
        f"{'group':<16} {'n':>3} {'pos cm':>7} {'var':>6} {'roll':>6} {'pitch':>6} {'yaw':>6} {'geo deg':>7} "
        f"{'ADD-S mm':>8} {'<1cm5d':>6} {'conf':>5} {'amb':>4} {'expl':>5} {'srch':>4} {'modl':>4} "
        f"{'pen mm':>6} {'disp mm':>7} {'float':>5}"
    )
    lines = [head]
    groups = (
        [(f"[{k}]", v) for k, v in report["by_category"].items()]
        + list(report["by_role"].items())
        + [("ALL", report["all"])]
    )
    for name, s in groups:
        if not s.get("n"):
            continue
        plaus = (
            f"{s['max_penetration_mm_mean']:>6.1f} {s['displacement_1s_mm_mean']:>7.1f} {s['unsupported_objects']:>5}"
            if "max_penetration_mm_mean" in s
            else ""
        )
        conf = f"{s['confidence_mean']:>5.2f} {s['ambiguous']:>4}" if "confidence_mean" in s else f"{'-':>5} {'-':>4}"
        expl = f"{s['explained_share_mean']:>5.0%}" if "explained_share_mean" in s else f"{'-':>5}"
        fails = (
            f"{s['search_failures']:>4} {s['model_failures']:>4}" if "search_failures" in s else f"{'-':>4} {'-':>4}"
        )
        lines.append(
            f"{name:<16} {s['n']:>3} {s['position_cm_mean']:>7.2f} {s['position_cm_var']:>6.1f} "
            f"{s['roll_deg_mean']:>6.1f} {s['pitch_deg_mean']:>6.1f} {s['yaw_deg_mean']:>6.1f} "
            f"{s['rotation_deg_mean']:>7.1f} {s['add_s_mm_mean']:>8.1f} {s['within_1cm_5deg']:>6.0%} "
            f"{conf} {expl} {fails} {plaus}"
        )
    low = sorted(
        (x for x in report.get("images", []) if x.get("explained_share") is not None),
        key=lambda x: x["explained_share"],
    )
    low = [x for x in low if x["explained_share"] < LOW_EXPLAINED]
    lines.append(
        "conf: mean confidence of the instances' places, amb: instances below "
        f"{AMBIGUOUS_BELOW:.0%} (another place explains the depth almost as well); expl: share of the "
        "observed points on the table within 1 cm of the estimate (per image in the JSON); srch / modl: "
        "wrong images whose ground truth scores better (search failures) / worse (model failures) with "
        "the estimator's likelihood"
    )
    failed = [x for x in report.get("images", []) if x.get("outcome") == "search"]
    if failed:
        shown = ", ".join(f"{x['scene_id']:06d}_{x['im_id']:06d} (+{x['search_gap']:.1f})" for x in failed[:12])
        more = f" and {len(failed) - 12} more" if len(failed) > 12 else ""
        lines.append(f"search failures (the truth's log-likelihood above the estimate's by): {shown}{more}")
    if low:
        shown = ", ".join(f"{x['scene_id']:06d}_{x['im_id']:06d} {x['explained_share']:.0%}" for x in low[:12])
        more = f" and {len(low) - 12} more" if len(low) > 12 else ""
        lines.append(f"images explained below {LOW_EXPLAINED:.0%}: {shown}{more}")
    lines += label_lines(report.get("images", []))
    if "events" in report:
        lines += ["", *sequence_table(report)]
    return "\n".join(lines)


def _share(x: float | None) -> str:
    return "-" if x is None else f"{x:.0%}"


def sequence_table(report: dict) -> list[str]:
    """The lines of a sequence report's event detection (per kind, per action, all) and presence."""
    ev, pr = report["events"], report["presence"]
    lines = [
        "events, detected in the frame they happen (one reported a frame late counts as missed and as invented):",
        f"{'event':<16} {'truth':>5} {'tp':>5} {'fp':>5} {'fn':>5} {'prec':>5} {'recall':>6}",
    ]
    groups = list(ev["by_event"].items()) + [(f"[{a}]", c) for a, c in ev["by_action"].items()] + [("ALL", ev["all"])]
    for name, c in groups:
        lines.append(
            f"{name:<16} {c['truth']:>5} {c['tp']:>5} {c['fp']:>5} {c['fn']:>5} "
            f"{_share(c['precision']):>5} {_share(c['recall']):>6}"
        )
    lines.append(
        "[action]: the robot's action; an invented event counts under its frame's action ([none]: nothing happened); "
        f"missed events reported one frame late: {ev['late']}"
    )
    lines.append(
        f"presence over {pr['frames']} frames: {pr['truth_instances']} instances in the ground truth; "
        f"reported present {pr['reported_present']} ({pr['present_not_in_truth']} not in the frame's ground truth), "
        f"reported away {pr['reported_away']} ({pr['away_in_truth']} in the ground truth); "
        f"{pr['unreported']} with no row (failed images)"
    )
    return lines


def build_parser(prog: str = "plausible evaluate") -> argparse.ArgumentParser:
    """The evaluation's options (``--help``)."""
    ap = cli.job_parser(prog, __doc__, show_defaults=False)
    ap.add_argument("--dataset", required=True, help="BOP-format dataset directory (FORMATS.md)")
    ap.add_argument("--out", required=True, help="the estimation job's output directory")
    ap.add_argument("--method", default="pipf", help="the method whose OUT/bop/<method>_*.csv to evaluate")
    cli.add_split(ap)
    ap.add_argument("--no-plausibility", action="store_true", help="skip the physics checks")
    ap.add_argument(
        "--no-search-gap",
        action="store_true",
        help="skip scoring the ground truth with the estimator's likelihood (the search / model failure counts)",
    )
    return ap


def run_from_args(args: argparse.Namespace, progress: bool) -> int:
    """Evaluate, write the JSON, print the table."""
    rep = evaluate(
        args.dataset,
        args.out,
        args.method,
        args.split,
        plausibility=not args.no_plausibility,
        search_gap=not args.no_search_gap,
    )
    print(format_table(rep))
    return cli.EXIT_OK


def main(argv: list[str] | None = None, prog: str = "plausible evaluate") -> int:
    """Command line (:mod:`plausible.jobs.common.cli`): exit 0, or 2 when the dataset is bad or
    the run has no BOP CSV."""
    return cli.run_main(build_parser(prog), argv, run_from_args, errors=(FileNotFoundError, DatasetError))


if __name__ == "__main__":
    sys.exit(main())
