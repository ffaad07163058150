"""The pose-estimation job: PI-PF over every target image of a BOP dataset, on Ray or serially.

    plausible estimate --dataset DATASET --out OUT [--workers N] [--method pipf]

Writes ``OUT/estimates/`` (a Parquet dataset, many images per file), ``OUT/traces/``,
``OUT/recordings/<scene>_<im>.rrd`` (``--recordings``), commits each batch of images in
``OUT/manifest.jsonl`` (:mod:`plausible.datasets.output_store`), writes
``OUT/bop/<method>_<dataset>-<split>.csv`` from the committed estimates and ``OUT/run.json`` at
the end. A rerun of the same method, seed and configuration skips the images committed and
retries those that failed; another run's OUT is refused. ``--ray-address`` (or a concrete
``RAY_ADDRESS``) uses a running Ray cluster instead of starting a local one.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from plausible.datasets import atomic, output_store, results_io
from plausible.datasets.dataset import Dataset
from plausible.datasets.models_io import with_models
from plausible.jobs.common import cli, session
from plausible.jobs.common.cli import EXIT_ALL_FAILED, EXIT_OK, EXIT_SOME_FAILED, EXIT_USAGE, exit_code  # noqa: F401 (job.EXIT_*)
from plausible.jobs.common.config_file import apply_config_file
from plausible.jobs.common.session import package_versions, start_ray
from plausible.jobs.estimate import recording, recording_policy, rows, traces
from plausible.jobs.estimate import steps as estimation
from plausible.pipeline.config_overrides import ConfigError
from plausible.pipeline.pose import methods
from plausible.pipeline.pose.config import EstimatorConfig, FilterConfig, renamed_overrides
from plausible.pipeline.pose.methods import METHODS
from plausible.pipeline.types import ImageKey
from plausible.schemas import estimates as S

log = logging.getLogger(__name__)


def build_config(
    method: str, seed: int, particles: int | None, iterations: int | None, base: EstimatorConfig = EstimatorConfig()
) -> EstimatorConfig:
    """The run's configuration: ``base`` (the defaults, or a ``--config`` file's), then the budget,
    then the method (:meth:`plausible.pipeline.pose.methods.Method.configure`).

    Every method but ``icp`` spends the same budget, ``particles x (iterations + 1)``
    particle evaluations (when it does not converge earlier).
    """
    chosen = methods.method(method)
    if particles is not None and particles < 1:
        raise ConfigError(f"--particles {particles}: need at least 1 particle per iteration")
    if iterations is not None and iterations < 0:
        raise ConfigError(f"--iterations {iterations}: cannot be negative")
    n = particles if particles is not None else base.filter.n_particles
    T = iterations if iterations is not None else base.filter.max_iterations
    return chosen.configure(base, seed, n, T)


FLUSH_IMAGES = 500  # estimates files hold up to this many images ...
FLUSH_S = 60.0  # ... or what finished within this many seconds


def validate_arguments(
    workers: int | None,
    in_flight: int | None,
    limit: int | None,
    recordings: str | None = None,
    flush_images: int = FLUSH_IMAGES,
    flush_s: float = FLUSH_S,
) -> None:
    """Refuse (ConfigError) arguments that would fail later: before any work is started."""
    counts = (("--workers", workers), ("--in-flight", in_flight), ("--limit", limit), ("--flush-images", flush_images))
    for name, value in counts:
        if value is not None and value < 1:
            raise ConfigError(f"{name} {value}: must be a positive integer")
    if not flush_s > 0:
        raise ConfigError(f"--flush-seconds {flush_s}: must be positive")
    if recordings is not None:
        recording_policy.parse_recordings(recordings)


class LocalRecorder:
    """Recordings written in this process (the serial path)."""

    def __init__(self, dataset: Dataset):
        self.dataset = dataset
        self.models = estimation.ModelCache(dataset)

    def record(self, path: Path, recording_id: str, result: estimation.ImageResult) -> None:
        """Write the recording of ``result`` into ``path`` now."""
        models = [self.models.get(o) for o in result.obj_ids]
        recording.write_image_recording(
            path, recording_id, result, models, dataset_root=self.dataset.root, split=self.dataset.split
        )

    def flush(self) -> None:
        """Nothing outstanding: every recording is written when asked for."""

    def complete(self) -> bool:
        """Always: a recording is written before its image is added to the batch."""
        return True


class RunTotals:
    """What the summary needs of the finished images: counts and sums, not the images."""

    def __init__(self, skipped: int):
        self.counts = {"ok": 0, "error": 0, "skipped": skipped}
        self.timing = {"physics_s": 0.0, "render_s": 0.0, "likelihood_s": 0.0, "driver_s": 0.0}
        self.wall_s = self.work_s = 0.0
        self.evaluations = 0

    def add(self, result: estimation.ImageResult) -> None:
        """Count one finished image."""
        self.counts[result.status] += 1
        if result.status != S.STATUS_OK:
            log.warning("error %s: %s", result.key.name, result.reason)
            return
        for k in self.timing:
            self.timing[k] += result.timings[k]
        self.wall_s += result.wall_s
        self.work_s += result.work_s
        self.evaluations += result.evaluations


def _store_header(config: EstimatorConfig, dataset: Dataset) -> dict:
    return {
        "method": config.method,
        "seed": int(config.seed),
        "config_digest": output_store.config_digest(config.to_dict()),
        "dataset": dataset.name,
        "split": dataset.split,
    }


def _feeder(dataset: Dataset, config: EstimatorConfig, out: Path, todo: list[ImageKey], done: dict):
    """What hands the drivers the images to estimate: all at once, or, when the run tracks sequences
    (:func:`plausible.jobs.estimate.sequence.tracks`), frame by frame per scene, a resumed scene's first
    frame left starting from its last committed frame before it."""
    from plausible.jobs.estimate import sequence

    if not sequence.tracks(dataset, config):
        return sequence.ListFeeder(todo)
    first_todo: dict[int, int] = {}
    for k in todo:
        first_todo[k.scene_id] = min(first_todo.get(k.scene_id, k.im_id), k.im_id)
    before = {ImageKey(s, i) for s, i in done if s in first_todo and i < first_todo[s] and done[(s, i)] == S.STATUS_OK}
    if not before:
        return sequence.FrameFeeder(todo)
    return sequence.FrameFeeder(todo, _committed_priors(dataset, out, before))


def _committed_priors(dataset: Dataset, out: Path, keys: set) -> dict:
    """The priors of resumed scenes from the committed rows of ``keys`` (their last frame per scene)."""
    from plausible.jobs.estimate import sequence

    by_key: dict[ImageKey, list] = {}
    for table in output_store.committed_estimates_in_order(out, list(S.ESTIMATES_SCHEMA.names)):
        for r in table.to_pylist():
            key = ImageKey(r[S.SCENE_ID], r[S.IM_ID])
            if key in keys and r[S.STATUS] == S.STATUS_OK:
                by_key.setdefault(key, []).append(r)
    models = estimation.ModelCache(dataset)

    def instances(key: ImageKey) -> list:
        return [models.get(o) for o, n in dataset.targets(key) for _ in range(int(n))]

    return sequence.priors_from_rows(by_key, instances)


def _start_workers(dataset, feeder, config, serial, workers, in_flight, ray_address, on_iteration):
    """``(results iterator, recorder, number of workers, closers)`` of the serial or the Ray path."""
    if serial:
        from plausible.workers.evaluator import ParticleEvaluator

        evaluator = ParticleEvaluator(config.physics)
        results = estimation.run_serial(dataset, feeder, config, evaluator, on_iteration)
        return results, LocalRecorder(dataset), 1, [evaluator.close]
    import ray

    start_ray(ray_address, workers)
    from plausible.jobs.estimate import ray_driver
    from plausible.workers.actors import EvaluatorActor

    n_workers = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
    pool = ray_driver.ActorPool(lambda: EvaluatorActor.remote(config.physics), n_workers)
    in_flight = in_flight or ray_driver.default_in_flight(config.filter.n_particles, n_workers)
    driver = ray_driver.RayDriver(dataset, config, pool, in_flight)
    recorder = ray_driver.RayRecorder(dataset, max_pending=in_flight)
    return driver.run(feeder, on_iteration), recorder, n_workers, [pool.close]


def run(
    dataset_dir: str,
    out_dir: str,
    config: EstimatorConfig,
    split: str = "test",
    workers: int | None = None,
    in_flight: int | None = None,
    serial: bool = False,
    ray_address: str | None = None,
    limit: int | None = None,
    progress: bool = True,
    recordings: str | None = None,
    flush_images: int = FLUSH_IMAGES,
    flush_s: float = FLUSH_S,
    models_dir: str | None = None,
    on_iteration: Callable | None = None,
) -> dict:
    """Run the job; returns the summary that is also written to ``run.json``.

    ``on_iteration(job)`` is called on the driver after each iteration of each image.

    ``models_dir``: a models folder (``plausible catalogue-to-models``) replacing the dataset's.

    Raises ConfigError (bad arguments), DatasetError (bad dataset) or
    :class:`plausible.datasets.output_store.OutputError` (OUT not usable) before any work.
    Ctrl-C (``KeyboardInterrupt``) stops the run at once: the actors are stopped, the finished
    images committed (:func:`_stop_interrupted`), the BOP CSV written from what is committed,
    and the ``KeyboardInterrupt`` goes on to the caller; ``run.json`` is not written.
    """
    t_run = time.perf_counter()
    validate_arguments(workers, in_flight, limit, recordings, flush_images, flush_s)
    out = Path(out_dir)
    dataset = with_models(Dataset(dataset_dir, split), models_dir)
    keys = dataset.image_keys()[:limit]
    rec_mode, rec_sample = recording_policy.recording_selection(recordings, keys, config.seed)
    csv_path = results_io.bop_csv_path(out, config.method, dataset.name, split)
    with output_store.OutputStore(out, _store_header(config, dataset), flush_images, flush_s) as store:
        store.release_failed((k.scene_id, k.im_id) for k in keys)  # failed images are retried
        done = store.committed()
        todo = [k for k in keys if (k.scene_id, k.im_id) not in done]
        feeder = _feeder(dataset, config, out, todo, done)
        if done and not csv_path.exists():
            results_io.rebuild_bop_csv(out, csv_path)
        totals = RunTotals(skipped=len(keys) - len(todo))
        recorder, closers, interrupt = None, [], None
        try:
            results, recorder, n_workers, closers = _start_workers(
                dataset, feeder, config, serial, workers, in_flight, ray_address, on_iteration
            )
            t_compute = time.perf_counter()  # the workers are up: from here on, images are estimated
            timeline = _timeline(feeder, rec_mode, out, config, dataset)
            _consume(
                results, store, recorder, totals, config, dataset, (rec_mode, rec_sample), progress, len(todo), timeline
            )
        except KeyboardInterrupt as e:  # Ctrl-C: stop now, keep what is whole
            interrupt = e
        finally:
            for close in closers:
                close()
        if interrupt is not None:
            _stop_interrupted(store, recorder, out, csv_path, keys, len(keys) - len(todo))
            raise interrupt
        results_io.rebuild_bop_csv(out, csv_path)
        summary = _summary(dataset, config, n_workers, serial, totals, t_run, t_compute, csv_path.relative_to(out))
        summary["sequence"] = feeder.sequence
        summary["recordings"] = rec_mode if rec_mode != "sample" else f"sample:{len(rec_sample)}"
        atomic.write_json(out / "run.json", summary)
    return summary


def _stop_interrupted(store, recorder, out: Path, csv_path: Path, keys: list[ImageKey], n_before: int) -> None:
    """After Ctrl-C: commit the finished images when their recordings are all written (else drop
    them: the next run estimates them again, as it does the images that were in flight), write
    the BOP CSV of what is committed, and say what is kept. ``recorder`` is None when the
    workers were still starting."""
    if recorder is None or recorder.complete():
        store.commit()
    else:
        store.discard()
    results_io.rebuild_bop_csv(out, csv_path)
    committed = output_store.read_manifest(out).images()  # a commit cut short may be in it
    n_committed = sum((k.scene_id, k.im_id) in committed for k in keys)
    log.warning(
        "interrupted: %d of %d images committed in %s (%d by this run); the same command goes on with the others",
        n_committed, len(keys), out, n_committed - n_before,
    )  # fmt: skip


def _timeline(feeder, rec_mode: str, out: Path, config: EstimatorConfig, dataset: Dataset):
    """The scene recordings of a sequence run (:class:`plausible.jobs.estimate.sequence_recording.SceneTimeline`),
    each written once its scene's last frame to estimate (``feeder.last``) is in, unless recordings are off
    (``none``) or the run does not track; None then."""
    if not feeder.sequence or rec_mode == "none":
        return None
    from plausible.jobs.estimate.sequence_recording import SceneTimeline

    return SceneTimeline(out, f"{dataset.name}-{dataset.split}-{config.method}-seed{config.seed}", feeder.last)


def _consume(results, store, recorder, totals, config, dataset, selection, progress, n_todo, timeline=None) -> None:
    """Commit the results as they come: rows buffered, recordings written (and, in a sequence run, each
    scene's recording once its last frame is in), batches committed."""
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n_todo, desc=f"{config.method} {dataset.name}", unit="img", file=sys.stderr)

    def write_recordings() -> None:
        recorder.flush()
        output_store.crash_point("recording")

    try:
        for result in results:
            key = result.key
            ok = result.status == S.STATUS_OK
            if recording_policy.wants_recording(*selection, result):
                name = f"{dataset.name}-{dataset.split}-{key.name}-{config.method}-seed{config.seed}"
                recorder.record(recording.recording_path(store.out, key.scene_id, key.im_id), name, result)
            if timeline is not None:
                timeline.add(result)
            store.add(
                (key.scene_id, key.im_id),
                result.status,
                rows.result_rows(result, config),
                traces.trace_rows(result, config) if ok else [],
            )
            totals.add(result)
            if store.due():
                store.commit(before=write_recordings)
            if bar:
                bar.update(1)
                bar.set_postfix(ok=totals.counts["ok"], error=totals.counts["error"])
        store.commit(before=write_recordings)
    finally:
        if bar:
            bar.close()


def _summary(dataset, config, n_workers, serial, totals, t_run, t_compute, csv_rel) -> dict:
    """The ``run.json`` of a finished run."""
    wall = time.perf_counter() - t_run
    compute = time.perf_counter() - t_compute
    timing, n_ok, evaluations = totals.timing, totals.counts["ok"], totals.evaluations
    worker_s = timing["physics_s"] + timing["render_s"] + timing["likelihood_s"]
    return {
        "dataset": str(dataset.root.resolve()),
        "dataset_name": dataset.name,
        "split": dataset.split,
        "method": config.method,
        "seed": config.seed,
        "config_digest": output_store.config_digest(config.to_dict()),
        "workers": n_workers,
        "serial": serial,
        "config": config.to_dict(),
        "versions": package_versions(),
        "counts": totals.counts,
        "timings": {
            "wall_s": wall,
            # latency: one image from start to estimate, waits for the others in flight included
            "image_wall_s_mean": totals.wall_s / n_ok if n_ok else None,
            # work: the seconds spent on one image (the BOP CSV's time)
            "image_work_s_mean": totals.work_s / n_ok if n_ok else None,
            # throughput: images finished per second of the run, once the workers are up
            "images_per_s": n_ok / compute if compute > 0 and n_ok else None,
            "evaluations": evaluations,
            "evaluations_per_s": evaluations / wall if wall > 0 and evaluations else None,
            "compute_wall_s": compute,  # from the workers being ready to the last result
            "compute_evaluations_per_s": evaluations / compute if compute > 0 and evaluations else None,
            "worker_busy_share": worker_s / (compute * n_workers) if compute > 0 and evaluations else None,
            "worker_split_s": timing,
        },
        "outputs": {
            "estimates": "estimates/",
            "bop_csv": str(csv_rel),
            "recordings": "recordings/",
            "traces": "traces/",
            "manifest": output_store.MANIFEST,
        },
    }


def build_parser(prog: str = "plausible estimate") -> argparse.ArgumentParser:
    """The job's options (``--help``)."""
    ap = cli.job_parser(prog, __doc__)
    ap.add_argument("--dataset", required=True, help="BOP-format dataset directory (FORMATS.md)")
    ap.add_argument("--out", required=True, help="output directory")
    cli.add_split(ap)
    ap.add_argument("--models", default=None, help="a models folder used instead of the dataset's (a catalogue's)")
    ap.add_argument(
        "--method",
        default="pipf",
        choices=sorted(METHODS),
        help="; ".join(f"{k}: {v.description}" for k, v in METHODS.items()),
    )
    cli.add_seed(ap, "the run's seed (per-image streams derive from it)")
    ap.add_argument("--workers", type=int, default=None, help="Ray actors (default: the CPUs Ray sees)")
    ap.add_argument("--in-flight", type=int, default=None, help="images under way at once (default: 2 x workers)")
    ap.add_argument(
        "--particles", type=int, default=None, help=f"particles per iteration (default {FilterConfig.n_particles})"
    )
    ap.add_argument(
        "--iterations", type=int, default=None, help=f"max iterations (default {FilterConfig.max_iterations})"
    )
    cli.add_config(
        ap,
        "JSON file of overrides of the filter, physics and likelihood configuration, nested as in "
        'run.json\'s "config" (unknown fields are errors); --method, --seed, --particles and '
        "--iterations apply after it",
    )
    ap.add_argument(
        "--sequence",
        choices=("auto", "on", "off"),
        default=None,
        help="estimate each scene's images as consecutive frames, each from the last (auto, the default: when "
        'dataset_info.json says "sequence": true)',
    )
    ap.add_argument("--limit", type=int, default=None, help="only the first N images")
    ap.add_argument("--serial", action="store_true", help="no Ray: the in-process reference path")
    ap.add_argument(
        "--ray-address",
        default=None,
        help="a running Ray cluster: host:6379, ray://host:10001, or 'auto' (the last one started on this "
        "machine); default $RAY_ADDRESS when it names one, else a new local Ray",
    )
    ap.add_argument(
        "--recordings",
        default=None,
        help=f"which images get a Rerun recording: all, failed (not settled or not converged), sample:N or "
        f"none (default: all up to {recording_policy.RECORD_ALL_UP_TO} images, else "
        f"sample:{recording_policy.DEFAULT_SAMPLE})",
    )
    ap.add_argument(
        "--flush-images", type=int, default=FLUSH_IMAGES, help="commit the estimates every this many images ..."
    )
    ap.add_argument("--flush-seconds", type=float, default=FLUSH_S, help="... or every this many seconds")
    cli.add_no_progress(ap)
    return ap


def run_from_args(args: argparse.Namespace, progress: bool) -> int:
    """The job for parsed ``args``: configuration, run, the closing line; the exit status."""
    base = apply_config_file(EstimatorConfig(), args.config, renamed=renamed_overrides)
    config = build_config(args.method, args.seed, args.particles, args.iterations, base)
    if args.sequence is not None:
        config = replace(config, sequence=replace(config.sequence, mode=args.sequence))
    ray_address = None if args.serial else session.resolve_address(args.ray_address)
    summary = run(
        args.dataset,
        args.out,
        config,
        split=args.split,
        workers=args.workers,
        in_flight=args.in_flight,
        serial=args.serial,
        ray_address=ray_address,
        limit=args.limit,
        progress=progress,
        recordings=args.recordings,
        flush_images=args.flush_images,
        flush_s=args.flush_seconds,
        models_dir=args.models,
    )
    log.info(done_line(summary, args.out))
    return exit_code(summary["counts"])


def done_line(summary: dict, out_dir: str) -> str:
    """The closing line: counts, wall time and, when images were estimated, the rates."""
    c, t = summary["counts"], summary["timings"]
    rates = ""
    if t["images_per_s"]:
        rates = (
            f": {1 / t['images_per_s']:.1f} s/image throughput, {t['image_wall_s_mean']:.1f} s latency, "
            f"{t['image_work_s_mean']:.1f} s of work per image"
        )
    return (
        f"done: {c['ok']} ok, {c['error']} failed, {c['skipped']} skipped (already done) in {t['wall_s']:.1f} s"
        f"{rates}; outputs in {out_dir}"
    )


def main(argv: list[str] | None = None, prog: str = "plausible estimate") -> int:
    """Command line of the job (:mod:`plausible.jobs.common.cli`): exit 0, 2 (bad arguments,
    dataset, configuration or OUT), 3 (some images failed), 4 (all failed), 130 (Ctrl-C)."""
    return cli.run_main(build_parser(prog), argv, run_from_args, errors=(output_store.OutputError,))


if __name__ == "__main__":
    sys.exit(main())
