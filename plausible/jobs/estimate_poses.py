"""The pose-estimation job: PI-PF over every target image of a BOP dataset, on Ray or serially.

    plausible estimate --dataset DATASET --out OUT [--workers N] [--method pipf]

Writes, per image and atomically, ``OUT/estimates/<scene>_<im>.parquet`` and
``OUT/recordings/<scene>_<im>.rrd``; keeps ``OUT/bop/<method>_<dataset>-<split>.csv`` up to
date; writes ``OUT/run.json`` at the end. A rerun skips the images already estimated and
retries those that failed. Set ``RAY_ADDRESS`` (or ``--ray-address``) to use a running Ray
cluster instead of starting a local one.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from plausible.datasets import atomic, results_io
from plausible.datasets.bop_io import DatasetError
from plausible.datasets.dataset import Dataset
from plausible.jobs import estimation, recording
from plausible.jobs.config_file import apply_config_file
from plausible.jobs.console import add_verbosity, configure
from plausible.jobs.session import package_versions, start_ray
from plausible.pipeline.config_overrides import ConfigError
from plausible.pipeline.pose.config import EstimatorConfig, FilterConfig
from plausible.pipeline.poses import matrix_to_rpy, quat_to_matrix
from plausible.pipeline.types import ImageKey
from plausible.schemas import estimates as S

log = logging.getLogger(__name__)

METHODS = {
    "pipf": "physics-informed particle filter (the paper's PI-PF)",
    "pimcpf": "PI-PF with projected Metropolis-Hastings moves on each particle (PI-MCPF)",
    "pimcmc": "single-site Metropolis-Hastings chains with physical projection (PI-MCMC)",
    "pf": "the same particle filter without physical projection (ablation)",
    "icp": "greedy ICP registration of the box models to the observed points (baseline)",
}
MCPF_STEPS = 2  # PI-MCPF: MH moves per particle per iteration
MCMC_CHAINS = 4  # PI-MCMC: independent chains


EXIT_OK = 0  # every image estimated (or already done)
EXIT_USAGE = 2  # bad arguments, dataset or configuration: nothing was estimated
EXIT_SOME_FAILED = 3  # some images failed (their error rows say why); the others are written
EXIT_ALL_FAILED = 4  # every image to do failed


def exit_code(counts: dict) -> int:
    """The job's exit status from its ``ok`` / ``error`` / ``skipped`` counts."""
    if not counts["error"]:
        return EXIT_OK
    return EXIT_SOME_FAILED if counts["ok"] or counts["skipped"] else EXIT_ALL_FAILED


def build_config(
    method: str, seed: int, particles: int | None, iterations: int | None, base: EstimatorConfig = EstimatorConfig()
) -> EstimatorConfig:
    """The run's configuration: ``base`` (the defaults, or a ``--config`` file's), then the budget,
    then the method.

    Every method but ``icp`` spends the same budget, ``particles x (iterations + 1)``
    particle evaluations (when it does not converge earlier): PI-MCPF runs
    ``particles / (1 + MCPF_STEPS)`` particles, PI-MCMC ``MCMC_CHAINS`` chains of
    ``particles / MCMC_CHAINS`` evaluations per iteration.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose from {sorted(METHODS)}")
    if particles is not None and particles < 1:
        raise ConfigError(f"--particles {particles}: need at least 1 particle per iteration")
    if iterations is not None and iterations < 0:
        raise ConfigError(f"--iterations {iterations}: cannot be negative")
    f = base.filter
    n = particles if particles is not None else f.n_particles
    T = iterations if iterations is not None else f.max_iterations
    f = replace(f, n_particles=n, max_iterations=T, min_iterations=min(f.min_iterations, T))
    if method == "pf":
        f = replace(f, project=False)
    elif method == "pimcpf":
        f = replace(f, n_particles=max(2, round(n / (1 + MCPF_STEPS))), mcmc_steps=MCPF_STEPS)
    elif method == "pimcmc":
        chains = min(MCMC_CHAINS, n)
        f = replace(f, n_particles=chains, mcmc_steps=max(1, n // chains - 1), resample=False)
    elif method == "icp":
        f = replace(f, n_particles=1, max_iterations=0, min_iterations=0, project=False)
    return replace(base, method=method, seed=seed, filter=f)


def result_rows(result: estimation.ImageResult, config: EstimatorConfig) -> list[dict]:
    """The estimates rows of one image (one per instance; one error row on failure)."""
    base = {
        S.SCENE_ID: result.key.scene_id,
        S.IM_ID: result.key.im_id,
        S.METHOD: config.method,
        S.TIME_S: float(result.work_s),
        S.LATENCY_S: float(result.wall_s),
        S.SEED: int(config.seed),
    }
    if result.status != S.STATUS_OK:
        return [{**base, S.STATUS: S.STATUS_ERROR, S.REASON: result.reason}]
    job = result.job
    n_pixels = max(int(np.count_nonzero(job.context.observed_depth_m)), 1)
    score = float(np.exp(result.loglik / n_pixels))
    rows, seen = [], {}
    for model, state, T in zip(job.models, result.states_world, result.T_cam_obj):
        inst = seen.get(model.obj_id, 0)
        seen[model.obj_id] = inst + 1
        rpy = matrix_to_rpy(quat_to_matrix(state[3:7]))
        rows.append(
            {
                **base,
                S.STATUS: S.STATUS_OK,
                S.REASON: "",
                S.OBJ_ID: model.obj_id,
                S.INSTANCE: inst,
                S.R_M2C: T[:3, :3].reshape(-1).tolist(),
                S.T_M2C_MM: (T[:3, 3] * 1000.0).tolist(),
                S.X_M: float(state[0]),
                S.Y_M: float(state[1]),
                S.Z_M: float(state[2]),
                S.ROLL: float(rpy[0]),
                S.PITCH: float(rpy[1]),
                S.YAW: float(rpy[2]),
                S.QUAT_WXYZ: state[3:7].tolist(),
                S.SCORE: score,
                S.LOGLIK: float(result.loglik),
                S.SETTLED: bool(job.estimator.best_settled),
                S.ITERATIONS: int(job.estimator.iteration),
                S.EVALUATIONS: int(job.estimator.n_evaluations),
                S.CONVERGED: bool(job.estimator.converged),
                S.PLANE_ESTIMATED: bool(job.record.plane_estimated),
                S.PLANE_REFINED_DEG: None if job.record.plane_refined is None else job.record.plane_refined[0],
                S.PLANE_REFINED_MM: None if job.record.plane_refined is None else 1000 * job.record.plane_refined[1],
            }
        )
    return rows


def trace_rows(result: estimation.ImageResult, config: EstimatorConfig) -> list[dict]:
    """Per-iteration convergence rows of a finished image (plausible.schemas.traces)."""
    from plausible.schemas import traces as TR

    rows = []
    for it in result.job.estimator.history:
        rows.append(
            {
                TR.SCENE_ID: result.key.scene_id,
                TR.IM_ID: result.key.im_id,
                TR.METHOD: config.method,
                TR.ITERATION: it.iteration,
                TR.EVALUATIONS: int(it.evaluations),
                TR.BEST_LOGLIK: float(it.best_loglik),
                TR.ITER_BEST_LOGLIK: float(np.max(it.loglik)),
                TR.ITER_MEAN_LOGLIK: float(np.mean(it.loglik)),
                TR.BEST_STATE: it.best_state.reshape(-1).tolist(),
                TR.BETA: float(it.beta),
                TR.ESS: float(it.ess),
                TR.SIGMA_POS: float(it.sigma_pos_m),
                TR.SIGMA_ROT: float(it.sigma_rot_rad),
            }
        )
    return rows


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
) -> dict:
    """Run the job; returns the summary that is also written to ``run.json``."""
    t_run = time.perf_counter()
    out = Path(out_dir)
    dataset = Dataset(dataset_dir, split)
    keys = dataset.image_keys()
    if limit is not None:
        keys = keys[:limit]
    rows_by_key: dict[ImageKey, list] = {}
    todo = []
    for key in keys:
        path = results_io.estimates_path(out, key.scene_id, key.im_id)
        if path.exists():
            try:
                rows = results_io.load_estimates(path)
                if rows and rows[0][S.STATUS] == S.STATUS_OK:
                    rows_by_key[key] = rows
                    continue
            except Exception:  # unreadable previous output: redo the image
                pass
        todo.append(key)
    skipped = len(keys) - len(todo)
    csv_path = results_io.bop_csv_path(out, config.method, dataset.name, split)

    actors, closers = [], []  # closers: release the evaluator or the actors however the run ends
    if serial:
        from plausible.workers.evaluator import ParticleEvaluator

        evaluator = ParticleEvaluator(config.physics)
        results = estimation.run_serial(dataset, todo, config, evaluator)
        closers.append(evaluator.close)
        n_workers = 1
    else:
        import ray

        start_ray(ray_address or os.environ.get("RAY_ADDRESS"), workers)
        from plausible.workers.actors import EvaluatorActor

        n_workers = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        actors = [EvaluatorActor.remote(config.physics) for _ in range(n_workers)]
        ray.get([a.ping.remote() for a in actors])
        closers.append(lambda: [ray.kill(a) for a in actors])
        results = estimation.run_ray(dataset, todo, config, actors, in_flight or 2 * n_workers)
    t_compute = time.perf_counter()  # the workers are up: from here on, images are estimated

    counts = {"ok": 0, "error": 0, "skipped": skipped}
    timing = {"physics_s": 0.0, "render_s": 0.0, "likelihood_s": 0.0, "driver_s": 0.0}
    image_times, work_times, evaluations = [], [], 0
    try:
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(todo), desc=f"{config.method} {dataset.name}", unit="img", file=sys.stderr)
        for result in results:
            rows = result_rows(result, config)
            results_io.save_estimates(results_io.estimates_path(out, result.key.scene_id, result.key.im_id), rows)
            counts[result.status] += 1
            if result.status == S.STATUS_OK:
                rows_by_key[result.key] = rows
                job = result.job
                results_io.save_traces(
                    results_io.traces_path(out, result.key.scene_id, result.key.im_id), trace_rows(result, config)
                )
                recording.write_image_recording(
                    recording.recording_path(out, result.key.scene_id, result.key.im_id),
                    f"{dataset.name}-{split}-{result.key.name}-{config.method}-seed{config.seed}",
                    job,
                    result,
                    dataset_root=dataset.root,
                    split=split,
                )
                for k in timing:
                    timing[k] += job.timings[k]
                image_times.append(result.wall_s)
                work_times.append(result.work_s)
                evaluations += job.estimator.n_evaluations
            else:
                rows_by_key.pop(result.key, None)
                log.warning("error %s: %s", result.key.name, result.reason)
            results_io.save_bop_csv(
                csv_path, [r for k in sorted(rows_by_key, key=lambda k: (k.scene_id, k.im_id)) for r in rows_by_key[k]]
            )
            if bar:
                bar.update(1)
                bar.set_postfix(ok=counts["ok"], error=counts["error"])
        if bar:
            bar.close()
    finally:
        for close in closers:
            close()
    if not rows_by_key and not csv_path.exists():
        results_io.save_bop_csv(csv_path, [])
    wall = time.perf_counter() - t_run
    compute = time.perf_counter() - t_compute
    worker_s = timing["physics_s"] + timing["render_s"] + timing["likelihood_s"]
    summary = {
        "dataset": str(Path(dataset_dir).resolve()),
        "dataset_name": dataset.name,
        "split": split,
        "method": config.method,
        "seed": config.seed,
        "workers": n_workers,
        "serial": serial,
        "config": config.to_dict(),
        "versions": package_versions(),
        "counts": counts,
        "timings": {
            "wall_s": wall,
            # latency: one image from start to estimate, waits for the others in flight included
            "image_wall_s_mean": float(np.mean(image_times)) if image_times else None,
            # work: the seconds spent on one image (the BOP CSV's time)
            "image_work_s_mean": float(np.mean(work_times)) if work_times else None,
            # throughput: images finished per second of the run, once the workers are up
            "images_per_s": counts["ok"] / compute if compute > 0 and counts["ok"] else None,
            "evaluations": evaluations,
            "evaluations_per_s": evaluations / wall if wall > 0 and evaluations else None,
            "compute_wall_s": compute,  # from the workers being ready to the last result
            "compute_evaluations_per_s": evaluations / compute if compute > 0 and evaluations else None,
            "worker_busy_share": worker_s / (compute * n_workers) if compute > 0 and evaluations else None,
            "worker_split_s": timing,
        },
        "outputs": {
            "estimates": "estimates/",
            "bop_csv": str(csv_path.relative_to(out)),
            "recordings": "recordings/",
            "traces": "traces/",
        },
    }
    atomic.write_json(out / "run.json", summary)
    return summary


def main(argv: list[str] | None = None, prog: str = "plausible estimate") -> int:
    """Command line of the job."""
    ap = argparse.ArgumentParser(
        prog=prog, description=__doc__.split("\n\n")[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    ap.add_argument("--dataset", required=True, help="BOP-format dataset directory (FORMATS.md)")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--split", default="test", help="the dataset's split folder")
    ap.add_argument(
        "--method", default="pipf", choices=sorted(METHODS), help="; ".join(f"{k}: {v}" for k, v in METHODS.items())
    )
    ap.add_argument("--seed", type=int, default=0, help="the run's seed (per-image streams derive from it)")
    ap.add_argument("--workers", type=int, default=None, help="Ray actors (default: the CPUs Ray sees)")
    ap.add_argument("--in-flight", type=int, default=None, help="images under way at once (default: 2 x workers)")
    ap.add_argument(
        "--particles", type=int, default=None, help=f"particles per iteration (default {FilterConfig.n_particles})"
    )
    ap.add_argument(
        "--iterations", type=int, default=None, help=f"max iterations (default {FilterConfig.max_iterations})"
    )
    ap.add_argument(
        "--config",
        default=None,
        help="JSON file of overrides of the filter, physics and likelihood configuration, nested as in "
        'run.json\'s "config" (unknown fields are errors); --method, --seed, --particles and '
        "--iterations apply after it",
    )
    ap.add_argument("--limit", type=int, default=None, help="only the first N images")
    ap.add_argument("--serial", action="store_true", help="no Ray: the in-process reference path")
    ap.add_argument("--ray-address", default=None, help="a running Ray cluster (default: $RAY_ADDRESS, else local)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_verbosity(ap)
    args = ap.parse_args(argv)
    show_progress = configure(args)
    try:
        base = apply_config_file(EstimatorConfig(), args.config)
        config = build_config(args.method, args.seed, args.particles, args.iterations, base)
        summary = run(
            args.dataset,
            args.out,
            config,
            split=args.split,
            workers=args.workers,
            in_flight=args.in_flight,
            serial=args.serial,
            ray_address=args.ray_address,
            limit=args.limit,
            progress=show_progress and not args.no_progress,
        )
    except (DatasetError, ConfigError) as e:
        log.error("error: %s", e)
        return EXIT_USAGE
    c, t = summary["counts"], summary["timings"]
    rates = ""
    if t["images_per_s"]:
        rates = (
            f": {1 / t['images_per_s']:.1f} s/image throughput, {t['image_wall_s_mean']:.1f} s latency, "
            f"{t['image_work_s_mean']:.1f} s of work per image"
        )
    log.info(
        f"done: {c['ok']} ok, {c['error']} failed, {c['skipped']} skipped (already done) in {t['wall_s']:.1f} s"
        f"{rates}; outputs in {args.out}"
    )
    return exit_code(c)


if __name__ == "__main__":
    sys.exit(main())
