"""Catalogue benchmark: generate stroke-annotated scenes, build the catalogue on Ray, evaluate it.

Prints the evaluation tables (per kind of object, per shape family, per camera-to-object distance
band: similarity, F-score at 5 mm, Chamfer, ...) and the job's wall time per annotation. The
data come from the stroke generator's ``--profile`` (``realistic`` by default: the camera 0.7-1.5 m
away, every shape family at 5-40 cm) with the data seed ``--seed``: a held-out one (1000-1999,
:mod:`bench.seeds`, the default 1000) to measure, a tuning one (0-999) to tune; the output says which.
``--views 1,2,4`` generates scenes of 4 views with known poses (strokes on the first) and
builds the catalogue once per number of fused views, then prints the runs side by side; with
``--paper`` also the paper's Algorithm 1 alone (plain stroke hull, no support footprint, no
closure) on the same data. ``python -m bench.bench_catalogue --annotations 50 --seed 1000 [--views 1,2,4]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

from bench import seeds
from plausible.jobs.catalogue import job as build_catalogue
from plausible.jobs.evaluate import catalogue as eval_catalogue
from plausible.jobs.generate.strokes import PROFILES, generate


def side_by_side(evals: dict[str, dict]) -> str:
    """Markdown: similarity and F@5mm of each run (columns) per shape family and distance band (rows)."""
    names = list(evals)
    head = "| group | n | " + " | ".join(f"{n} sim. | {n} F@5mm" for n in names) + " |"
    lines = [head, "|---|---|" + "---|---|" * len(names)]
    first = evals[names[0]]
    groups = [(f, "per_family") for f in first["per_family"]] + [(b, "per_band") for b in first["per_band"]]
    for g, key in groups + [("**all**", None)]:
        cells = []
        for n in names:
            a = evals[n]["all"] if key is None else evals[n][key].get(g)
            sim = "-" if not a or a["similarity_mean"] is None else f"{a['similarity_mean']:.1f}"
            f = "-" if not a or a["fscore_mean"] is None else f"{a['fscore_mean']:.3f}"
            cells.append(f"{sim} | {f}")
        a0 = first["all"] if key is None else first[key][g]
        lines.append(f"| {g} | {a0['annotations']} | " + " | ".join(cells) + " |")
    lines.append("")
    for n in names[1:]:
        worse = worse_than(first, evals[n])
        lines.append(
            f"{n} vs {names[0]}: {len(worse)} annotations more than {WORSE_POINTS:g} points worse"
            + (": " + ", ".join(f"{a} ({d:+.1f})" for a, d in worse) if worse else "")
        )
    return "\n".join(lines) + "\n"


WORSE_POINTS = 2.0  # a run is worse on an annotation when its similarity is this many points lower


def _similarities(ev: dict) -> dict:
    """annotation_id -> similarity, failed annotations 0."""
    out = {r["annotation_id"]: r["similarity"] for r in ev["annotations"]}
    out.update({f["annotation_id"]: 0.0 for f in ev["failed"]})
    return out


def worse_than(base: dict, other: dict) -> list[tuple[str, float]]:
    """(annotation_id, similarity difference) of the annotations ``other`` does more than ``WORSE_POINTS`` worse
    on than ``base`` (two evaluations of the same annotations), worst first."""
    a, b = _similarities(base), _similarities(other)
    diffs = [(k, b[k] - a[k]) for k in a if k in b and b[k] < a[k] - WORSE_POINTS]
    return sorted(diffs, key=lambda kd: kd[1])


def main(argv: list[str] | None = None) -> int:
    """Command line of the benchmark."""
    ap = argparse.ArgumentParser(prog="python -m bench.bench_catalogue", description=__doc__.split("\n\n")[0])
    ap.add_argument("--annotations", type=int, default=50)
    ap.add_argument(
        "--seed", type=int, default=seeds.DEFAULT, help="data and job seed (held out: 1000-1999; tuning: 0-999)"
    )
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--profile", choices=sorted(PROFILES), default="realistic", help="the stroke generator's profile")
    ap.add_argument(
        "--views",
        default="1",
        help="comma-separated numbers of fused views, one catalogue run each (above 1: scenes of that many views)",
    )
    ap.add_argument("--dataset", default=None, help="use (or create) this dataset (default data/strokes_bench_...)")
    ap.add_argument("--out", default=None, help="output directory (default out/bench_catalogue_...)")
    ap.add_argument("--paper", action="store_true", help="also run the paper's Algorithm 1 alone")
    args = ap.parse_args(argv)
    seeds.warn_unless_held_out(args.seed, "data seed")
    note = seeds.seed_note(args.seed, "data seed")
    print(f"# catalogue: {note}, profile {args.profile}, {args.annotations} annotations")
    views = sorted({int(v) for v in args.views.split(",") if v.strip()})
    if not views or views[0] < 1:
        ap.error("--views needs numbers >= 1, e.g. 1,2,4")
    gen = dataclasses.replace(PROFILES[args.profile], annotations=args.annotations, seed=args.seed)
    if views[-1] > 1:
        gen = dataclasses.replace(gen, views_per_scene=(views[-1], views[-1]))
    tag = f"{gen.profile}_s{args.seed}_{args.annotations}" + (f"_v{views[-1]}" if views[-1] > 1 else "")
    ds = Path(args.dataset or f"data/strokes_bench_{tag}")
    out = Path(args.out or f"out/bench_catalogue_{tag}")
    if not (ds / "dataset_info.json").exists():
        t = time.perf_counter()
        generate(ds, gen, progress=False)
        print(f"generated {ds} in {time.perf_counter() - t:.1f} s", file=sys.stderr)
    base = build_catalogue.CatalogueConfig()
    runs = [
        (
            f"{v} view{'s' if v > 1 else ''}",
            out / f"views_{v}",
            dataclasses.replace(base, fusion=dataclasses.replace(base.fusion, views=v)),
        )
        for v in views
    ]
    if args.paper:
        runs.append(("paper", out / "paper", build_catalogue.paper_config()))
    evals = {}
    for name, o, cfg in runs:
        s = build_catalogue.run(str(ds), str(o), cfg, workers=args.workers, seed=args.seed, progress=False)
        evals[name] = ev = eval_catalogue.run(str(ds), str(o))
        per = s["timings"]["wall_s_per_processed_annotation"]
        timing = f"{per:.2f} s per annotation" if per is not None else "all already done: no timing"
        print(
            f"\n## {name}: {s['counts']['processed']} annotations processed in {s['timings']['wall_s']:.1f} s "
            f"with {args.workers} workers ({timing})\n"
        )
        print(eval_catalogue.markdown(ev))
    if len(evals) > 1:
        print(f"\n## side by side ({ds.name})\n")
        print(side_by_side(evals))
    return 0


if __name__ == "__main__":
    sys.exit(main())
