"""Benchmark: particle evaluations per second and the time split (physics, rendering,
likelihood, driver) of the pose-estimation job, for 1 and 2 workers.

    python -m bench.bench_evaluations [--set clutter|tabletop] [--particles N] [--iterations T] [--scenes S]
        [--seed 1000]
    python -m bench.bench_evaluations --real ../shared/real/posecnn_demo_bop [--key 1,0] [--particles N]

``--set clutter`` (the default) measures the search the job runs by default without its support
tree (filter, refinement, object-wise sweeps: the tree scores its partial scenes unprojected, which
this figure would count as evaluations) on realistic clutter of 4-6 boxes (``plausible generate
cuboids --profile realistic --categories clutter``): one evaluation is one scene hypothesis scored
after projecting every object of it with physics (``FilterConfig.hold_unmoved`` is off by default:
no object is held still), and the goal is 1000 evaluations/s on 2 workers. ``--set tabletop`` is the earlier
figure: every Table I category on the tabletop profile, PI-PF at 64 particles x 10 iterations.
The scenes come from the generator seed ``--seed``: a held-out one (1000-1999, :mod:`bench.seeds`,
the default 1000) unless it says otherwise; the figures before issue 29 were measured on seed 5
(clutter) and 0 (tabletop), tuning seeds. The output says which seed was used.

``--real DIR`` measures instead, in this one process, the evaluations of one real frame's scoring
context (image ``--key``, default the first; its listed models, meshes mostly): ``--particles``
(default 64) scenes of every object upright at a random observed point above the table, random
yaw (seeded), each evaluated with ``ParticleEvaluator.evaluate`` without and with physical
projection, once per renderer (``LikelihoodConfig.renderer``: "auto", meshes ray cast with open3d;
"pyrender", rasterised): ms per evaluation of the render alone and of the whole evaluation.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from bench import seeds
from plausible.jobs.estimate import job as estimate_poses
from plausible.jobs.generate.cuboids import GeneratorConfig, generate


def _scenes_and_config(tmp: Path, args):
    """The generated dataset and the estimator configuration of ``args.set``."""
    from dataclasses import replace

    if args.set == "clutter":
        gen = GeneratorConfig(
            scenes_per_category=args.scenes or 2, categories=("clutter",), seed=args.seed, profile="realistic"
        )
        ds = generate(tmp / "clutter", gen, progress=False)
        cfg = estimate_poses.build_config("pipf", 0, args.particles, args.iterations)
        return ds, replace(cfg, tree=replace(cfg.tree, beam=0))  # every evaluation projected whole
    gen = GeneratorConfig(scenes_per_category=args.scenes or 1, seed=args.seed)
    ds = generate(tmp / "cuboids", gen, progress=False)
    iterations = args.iterations or 10
    cfg = estimate_poses.build_config("pipf", 0, args.particles or 64, iterations)
    # a fixed number of evaluations: no early stop
    return ds, replace(cfg, filter=replace(cfg.filter, min_iterations=iterations))


def _random_scenes(ev, k: int, seed: int):
    """(k, m, 7) scenes of a frame's objects: each upright at a random observed point above the
    table (resting on it), random yaw."""
    import numpy as np

    rng = np.random.default_rng(seed)
    points = ev.points_world[ev.above]
    scenes = np.zeros((k, len(ev.models), 7))
    for j, model in enumerate(ev.models):
        scenes[:, j, :2] = points[rng.choice(len(points), k), :2]
        scenes[:, j, 2] = model.half_extents[2]
        yaw = rng.uniform(0.0, 2 * np.pi, k)
        scenes[:, j, 3], scenes[:, j, 6] = np.cos(yaw / 2), np.sin(yaw / 2)
    return scenes


def real_frame(root: str, key: str | None, particles: int, seed: int) -> list[dict]:
    """ms per evaluation (render alone, whole) of one real frame's context, per renderer and with
    and without projection, in this process (module docstring)."""
    import time
    from dataclasses import replace

    from plausible.datasets.dataset import Dataset
    from plausible.jobs.common.scene_context import image_evidence
    from plausible.pipeline.types import ImageKey
    from plausible.workers.evaluator import ParticleEvaluator

    ds = Dataset(root)
    image = ImageKey(*(int(x) for x in key.split(","))) if key else ds.image_keys()[0]
    models: dict = {}
    base = estimate_poses.build_config("pipf", seed, None, None)
    ev = image_evidence(ds, image, base, lambda i: models.setdefault(i, ds.load_shape_model(i)))
    scenes, rows = _random_scenes(ev, particles, seed), []
    for renderer in ("auto", "pyrender"):
        ctx = replace(ev.context, likelihood=replace(ev.context.likelihood, renderer=renderer))
        evaluator = ParticleEvaluator(base.physics)
        evaluator.evaluate(ctx, scenes[:2], project=False)  # the renderer's context, the models' shapes
        for project in (False, True):
            t0 = time.perf_counter()
            r = evaluator.evaluate(ctx, scenes, project=project)
            wall = time.perf_counter() - t0
            rows.append(
                {
                    "renderer": renderer,
                    "project": project,
                    "evaluations": r.evaluations,
                    "ms_per_eval_render": round(1000 * r.render_s / r.evaluations, 2),
                    "ms_per_eval_physics": round(1000 * r.physics_s / r.evaluations, 2),
                    "ms_per_eval_whole": round(1000 * wall / r.evaluations, 2),
                }
            )
        evaluator.close()
    meshes = sum(m.ray_shape is None for m in ev.models)
    print(f"{root} image {image.name}: {len(ev.models)} objects ({meshes} meshes), window {ctx.intrinsics.width}x"
          f"{ctx.intrinsics.height} px, {particles} scenes, 1 process")  # fmt: skip
    return rows


def main(argv: list[str] | None = None) -> int:
    """Run the job on a generated dataset with 1 and 2 workers and print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", choices=("clutter", "tabletop"), default="clutter", help="which scenes and search")
    ap.add_argument("--particles", type=int, default=None, help="default: the job's (tabletop: 64)")
    ap.add_argument("--iterations", type=int, default=None, help="default: the job's (tabletop: 10, no early stop)")
    ap.add_argument("--scenes", type=int, default=None, help="scenes per category (default: clutter 2, tabletop 1)")
    ap.add_argument("--workers", default="1,2")
    ap.add_argument(
        "--seed", type=int, default=seeds.DEFAULT, help="generator seed (held out: 1000-1999; tuning: 0-999)"
    )
    ap.add_argument("--real", default=None, help="a real frame's dataset: ms per evaluation of its context instead")
    ap.add_argument("--key", default=None, help="with --real: the image, scene,im (default: the first)")
    args = ap.parse_args(argv)
    if args.real:
        print(json.dumps(real_frame(args.real, args.key, args.particles or 64, args.seed), indent=2))
        return 0
    seeds.warn_unless_held_out(args.seed, "generator seed")
    import ray

    tmp = Path(tempfile.mkdtemp(prefix="plausible-bench-"))
    ds, cfg = _scenes_and_config(tmp, args)
    rows = []
    for w in (int(x) for x in args.workers.split(",")):
        if ray.is_initialized():
            ray.shutdown()
        s = estimate_poses.run(str(ds), str(tmp / f"out{w}"), cfg, workers=w, progress=False)
        t = s["timings"]
        split = t["worker_split_s"]
        total = sum(split.values())
        rows.append(
            {
                "workers": w,
                "images": s["counts"]["ok"],
                "evaluations": t["evaluations"],
                "wall_s": round(t["wall_s"], 2),
                "evaluations_per_s": round(t["compute_evaluations_per_s"], 1),
                "evaluations_per_s_with_startup": round(t["evaluations_per_s"], 1),
                "busy_share": round(t["worker_busy_share"], 3),
                "image_wall_s_mean": round(t["image_wall_s_mean"], 2),
                **{f"share_{k[:-2]}": round(v / total, 3) for k, v in split.items()},
                **{f"ms_per_eval_{k[:-2]}": round(1000 * v / t["evaluations"], 2) for k, v in split.items()},
            }
        )
    ray.shutdown()
    print(json.dumps(rows, indent=2))
    print(f"{args.set}: {seeds.seed_note(args.seed, 'generator seed')}; every object projected (hold_unmoved off)")
    print(
        f"{'workers':>8} {'evals/s':>9} {'wall s':>8} {'busy':>6} {'physics':>8} {'render':>8} {'likelih.':>8} "
        f"{'driver':>8}   (evals/s from the workers being up; busy: share of worker time evaluating)"
    )
    for r in rows:
        print(
            f"{r['workers']:>8} {r['evaluations_per_s']:>9} {r['wall_s']:>8} {r['busy_share']:>6.0%} "
            f"{r['share_physics']:>8.1%} {r['share_render']:>8.1%} {r['share_likelihood']:>8.1%} "
            f"{r['share_driver']:>8.1%}"
        )
    if args.set == "clutter":
        print(f"goal: 1000 evaluations/s on 2 workers ({args.set}, the default search)")
    if len(rows) > 1:
        print(
            f"speed-up {rows[0]['workers']} -> {rows[-1]['workers']} workers: "
            f"{rows[-1]['evaluations_per_s'] / rows[0]['evaluations_per_s']:.2f}x"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
