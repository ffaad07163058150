"""The catalogue job: every stroke annotation of a dataset -> completed point cloud, closed mesh and
physical properties, processed in parallel on Ray, written to ``OUT/catalogue/`` (FORMATS.md).

Each annotation becomes one row of ``catalogue.parquet``: an ok row with its files
(``points/<annotation_id>.ply``, ``meshes/<annotation_id>.ply``, mm, source camera frame) and
properties, or a failed row with its code and reason (no geometric stroke, strokes off the
image, no depth under the strokes, a degenerate hull, a malformed annotation, an unreadable
image, ...) while the rest go on. The annotations run on a pool of restarting actors
(:mod:`plausible.jobs.common.scheduler`): a call lost with its actor or node goes to another.
Each annotation is committed as it comes back: its PLYs are written atomically, then its row
goes to the journal beside ``catalogue.parquet``, which is rewritten every few seconds and at
the end (:class:`plausible.datasets.catalogue_io.CatalogueWriter`); so a killed run leaves whole
annotations, and a rerun with the same configuration and seed skips them (with recordings, an
image is redone whole unless all of its annotations and its recording are there). One Rerun
recording per annotated image goes to ``OUT/catalogue/recordings/``, and ``run.json`` records
what ran.

Run ``plausible catalogue --dataset DIR --out DIR`` (``--help`` for options).
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from plausible.datasets import atomic, catalogue_io, strokes_io
from plausible.datasets.bop_io import DatasetError
from plausible.datasets.stroke_dataset import StrokeDataset
from plausible.jobs.catalogue.worker import failure_row
from plausible.jobs.common import cli
from plausible.jobs.common.cli import EXIT_ALL_FAILED, EXIT_OK, EXIT_SOME_FAILED, EXIT_USAGE, exit_code  # noqa: F401 (job.EXIT_*)
from plausible.jobs.common.config_file import apply_config_file
from plausible.jobs.common.session import package_versions, start_ray
from plausible.pipeline.catalogue.config import CatalogueConfig, ClosureConfig, OutlineConfig, SupportConfig
from plausible.pipeline.config_overrides import ConfigError
from plausible.schemas import catalogue as S

if TYPE_CHECKING:  # the scheduler imports Ray: only when there is work
    from plausible.jobs.common.scheduler import ActorPool, Task, TaskScheduler

SAVE_EVERY_S = 10.0  # catalogue.parquet is rewritten at most this often while results come in
IN_FLIGHT_PER_ACTOR = 4  # calls out per actor (back-pressure; an image's annotations go out together)
ACTOR_RESTARTS = -1  # a dead worker is restarted (wherever the cluster has room), without limit
WORKER_FAILED = "worker failed"  # the reason of a row whose worker died too often (a rerun tries it again)

log = logging.getLogger(__name__)


def paper_config() -> CatalogueConfig:
    """The paper's Algorithm 1 only: the strokes' plain hull, stroke-fitted planes, no footprint, no closure, no
    silhouette, and none of the shape priors (box, prism, body of revolution)."""
    c = CatalogueConfig()
    return dataclasses.replace(
        c,
        selection=dataclasses.replace(c.selection, hull_view_extension=0.0, hull_back_extension_m=0.0),
        reflection=dataclasses.replace(c.reflection, refine=False),
        support=SupportConfig(enabled=False),
        closure=ClosureConfig(enabled=False),
        outline=OutlineConfig(enabled=False),
        box=dataclasses.replace(c.box, enabled=False),
        revolution=dataclasses.replace(c.revolution, enabled=False),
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
    """Whether a committed row stands: same configuration and seed, its files there, and not failed
    by a lost worker (that annotation is tried again)."""
    if row is None or row[S.CONFIG_DIGEST] != digest or row[S.SEED] != seed:
        return False
    if row[S.STATUS] == S.STATUS_OK:
        return (out_cat / row[S.POINTS_PATH]).is_file() and (out_cat / row[S.MESH_PATH]).is_file()
    return not (row[S.FAILURE] == "error" and (row[S.REASON] or "").startswith(WORKER_FAILED))


def committed_rows(out_dir: str | os.PathLike) -> dict[str, dict]:
    """``annotation_id -> row`` of what earlier runs committed: ``catalogue.parquet``, then the
    journal a killed run left ({} with a warning when ``catalogue.parquet`` is unreadable)."""
    rows = {}
    cat_path = catalogue_io.catalogue_path(out_dir)
    if cat_path.exists():
        try:
            rows = {r[S.ANNOTATION_ID]: r for r in catalogue_io.load_catalogue(cat_path)}
        except DatasetError as e:
            log.warning("warning: %s; recomputing everything", e)
            return {}
    rows.update({r[S.ANNOTATION_ID]: r for r in catalogue_io.read_journal(catalogue_io.journal_path(out_dir))})
    return rows


def plan(
    items: list[dict], previous: dict[str, dict], out_dir: str, digest: str, seed: int, recordings: bool
) -> tuple[dict[str, dict], list[tuple[tuple, list[dict]]]]:
    """What a run keeps and what it extracts.

    Returns
    -------
    kept : dict
        ``annotation_id -> row`` of the committed annotations that stand (:func:`_is_done`).
    todo : list of ((scene_id, im_id), items)
        Per image, in image order, the annotations to extract: those not kept; with recordings,
        every annotation of an image that has one to extract or lacks its recording (the
        recording shows them all).
    """
    out_cat = catalogue_io.catalogue_dir(out_dir)
    by_image: dict[tuple, list[dict]] = {}
    for it in items:
        by_image.setdefault((it["scene_id"], it["im_id"]), []).append(it)
    kept, todo = {}, []
    for key, its in sorted(by_image.items()):
        done = {it["annotation_id"] for it in its if _is_done(previous.get(it["annotation_id"]), out_cat, digest, seed)}
        if recordings and (len(done) < len(its) or not catalogue_io.recording_path(out_dir, *key).is_file()):
            done = set()
        kept.update({aid: previous[aid] for aid in done})
        if len(done) < len(its):
            todo.append((key, [it for it in its if it["annotation_id"] not in done]))
    return kept, todo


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
    t_run = time.perf_counter()
    dataset = StrokeDataset(dataset_dir, split)
    digest = config.digest()
    items, unreadable = collect_items(dataset)
    if limit is not None:
        items = items[:limit]
    rows = {u["annotation_id"]: failure_row(u, "bad_annotation", u["problem"], digest, seed) for u in unreadable}
    kept, todo = plan(items, committed_rows(out_dir), out_dir, digest, seed, recordings)
    writer = catalogue_io.CatalogueWriter(out_dir, {**rows, **kept}, SAVE_EVERY_S)
    n_workers = max(1, int(workers))
    n_todo = sum(len(its) for _, its in todo)
    if todo:
        from plausible.jobs.common.scheduler import TaskScheduler

        bar = _progress_bar(progress, n_todo, dataset.name)
        pool = _start_pool(dataset, out_dir, config, seed, recordings, n_workers)
        try:
            scheduler = TaskScheduler(pool, max_in_flight=IN_FLIGHT_PER_ACTOR * n_workers)
            _Extraction(scheduler, writer, digest, seed, recordings, bar).run(todo)
        finally:
            pool.close()
            if bar:
                bar.close()
    writer.close()
    counts = {"processed": n_todo, "skipped": len(items) - n_todo}
    wall_s = time.perf_counter() - t_run
    summary = _summary(dataset, seed, n_workers, config, list(writer.rows.values()), counts, recordings, wall_s)
    atomic.write_json(catalogue_io.catalogue_dir(out_dir) / "run.json", summary)
    return summary


def _progress_bar(progress: bool, total: int, name: str):
    """A tqdm bar of annotations on stderr, or None."""
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=f"catalogue {name}", unit="ann", file=sys.stderr)


def _start_pool(
    dataset: StrokeDataset, out_dir: str, config: CatalogueConfig, seed: int, recordings: bool, n: int
) -> ActorPool:
    """``n`` :class:`CatalogueWorker` actors (restarted when they die; one BLAS thread each) in a pool."""
    import ray

    from plausible.jobs.catalogue.worker import CatalogueWorker
    from plausible.jobs.common.scheduler import ActorPool

    start_ray(None, n)
    remote = ray.remote(num_cpus=1, max_restarts=ACTOR_RESTARTS, max_task_retries=0)(CatalogueWorker)
    options = {"runtime_env": {"env_vars": {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}}}
    args = (str(dataset.root), dataset.split, str(out_dir), config.to_dict(), seed, recordings)
    return ActorPool(lambda: remote.options(**options).remote(*args), n)


@dataclass
class _Image:
    """An image under way: its annotations and the rows back so far."""

    items: list[dict]
    rows: dict = field(default_factory=dict)  # annotation_id -> row
    actor: int | None = None  # the actor of its last row (it holds what the recording shows)


class _Extraction:
    """The driver of a run: whole images to the least loaded actor, each row committed as it comes
    back, an image's recording asked for once its rows are all in.

    Parameters
    ----------
    scheduler : TaskScheduler
    writer : catalogue_io.CatalogueWriter
    digest, seed
        Of the run's configuration (for the rows of annotations whose worker failed).
    recordings : bool
    bar : tqdm or None
    """

    def __init__(self, scheduler: TaskScheduler, writer, digest: str, seed: int, recordings: bool, bar=None):
        self.scheduler, self.writer, self.bar = scheduler, writer, bar
        self.digest, self.seed, self.recordings = digest, seed, recordings
        self.images: dict[tuple, _Image] = {}
        self.failed = 0

    def run(self, todo: list[tuple[tuple, list[dict]]]) -> None:
        """Extract ``todo`` (:func:`plan`), the largest images first."""
        batches = (self._batch(key, its) for key, its in sorted(todo, key=lambda t: -len(t[1])))
        for task, outcome in self.scheduler.run(batches):
            if task.method == "process":
                self._row_back(task, outcome)
            elif isinstance(outcome, Exception):
                log.warning("warning: recording of %s failed: %s", task.key, outcome)

    def _batch(self, key: tuple, its: list[dict]) -> list[Task]:
        from plausible.jobs.common.scheduler import Task

        self.images[key] = _Image(its)
        return [Task((key, it), "process", (it,)) for it in its]

    def _row_back(self, task: Task, outcome) -> None:
        key, item = task.key
        row = outcome
        if isinstance(outcome, Exception):  # its actor died too often, or the call itself failed
            reason = f"{WORKER_FAILED}: {type(outcome).__name__}: {outcome}"
            row = failure_row(item, "error", reason, self.digest, self.seed)
        self.writer.commit(row)
        self.failed += row[S.STATUS] == S.STATUS_FAILED
        if self.bar:
            self.bar.update(1)
            self.bar.set_postfix(failed=self.failed)
        image = self.images[key]
        image.rows[item["annotation_id"]] = row
        image.actor = task.actor
        if len(image.rows) < len(image.items):
            return
        del self.images[key]
        if self.recordings:
            from plausible.jobs.common.scheduler import Task

            rows = [image.rows[it["annotation_id"]] for it in image.items]
            self.scheduler.submit(Task(key, "record", (*key, *rows), {"items": image.items}, actor=image.actor))


def _summary(
    dataset: StrokeDataset,
    seed: int,
    n_workers: int,
    config: CatalogueConfig,
    rows: list[dict],
    counts: dict,
    recordings: bool,
    wall_s: float,
) -> dict:
    """The run's ``run.json``: what ran, the counts (``counts``: processed, skipped), timings."""
    ok = [r for r in rows if r[S.STATUS] == S.STATUS_OK]
    by_code: dict[str, int] = {}
    for r in rows:
        if r[S.STATUS] == S.STATUS_FAILED:
            by_code[r[S.FAILURE]] = by_code.get(r[S.FAILURE], 0) + 1
    times = [r[S.WALL_TIME_S] for r in rows if r[S.WALL_TIME_S] > 0]
    n_todo = counts["processed"]
    return {
        "dataset": str(dataset.root.resolve()),
        "dataset_name": dataset.name,
        "split": dataset.split,
        "seed": seed,
        "workers": n_workers,
        "config": config.to_dict(),
        "config_digest": config.digest(),
        "versions": package_versions(),
        "counts": {
            "annotations": len(rows),
            "ok": len(ok),
            "failed": len(rows) - len(ok),
            "failed_by_code": by_code,
            **counts,
        },
        "timings": {
            "wall_s": wall_s,
            "wall_s_per_processed_annotation": wall_s / n_todo if n_todo else None,
            "annotation_wall_s_mean": float(np.mean(times)) if times else None,
        },
        "outputs": {
            "catalogue": "catalogue.parquet",
            "points": "points/",
            "meshes": "meshes/",
            "recordings": "recordings/" if recordings else None,
        },
    }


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
        "default: the configuration's fusion.views, 0 = every posed image; 1 = the annotated image alone)",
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
    if args.views < 0:
        raise ConfigError(f"--views must be 0 (every posed image) or more, not {args.views}")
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
