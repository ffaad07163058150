"""Measurement on the real frames: issue 30's "Done when", one line per frame, PASS/FAIL each.

    python -m bench.bench_real [--real ../shared/real] [--out out/bench-real] [--workers 2]
        [--method pipf] [--reuse] [plausible estimate options, e.g. --config my.json]

For every ``*_bop`` folder of ``--real`` (a BOP dataset of one or a few real RGB-D frames,
``../shared/real/README.md``): ``plausible estimate`` (defaults, ``--workers``, ``--recordings
none``, the options this bench does not know passed on) into ``OUT/<frame>/``, then ``plausible
evaluate`` (:func:`plausible.jobs.evaluate.poses.evaluate`), then one line of figures:

- **box**: labelled objects whose estimate's visible-silhouette box overlaps their hand-drawn box
  (``boxes2d_eval_only.json``) with IoU >= 0.5, of all labelled, and the lowest IoU (a labelled
  object with no estimate: 0);
- **gt** (where ``scene_gt.json`` exists): the ground-truth objects within 2 cm and with ADD-S
  under a tenth of the model's diameter, of all (an object with no estimate fails), and the
  largest position error;
- **rel**: the relations ``dataset_info.json`` states (``relations``) that hold in ``supported_by``;
- **plaus**: the largest penetration and displacement in 1 s of simulation (mm), simulated with
  the frame's own models (V-HACD convex parts, centre of mass of the mesh's volume), each <= 5;
- **expl**: the share of the observed points above the table the estimate explains, against the
  ground truth's minus 10 points where there is ground truth (both measured alike by the
  evaluation), else 45 %;
- **time**: the image's latency on the workers (s, <= 30), its work seconds (``time_s``) beside it.

Then PASS / FAIL per criterion per frame (``-``: not measurable on that frame) and the totals;
also written to ``OUT/bench_real.txt``. ``--reuse`` skips the estimation of a frame whose
``OUT/<frame>/estimates/`` already holds estimates and only evaluates again.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from bench.bench_clutter import run_estimate
from plausible.datasets import bop_io
from plausible.jobs.evaluate import poses as evaluate_poses

GOALS = {"position_cm": 2.0, "add_s_diameter": 0.1, "penetration_mm": 5.0, "displacement_mm": 5.0}
GOALS.update({"explained_below_truth": 0.10, "explained_share": 0.45, "seconds": 30.0})
CRITERIA = ("box", "gt", "rel", "plaus", "expl", "time")


def frames(real: Path) -> list[Path]:
    """The frame datasets of ``real``: its ``*_bop`` folders with a ``dataset_info.json``, by name."""
    return sorted(p for p in Path(real).glob("*_bop") if (p / "dataset_info.json").is_file())


def has_estimates(out: Path) -> bool:
    """Whether ``out/estimates/`` holds a Parquet file (a run to reuse)."""
    return any((Path(out) / "estimates").glob("*.parquet"))


def estimate(dataset: Path, out: Path, method: str, workers: int, extra: list[str]) -> int:
    """``plausible estimate`` on ``dataset`` into ``out`` with ``workers`` and the ``extra`` options
    (:func:`bench.bench_clutter.run_estimate`); its exit status."""
    return run_estimate(dataset, out, method, ["--workers", str(workers), *extra])


def truth_count(dataset: Path, images: list[dict]) -> int | None:
    """Ground-truth instances in the evaluated ``images`` (report rows), None when the dataset has no
    ``scene_gt.json``."""
    paths = {(s, dataset / "test" / f"{s:06d}" / "scene_gt.json") for s in {x["scene_id"] for x in images}}
    if not any(p.is_file() for _, p in paths):
        return None
    gt = {s: bop_io.load_scene_gt(p) for s, p in paths if p.is_file()}
    return sum(len(gt.get(x["scene_id"], {}).get(x["im_id"], [])) for x in images)


def _max(xs) -> float | None:
    xs = [x for x in xs if x is not None]
    return float(max(xs)) if xs else None


def explained_figures(images: list[dict]) -> dict:
    """The worst image's explained share against its target: the ground truth's minus 10 points
    where the evaluation scored the truth (both its shares then), else the run's share vs 45 %."""
    worst = None
    for x in images:
        if x.get("explained_share_truth") is not None:
            got, target = x["explained_share_estimate"], x["explained_share_truth"] - GOALS["explained_below_truth"]
        else:
            got, target = x.get("explained_share"), GOALS["explained_share"]
        if got is not None and (worst is None or got - target < worst[0] - worst[1]):
            worst = (float(got), float(target))
    return (
        {"explained": None, "explained_target": None}
        if worst is None
        else dict(zip(("explained", "explained_target"), worst))
    )


def frame_figures(dataset: Path, report: dict) -> dict:
    """A frame's figures (module doc) from its evaluation ``report``."""
    images, inst, s = report.get("images", []), report.get("instances", []), report.get("all", {})
    gt_n = truth_count(dataset, images)
    good = [
        x["position_error_cm"] <= GOALS["position_cm"] and x["add_s_mm"] < GOALS["add_s_diameter"] * x["diameter_mm"]
        for x in inst
    ]
    return {
        "images": len(images),
        "labelled": s.get("labelled_boxes"),
        "on_box": s.get("on_box"),
        "box_iou_min": s.get("box_iou_min"),
        "gt": gt_n,
        "gt_right": int(sum(good)) if gt_n is not None else None,
        "position_cm_max": _max([x["position_error_cm"] for x in inst]),
        "relations": s.get("relations_stated", 0),
        "relations_held": s.get("relations_held", 0),
        "penetration_mm": _max([x.get("max_penetration_mm") for x in images]),
        "displacement_mm": _max([x.get("max_displacement_mm") for x in images]),
        **explained_figures(images),
        "seconds": _max([x.get("latency_s") if x.get("latency_s") is not None else x["time_s"] for x in images]),
        "work_s": _max([x["time_s"] for x in images]),
    }


def verdicts(f: dict) -> dict[str, bool | None]:
    """PASS (True) / FAIL (False) / not measurable (None) per criterion of a frame's figures ``f``;
    a frame with no evaluated image fails every criterion."""
    if not f.get("images"):
        return dict.fromkeys(CRITERIA, False)

    def within(x, goal):
        return x is not None and x <= goal

    return {
        "box": None if not f["labelled"] else f["on_box"] == f["labelled"],
        "gt": None if f["gt"] is None else f["gt_right"] == f["gt"],
        "rel": f["relations_held"] == f["relations"],
        "plaus": within(f["penetration_mm"], GOALS["penetration_mm"])
        and within(f["displacement_mm"], GOALS["displacement_mm"]),
        "expl": f["explained"] is not None and f["explained"] >= f["explained_target"],
        "time": within(f["seconds"], GOALS["seconds"]),
    }


def _n(x, fmt: str) -> str:
    return "-" if x is None else format(x, fmt)


def figure_line(name: str, f: dict) -> str:
    """One frame's figures as a line."""
    if not f.get("images"):
        return f"{name:<18} no evaluated image ({f.get('error', 'no estimate')})"
    box = f"{f['on_box']}/{f['labelled']} min {f['box_iou_min']:.2f}" if f["labelled"] else "-"
    gt = f"{f['gt_right']}/{f['gt']} max {_n(f['position_cm_max'], '.1f')} cm" if f["gt"] is not None else "-"
    return (
        f"{name:<18} box {box:<14} gt {gt:<16} rel {f['relations_held']}/{f['relations']}  "
        f"pen {_n(f['penetration_mm'], '.1f')} disp {_n(f['displacement_mm'], '.1f')} mm  "
        f"expl {_n(f['explained'], '.0%')} vs {_n(f['explained_target'], '.0%')}  "
        f"{_n(f['seconds'], '.0f')} s (work {_n(f['work_s'], '.0f')} s)"
    )


def verdict_table(results: dict[str, dict]) -> list[str]:
    """PASS / FAIL per criterion per frame, the criteria's and the frames' totals."""
    mark = {True: "PASS", False: "FAIL", None: "-"}
    lines = [f"{'frame':<18} " + " ".join(f"{c:>5}" for c in CRITERIA) + "   frame"]
    per = {name: verdicts(f) for name, f in results.items()}
    for name, v in per.items():
        whole = all(x is not False for x in v.values())
        lines.append(f"{name:<18} " + " ".join(f"{mark[v[c]]:>5}" for c in CRITERIA) + f"   {mark[whole]}")
    totals = []
    for c in CRITERIA:
        got = [v[c] for v in per.values() if v[c] is not None]
        totals.append(f"{sum(got)}/{len(got)}")
    frames_ok = sum(all(x is not False for x in v.values()) for v in per.values())
    lines.append(f"{'passed':<18} " + " ".join(f"{t:>5}" for t in totals) + f"   {frames_ok}/{len(per)}")
    return lines


def measure(dataset: Path, out: Path, args, extra: list[str]) -> dict:
    """Estimate (unless ``--reuse`` finds estimates), evaluate and return the frame's figures."""
    if not (args.reuse and has_estimates(out)):
        rc = estimate(dataset, out, args.method, args.workers, extra)
        if rc not in (0, 3):
            return {"images": 0, "error": f"plausible estimate exited with {rc}"}
    try:
        report = evaluate_poses.evaluate(str(dataset), str(out), args.method, "test")
    except (FileNotFoundError, bop_io.DatasetError) as e:
        return {"images": 0, "error": str(e)}
    return frame_figures(dataset, report)


def build_parser() -> argparse.ArgumentParser:
    """The bench's options; unknown ones go to ``plausible estimate``."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--real", default="../shared/real", help="the folder of *_bop frame datasets")
    ap.add_argument("--out", default="out/bench-real", help="runs go to OUT/<frame>/, the table to OUT/bench_real.txt")
    ap.add_argument("--workers", type=int, default=2, help="Ray workers of plausible estimate")
    ap.add_argument("--method", default="pipf")
    ap.add_argument("--reuse", action="store_true", help="do not estimate a frame whose OUT/<frame> has estimates")
    return ap


def main(argv: list[str] | None = None) -> int:
    args, extra = build_parser().parse_known_args(argv)
    found = frames(Path(args.real))
    if not found:
        raise SystemExit(f"{args.real}: no *_bop folder with a dataset_info.json")
    out, results, t0 = Path(args.out), {}, time.perf_counter()
    for dataset in found:
        results[dataset.name] = measure(dataset, out / dataset.name, args, extra)
    lines = [f"real frames of {args.real}, {args.method}, {args.workers} workers, options {extra or 'none'}:"]
    lines += [figure_line(name, f) for name, f in results.items()]
    lines += ["", *verdict_table(results), f"({time.perf_counter() - t0:.0f} s)"]
    text = "\n".join(lines)
    print(text)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_real.txt").write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
