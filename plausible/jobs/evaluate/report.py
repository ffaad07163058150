"""The comparison report: Table I for every method beside the paper's values, with plots.

    plausible report --dataset DATASET --out OUT [--methods pipf,pimcpf,pimcmc,pf,icp]

``OUT/<method>/`` holds each method's estimation output (``make compare`` lays it out so).
Writes ``OUT/report/index.md`` and PNG plots beside it: errors per method and category (median
and interquartile range over objects), convergence (mean over images of the best log-likelihood
and of the position error against particle evaluations), and for one image per category the
observed depth beside each method's rendered estimate, with the residual (rendered - observed).

The tables are :mod:`~plausible.jobs.evaluate.report_tables`', the plots
:mod:`~plausible.jobs.evaluate.report_plots`' (errors, convergence) and
:mod:`~plausible.jobs.evaluate.report_depths`' (depth); this module puts them in ``OUT/report/``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from plausible.datasets import atomic, results_io
from plausible.datasets.dataset import Dataset
from plausible.jobs.common import cli
from plausible.jobs.evaluate import poses as evaluate_poses
from plausible.jobs.evaluate.report_depths import DEPTH_PLOT_LEGEND, depth_keys, plot_depths
from plausible.jobs.evaluate.report_plots import (
    ERRORS_PLOT_LEGEND,
    convergence_curves,
    convergence_legend,
    plot_convergence,
    plot_errors,
)
from plausible.jobs.evaluate.report_tables import (
    PLAUSIBILITY_LEGEND,
    TABLE_ONE_LEGEND,
    ordered_methods,
    summary_table,
    table_one,
)
from plausible.pipeline.pose.methods import METHODS


def build_report(dataset_dir: str, out_dir: str, methods: list[str] | None = None, depth_images: int = 5) -> Path:
    """Evaluate every method found under ``OUT/<method>/`` and write ``OUT/report/``: the plots,
    ``index.md`` and ``summary.json``; returns the path of ``index.md``.

    Raises FileNotFoundError when no method has a BOP CSV there."""
    ds = Dataset(dataset_dir)
    out = Path(out_dir)
    found = methods_found(ds, out, methods)
    reports = {m: evaluate_poses.evaluate(dataset_dir, str(out / m), m) for m in found}
    rdir = out / "report"
    rdir.mkdir(parents=True, exist_ok=True)
    plot_errors(reports, rdir / "errors_by_category.png")
    curves = {m: convergence_curves(ds, out, m) for m in found}
    plot_convergence(curves, rdir / "convergence.png")
    info_path = ds.root / "dataset_info.json"
    info = json.loads(info_path.read_text()) if info_path.exists() else {}
    keys, labels = depth_keys(ds, info, depth_images)
    plot_depths(ds, out, found, keys, rdir / "depth_comparison.png", labels)
    atomic.write_text(rdir / "index.md", report_markdown(ds, reports, info, curves))
    atomic.write_json(
        rdir / "summary.json",
        {m: {k: v for k, v in r.items() if k not in ("instances", "images")} for m, r in reports.items()}
        | {"convergence": curves},
    )
    return rdir / "index.md"


def methods_found(ds: Dataset, out: Path, methods: list[str] | None) -> list[str]:
    """The methods of ``methods`` (default: every known one) with a BOP CSV in ``OUT/<method>/``,
    in :data:`METHOD_ORDER`; FileNotFoundError naming an expected file when there is none."""
    found = [m for m in (methods or list(METHODS)) if results_io.bop_csv_path(out / m, m, ds.name, "test").exists()]
    if not found:
        example = results_io.bop_csv_path(out / "<method>", "<method>", ds.name, "test")
        raise FileNotFoundError(f"{out}: no method outputs (expected e.g. {example})")
    return ordered_methods(found)


def report_markdown(ds: Dataset, reports: dict[str, dict], info: dict, curves: dict[str, dict]) -> str:
    """``index.md``: Table I, the summary over all images, and the plots with their captions."""
    md = [
        f"# Pose estimation report: {ds.name}",
        "",
        f"Methods: {', '.join(reports)}. Dataset: `{ds.root}` ({len(ds.image_keys())} images). "
        "Errors are against the ground-truth rotation closest to the estimate among each box's symmetries; "
        "roll/pitch/yaw are the angles of the world-frame rotation from the truth to the estimate.",
        "",
        "## Table I",
        "",
        table_one(reports, info),
        "",
        TABLE_ONE_LEGEND,
        "",
        "## All images",
        "",
        summary_table(reports),
        "",
        PLAUSIBILITY_LEGEND,
        "",
        "## Plots",
        "",
        ERRORS_PLOT_LEGEND,
        "",
        "![errors](errors_by_category.png)",
        "",
        convergence_legend(curves),
        "",
        "![convergence](convergence.png)",
        "",
        DEPTH_PLOT_LEGEND,
        "",
        "![depth](depth_comparison.png)",
        "",
    ]
    return "\n".join(md)


def build_parser(prog: str = "plausible report") -> argparse.ArgumentParser:
    """The report's options (``--help``)."""
    ap = cli.job_parser(prog, __doc__, show_defaults=False)
    ap.add_argument("--dataset", required=True, help="BOP-format dataset directory (FORMATS.md)")
    ap.add_argument("--out", required=True, help="folder holding one estimation output per method: OUT/<method>/")
    ap.add_argument("--methods", default=None, help="comma-separated (default: every method found)")
    return ap


def run_from_args(args: argparse.Namespace, progress: bool) -> int:
    """Build the report and say where it is."""
    path = build_report(args.dataset, args.out, args.methods.split(",") if args.methods else None)
    print(f"wrote {path}")
    return cli.EXIT_OK


def main(argv: list[str] | None = None, prog: str = "plausible report") -> int:
    """Command line (:mod:`plausible.jobs.common.cli`): exit 0, or 2 when the dataset is bad or
    OUT holds no method's output."""
    return cli.run_main(build_parser(prog), argv, run_from_args, errors=(FileNotFoundError,))


if __name__ == "__main__":
    sys.exit(main())
