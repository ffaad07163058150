"""The catalogue job: every stroke annotation of a dataset -> completed point cloud, closed mesh and
physical properties, processed in parallel on Ray, written to ``OUT/catalogue/`` (FORMATS.md).

Each annotation becomes one row of ``catalogue.parquet``: an ok row with its files
(``points/<annotation_id>.ply``, ``meshes/<annotation_id>.ply``, mm, source camera frame) and
properties, or a failed row with its code and reason (no geometric stroke, strokes off the
image, no depth under the strokes, a degenerate hull, a malformed annotation, an unreadable
image, ...) while the rest go on. Files are written atomically and ``catalogue.parquet`` is
rewritten as results come in, so an interrupted run leaves a consistent catalogue; a rerun
with the same configuration and seed skips the images whose annotations are all done. One
Rerun recording per annotated image goes to ``OUT/catalogue/recordings/``, and ``run.json``
records what ran.

Run ``plausible catalogue --dataset DIR --out DIR`` (``--help`` for options).
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
import time
from pathlib import Path

import numpy as np

from plausible.datasets import atomic, catalogue_io, strokes_io
from plausible.datasets.bop_io import DatasetError
from plausible.datasets.stroke_dataset import StrokeDataset
from plausible.jobs.catalogue.worker import failure_row
from plausible.jobs.common import cli
from plausible.jobs.common.cli import EXIT_ALL_FAILED, EXIT_OK, EXIT_SOME_FAILED, EXIT_USAGE, exit_code  # noqa: F401 (job.EXIT_*)
from plausible.jobs.common.config_file import apply_config_file
from plausible.jobs.common.session import package_versions, start_ray
from plausible.pipeline.catalogue.config import CatalogueConfig, ClosureConfig, SupportConfig
from plausible.pipeline.config_overrides import ConfigError
from plausible.schemas import catalogue as S

SAVE_EVERY_S = 10.0  # catalogue.parquet is rewritten at most this often while results come in

log = logging.getLogger(__name__)


def paper_config() -> CatalogueConfig:
    """The paper's Algorithm 1 only: the strokes' plain hull, stroke-fitted planes, no footprint, no closure."""
    c = CatalogueConfig()
    return dataclasses.replace(
        c,
        selection=dataclasses.replace(c.selection, hull_view_extension=0.0, hull_back_extension_m=0.0),
        reflection=dataclasses.replace(c.reflection, refine=False),
        support=SupportConfig(enabled=False),
        closure=ClosureConfig(enabled=False),
    )


def collect_items(dataset: StrokeDataset) -> tuple[list[dict], list[dict]]:
    """The annotations of a dataset as work items, and failure items for what cannot be read.

    Returns
    -------
    items : list of dict
        One per annotation (``problem`` set when its stroke file entry is malformed, and
        ``problem_code`` the failure code it gets: ``bad_annotation`` or ``strokes_too_short``).
    unreadable : list of dict
        One per stroke file that cannot be read at all (its id is ``<scene>_<im>``).
    """
    items, unreadable, seen = [], [], {}
    for path in dataset.stroke_files():
        scene_id, im_id = int(path.parent.name), int(path.stem)
        try:
            sf = strokes_io.load_strokes(path)
        except DatasetError as e:
            unreadable.append(
                {
                    "annotation_id": f"{scene_id:06d}_{im_id:06d}",
                    "scene_id": scene_id,
                    "im_id": im_id,
                    "obj_id": None,
                    "strokes": [],
                    "problem": str(e),
                }
            )
            continue
        entries = [(a.annotation_id, a.obj_id, a, None, None) for a in sf.annotations]
        entries += [(p.annotation_id, p.obj_id, None, p.message, p.code) for p in sf.problems]
        for index, (aid, obj_id, ann, problem, code) in enumerate(entries):
            item = {
                "annotation_id": aid,
                "scene_id": sf.scene_id,
                "im_id": sf.im_id,
                "obj_id": obj_id,
                "index": index,
                "problem": problem,
                "problem_code": code,
                "strokes": [(s.kind, s.points_uv.tolist()) for s in ann.strokes] if ann else [],
            }
            if aid in seen:
                item["annotation_id"] = f"{aid}__dup_{scene_id:06d}_{im_id:06d}_{index:02d}"
                item["problem"] = f"{path}: annotation_id {aid!r} repeats one of {seen[aid]}"
                item["problem_code"] = "bad_annotation"
            else:
                seen[aid] = str(path)
            items.append(item)
    return items, unreadable


def _is_done(row: dict | None, out_cat: Path, digest: str, seed: int) -> bool:
    if row is None or row[S.CONFIG_DIGEST] != digest or row[S.SEED] != seed:
        return False
    if row[S.STATUS] == S.STATUS_OK:
        return (out_cat / row[S.POINTS_PATH]).is_file() and (out_cat / row[S.MESH_PATH]).is_file()
    return True


def run(
    dataset_dir: str,
    out_dir: str,
    config: CatalogueConfig = CatalogueConfig(),
    split: str = "test",
    workers: int = 2,
    seed: int = 0,
    recordings: bool = True,
    limit: int | None = None,
    progress: bool = True,
) -> dict:
    """Run the job; returns the summary that is also written to ``OUT/catalogue/run.json``."""
    import ray

    from plausible.jobs.catalogue.worker import CatalogueWorker

    t_run = time.perf_counter()
    dataset = StrokeDataset(dataset_dir, split)
    out_cat = catalogue_io.catalogue_dir(out_dir)
    cat_path = catalogue_io.catalogue_path(out_dir)
    digest = config.digest()
    items, unreadable = collect_items(dataset)
    if limit is not None:
        items = items[:limit]
    previous = {}
    if cat_path.exists():
        try:
            previous = {r[S.ANNOTATION_ID]: r for r in catalogue_io.load_catalogue(cat_path)}
        except DatasetError as e:
            log.warning("warning: %s; recomputing everything", e)
    rows = {u["annotation_id"]: failure_row(u, "bad_annotation", u["problem"], digest, seed) for u in unreadable}
    by_image: dict[tuple, list[dict]] = {}
    for it in items:
        by_image.setdefault((it["scene_id"], it["im_id"]), []).append(it)
    todo = []
    for key, its in sorted(by_image.items()):
        done = all(_is_done(previous.get(it["annotation_id"]), out_cat, digest, seed) for it in its)
        rec_ok = not recordings or catalogue_io.recording_path(out_dir, *key).is_file()
        if done and rec_ok:
            rows.update({it["annotation_id"]: previous[it["annotation_id"]] for it in its})
        else:
            todo.append((key, its))
    n_todo = sum(len(its) for _, its in todo)
    skipped = len(items) - n_todo
    catalogue_io.save_catalogue(cat_path, list(rows.values()))

    actors, failed_codes = [], {}
    n_workers = max(1, int(workers))
    bar = None
    if todo:
        start_ray(None, n_workers)
        Remote = ray.remote(num_cpus=1)(CatalogueWorker)
        actors = [
            Remote.options(runtime_env={"env_vars": {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}}).remote(
                str(dataset.root), split, str(out_dir), config.to_dict(), seed, recordings
            )
            for _ in range(n_workers)
        ]
        load = [0] * n_workers
        pending: dict = {}  # ObjectRef -> ("row", item) | ("rec", key)
        # Whole images to the least loaded actor (it caches the image); submit everything, then gather.
        for key, its in sorted(todo, key=lambda t: -len(t[1])):
            a = int(np.argmin(load))
            load[a] += len(its)
            refs = [actors[a].process.remote(it) for it in its]
            pending.update({r: ("row", it) for r, it in zip(refs, its)})
            if recordings:
                pending[actors[a].record.remote(key[0], key[1], *refs)] = ("rec", key)
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=n_todo, desc=f"catalogue {dataset.name}", unit="ann", file=sys.stderr)
        last_save = time.perf_counter()
        waiting = list(pending)
        while waiting:
            ready, waiting = ray.wait(waiting, num_returns=len(waiting), timeout=1.0)
            if not ready:
                continue
            for ref in ready:
                what, obj = pending.pop(ref)
                try:
                    value = ray.get(ref)
                except Exception as e:  # the actor died: record the annotation, go on
                    if what == "rec":
                        log.warning("warning: recording of %s failed: %s", obj, e)
                        continue
                    value = failure_row(obj, "error", f"worker failed: {type(e).__name__}: {e}", digest, seed)
                if what == "row":
                    rows[value[S.ANNOTATION_ID]] = value
                    if value[S.STATUS] == S.STATUS_FAILED:
                        failed_codes[value[S.FAILURE]] = failed_codes.get(value[S.FAILURE], 0) + 1
                    if bar:
                        bar.update(1)
                        bar.set_postfix(failed=sum(failed_codes.values()))
            if time.perf_counter() - last_save > SAVE_EVERY_S:
                catalogue_io.save_catalogue(cat_path, list(rows.values()))
                last_save = time.perf_counter()
        if bar:
            bar.close()
        for a in actors:
            ray.kill(a)
    catalogue_io.save_catalogue(cat_path, list(rows.values()))
    all_rows = list(rows.values())
    ok = [r for r in all_rows if r[S.STATUS] == S.STATUS_OK]
    by_code: dict[str, int] = {}
    for r in all_rows:
        if r[S.STATUS] == S.STATUS_FAILED:
            by_code[r[S.FAILURE]] = by_code.get(r[S.FAILURE], 0) + 1
    wall = time.perf_counter() - t_run
    times = [r[S.WALL_TIME_S] for r in all_rows if r[S.WALL_TIME_S] > 0]
    summary = {
        "dataset": str(Path(dataset_dir).resolve()),
        "dataset_name": dataset.name,
        "split": split,
        "seed": seed,
        "workers": n_workers,
        "config": config.to_dict(),
        "config_digest": digest,
        "versions": package_versions(),
        "counts": {
            "annotations": len(all_rows),
            "ok": len(ok),
            "failed": len(all_rows) - len(ok),
            "failed_by_code": by_code,
            "processed": n_todo,
            "skipped": skipped,
        },
        "timings": {
            "wall_s": wall,
            "wall_s_per_processed_annotation": wall / n_todo if n_todo else None,
            "annotation_wall_s_mean": float(np.mean(times)) if times else None,
        },
        "outputs": {
            "catalogue": "catalogue.parquet",
            "points": "points/",
            "meshes": "meshes/",
            "recordings": "recordings/" if recordings else None,
        },
    }
    atomic.write_json(out_cat / "run.json", summary)
    return summary


def build_parser(prog: str = "plausible catalogue") -> argparse.ArgumentParser:
    """The job's options (``--help``)."""
    ap = cli.job_parser(prog, __doc__)
    ap.add_argument("--dataset", required=True, help="BOP-format dataset directory with strokes/ (FORMATS.md)")
    ap.add_argument("--out", required=True, help="output directory (the catalogue goes to OUT/catalogue/)")
    cli.add_split(ap)
    ap.add_argument("--workers", type=int, default=2, help="Ray actors")
    cli.add_seed(ap, "the run's seed (per-annotation streams derive from it)")
    cli.add_config(
        ap, 'JSON file of CatalogueConfig overrides, nested as in run.json\'s "config" (unknown fields are errors)'
    )
    ap.add_argument(
        "--paper",
        action="store_true",
        help="the paper's Algorithm 1 only (plain stroke hull, planes as the strokes fit them, no "
        "support footprint, no closure)",
    )
    ap.add_argument(
        "--views",
        type=int,
        default=None,
        help="fuse the depth of up to this many images of each scene with known poses (the annotated one first; "
        "default: the configuration's fusion.views, 1 = the annotated image alone)",
    )
    ap.add_argument("--no-recordings", action="store_true", help="no Rerun recordings")
    ap.add_argument("--limit", type=int, default=None, help="only the first N annotations")
    cli.add_no_progress(ap)
    return ap


def config_from_args(args: argparse.Namespace) -> CatalogueConfig:
    """The run's configuration: the defaults (or the paper's with ``--paper``), then ``--config``,
    then ``--views``; ConfigError when one is wrong."""
    config = apply_config_file(paper_config() if args.paper else CatalogueConfig(), args.config)
    if args.views is None:
        return config
    if args.views < 1:
        raise ConfigError(f"--views must be at least 1, not {args.views}")
    return dataclasses.replace(config, fusion=dataclasses.replace(config.fusion, views=args.views))


def run_from_args(args: argparse.Namespace, progress: bool) -> int:
    """The job for parsed ``args``: configuration, run, the closing line; the exit status."""
    summary = run(
        args.dataset,
        args.out,
        config_from_args(args),
        split=args.split,
        workers=args.workers,
        seed=args.seed,
        recordings=not args.no_recordings,
        limit=args.limit,
        progress=progress,
    )
    c = summary["counts"]
    log.info(
        f"catalogue: {c['annotations']} annotations, {c['ok']} ok, {c['failed']} failed {c['failed_by_code']}, "
        f"{c['processed']} processed, {c['skipped']} skipped, {summary['timings']['wall_s']:.1f} s "
        f"-> {catalogue_io.catalogue_dir(args.out)}"
    )
    # ok and failed count every annotation, the skipped ones (done by an earlier run) included
    return exit_code({"ok": c["ok"], "failed": c["failed"]})


def main(argv: list[str] | None = None, prog: str = "plausible catalogue") -> int:
    """Command line of the job (:mod:`plausible.jobs.common.cli`): exit 0, 2 (bad arguments,
    dataset or configuration), 3 (some annotations failed), 4 (all failed), 130 (Ctrl-C)."""
    return cli.run_main(build_parser(prog), argv, run_from_args)


if __name__ == "__main__":
    sys.exit(main())
