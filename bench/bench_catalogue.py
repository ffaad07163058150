"""Catalogue benchmark: generate stroke-annotated scenes, build the catalogue on Ray, evaluate it.

Prints the evaluation table per kind of object (similarity, F-score at 5 mm, Chamfer, ...) and
the job's wall time per annotation; with ``--paper`` also the paper's Algorithm 1 alone
(plain stroke hull, no support footprint, no closure) on the same data.
``python -m bench.bench_catalogue --annotations 50 [--workers 2]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from plausible.jobs import build_catalogue, eval_catalogue
from plausible.jobs.synth_strokes import StrokeGeneratorConfig, generate


def main(argv: list[str] | None = None) -> int:
    """Command line of the benchmark."""
    ap = argparse.ArgumentParser(prog="python -m bench.bench_catalogue", description=__doc__.split("\n\n")[0])
    ap.add_argument("--annotations", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--dataset", default=None, help="use (or create) this dataset (default data/strokes_bench_<n>)")
    ap.add_argument("--out", default=None, help="output directory (default out/bench_catalogue_<n>)")
    ap.add_argument("--paper", action="store_true", help="also run the paper's Algorithm 1 alone")
    args = ap.parse_args(argv)
    ds = Path(args.dataset or f"data/strokes_bench_{args.annotations}")
    out = Path(args.out or f"out/bench_catalogue_{args.annotations}")
    if not (ds / "dataset_info.json").exists():
        t = time.perf_counter()
        generate(ds, StrokeGeneratorConfig(annotations=args.annotations, seed=args.seed), progress=False)
        print(f"generated {ds} in {time.perf_counter() - t:.1f} s", file=sys.stderr)
    runs = [("full", out, build_catalogue.CatalogueConfig())]
    if args.paper:
        runs.append(("paper", out.with_name(out.name + "_paper"), build_catalogue.paper_config()))
    for name, o, cfg in runs:
        s = build_catalogue.run(str(ds), str(o), cfg, workers=args.workers, seed=args.seed, progress=True)
        ev = eval_catalogue.run(str(ds), str(o))
        print(
            f"\n## {name}: {s['counts']['processed']} annotations processed in {s['timings']['wall_s']:.1f} s "
            f"with {args.workers} workers\n"
        )
        print(eval_catalogue.markdown(ev))
    return 0


if __name__ == "__main__":
    sys.exit(main())
