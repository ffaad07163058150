"""Measurement on manipulation sequences: tracking frame by frame against every frame alone (issue 24).

    python -m bench.bench_sequences [--seed 1000] [--scenes 3] [--frames 10] [--objects 4]
        [--width 640 --height 480] [--camera fixed|moving] [--workers 2] [--particles N --iterations T]
        [--method pipf] [--config FILE.json] [--out out/bench-sequences] [--dataset DIR] [--reuse] [--per-frame]
        [--distractors] [--runs tracked,alone]

Generates a sequence dataset (``plausible generate sequences``), cached under
``data/bench-sequences/`` (reused when its ``dataset_info.json`` says it was generated with the
same options), runs ``plausible estimate`` on it twice, ``--sequence on`` (each frame from the
previous frame's scene) and ``--sequence off`` (every frame alone), with the same workers and
budget (and ``--config`` file, passed to both), evaluates both (``plausible evaluate``, without
the physics and search-gap checks), and prints a markdown table, also written to ``OUT/bench_sequences.md``:

per run, over the frames after each scene's first (the first frame is estimated alone in both
runs), the matched instances' mean position error (cm) and symmetric rotation error (deg), the
share within 1 cm and 5 deg of every instance counted: every one the frames' ground truth holds
and every one reported present that it does not, so that an instance reported away when present,
one reported present when away and one of a failed frame each count as wrong; the mean particle
evaluations, work seconds and latency per frame (the estimates' ``evaluations``, ``time_s`` and
``latency_s`` columns: the latency from starting the frame to its estimate, waits included)
and their ratio tracked / alone, the wall time of the whole estimation job (Ray's start
included), and the presence errors (instances reported present that the frame's ground truth
does not hold, instances it holds reported away, instances of frames that failed);
then the tracked run's event detection per event kind and per action (precision and recall; an
event is detected only in the frame it happens: one reported a frame late counts as a miss and
an invented event). ``--per-frame`` adds one line per frame of each scene.

This measures; it does not tune: the generator's seed is a held-out one (1000-1999,
:mod:`bench.seeds`) unless ``--seed`` says otherwise, and the page says which. ``--reuse`` keeps
the runs already in OUT (the job skips the frames done) and only evaluates again.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np

from bench import seeds
from plausible.datasets import results_io
from plausible.datasets.dataset import Dataset
from plausible.jobs.evaluate import poses as evaluate_poses
from plausible.jobs.generate import sequences as gen
from plausible.pipeline.evaluation import events
from plausible.pipeline.synth.sequences import SequenceConfig

RUNS = {"tracked": "on", "alone": "off"}  # run name -> --sequence


def dataset_tag(args) -> str:
    """The cached dataset's folder name: every option it was generated with."""
    return (
        f"seq{args.seed}-s{args.scenes}-f{args.frames}-k{args.objects}-{args.width}x{args.height}"
        + ("" if args.camera == "fixed" else f"-{args.camera}")
        + ("-distractors" if args.distractors else "")
    )


def box_range(text: str) -> tuple[int, int]:
    """``N`` or ``lo-hi`` as an inclusive (lo, hi) of boxes per scene."""
    lo, _, hi = str(text).partition("-")
    return int(lo), int(hi or lo)


def dataset(args) -> Path:
    """The sequence dataset of ``args`` (``--dataset``, else ``data/bench-sequences/<tag>``),
    generated unless it is there with the same generator options."""
    root = Path(args.dataset or Path("data") / "bench-sequences" / dataset_tag(args))
    want = {
        "seed": args.seed,
        "scenes": args.scenes,
        "objects": list(box_range(args.objects)),
        "frames": [args.frames, args.frames],
        "camera": args.camera,
        "width": args.width,
        "height": args.height,
        "distractors": args.distractors,
    }
    info = root / "dataset_info.json"
    if info.exists():
        gen_opts = json.loads(info.read_text()).get("generator", {})
        if all(gen_opts.get(k) == v for k, v in want.items()):
            return root
    print(f"generating {root}", file=sys.stderr)
    cfg = gen.SequenceGeneratorConfig(
        scenes=args.scenes,
        objects=box_range(args.objects),
        seed=args.seed,
        camera=args.camera,
        width=args.width,
        height=args.height,
        distractors=args.distractors,
        sequence=SequenceConfig(frames=(args.frames, args.frames)),
    )
    return gen.generate(root, cfg, progress=False)


def estimate(data: Path, out: Path, sequence: str, args) -> float:
    """``plausible estimate --sequence on|off`` on ``data`` into ``out`` (:func:`bench.bench_clutter.estimate`);
    returns its wall time (s)."""
    from bench.bench_clutter import estimate as run_estimate

    config = ("--config", str(args.config)) if args.config else ()
    return run_estimate(data, out, args, ("--sequence", sequence, *config))


def _mean(xs) -> float:
    return float(np.mean(xs)) if len(xs) else float("nan")


def frame_work(estimates: dict[tuple[int, int], list[dict]]) -> dict[tuple[int, int], dict]:
    """Per frame estimated (``ok``), its ``evaluations`` and ``time_s`` (the same on each of its rows;
    an instance away has no evaluations) and its reported events ``[(obj_id, event)]``."""
    out = {}
    for key, rows in estimates.items():
        ok = [r for r in rows if r["status"] == "ok"]
        if not ok:
            continue
        evals = [r["evaluations"] for r in ok if r.get("evaluations") is not None]
        out[key] = {
            "evaluations": int(max(evals)) if evals else 0,
            "time_s": float(ok[0]["time_s"]),
            "latency_s": float(ok[0].get("latency_s") or float("nan")),
            "events": [(r["obj_id"], r["event"]) for r in ok if r.get("event") in events.EVENT_KINDS],
        }
    return out


def first_frames(keys) -> set[tuple[int, int]]:
    """The first frame (lowest im_id) of each scene among ``keys``."""
    first: dict = {}
    for s, i in keys:
        first[s] = min(i, first.get(s, i))
    return {(s, i) for s, i in first.items()}


def held_instances(data: Path) -> dict[tuple[int, int], list[int]]:
    """``(scene_id, im_id) -> obj_ids`` of the instances each frame of the dataset holds (its ``scene_gt``)."""
    from plausible.datasets import bop_io

    ds = Dataset(data)
    out = {}
    for key in ds.image_keys():
        gt = bop_io.load_scene_gt(ds.scene_dir(key.scene_id) / "scene_gt.json").get(key.im_id, [])
        out[(key.scene_id, key.im_id)] = [g.obj_id for g in gt]
    return out


def instance_counts(held: dict, estimates: dict, instances: list[dict]) -> dict:
    """Of the frames ``held`` (``(scene_id, im_id) -> obj_ids`` in the truth), the run's ``estimates``
    rows and the matched ``instances`` (the evaluation's): the presence counts
    (:func:`plausible.pipeline.evaluation.events.presence_summary`: ``present_not_in_truth``,
    ``away_in_truth``, ``unreported``), ``matched``, ``within`` (matched within 1 cm and 5 deg) and
    ``counted``: every instance the truth holds plus every one reported present that it does not
    (``truth_instances + present_not_in_truth``), the share's denominator, in which an instance
    reported away, one of a failed frame and one invented are wrong."""
    rows = [r for k in held for r in estimates.get(k, [])]
    presence = events.presence_summary(held, rows)
    inst = [x for x in instances if (x["scene_id"], x["im_id"]) in held]
    within = sum((x["position_error_cm"] < 1.0) and (x["rotation_error_deg"] < 5.0) for x in inst)
    return {
        **{k: presence[k] for k in ("truth_instances", "present_not_in_truth", "away_in_truth", "unreported")},
        "matched": len(inst),
        "within": within,
        "counted": presence["truth_instances"] + presence["present_not_in_truth"],
    }


def run_figures(report: dict, estimates: dict[tuple[int, int], list[dict]], held: dict) -> dict:
    """A run's figures over the frames after each scene's first (of the truth ``held``,
    :func:`held_instances`): the matched instances' mean errors, the share within 1 cm and 5 deg of
    every instance counted (:func:`instance_counts`), the presence errors, evaluations and work
    seconds per frame estimated; and the first frames' evaluations and seconds."""
    work = frame_work(estimates)
    first = first_frames(held)
    later = {k: v for k, v in held.items() if k not in first}
    inst = [x for x in report["instances"] if (x["scene_id"], x["im_id"]) in later]
    counts = instance_counts(later, estimates, inst)
    frames = [w for k, w in work.items() if k in later]
    return {
        "frames": len(later),
        "failed": sum(k not in work for k in later),
        **counts,
        "position_cm": _mean([x["position_error_cm"] for x in inst]),
        "rotation_deg": _mean([x["rotation_error_deg"] for x in inst]),
        "within_share": counts["within"] / counts["counted"] if counts["counted"] else float("nan"),
        "evaluations": _mean([w["evaluations"] for w in frames]),
        "time_s": _mean([w["time_s"] for w in frames]),
        "latency_s": _mean([w["latency_s"] for w in frames]),
        "first_evaluations": _mean([w["evaluations"] for k, w in work.items() if k in first]),
        "first_time_s": _mean([w["time_s"] for k, w in work.items() if k in first]),
    }


def _n(n: int, noun: str) -> str:
    return f"{n} {noun}" + ("" if n == 1 else "es" if noun.endswith("x") else "s")


def _f(x: float, fmt: str) -> str:
    return "-" if x is None or x != x else format(x, fmt)  # NaN / None: nothing to count


def _ratio(a: float, b: float) -> float:
    return a / b if b and a == a and b == b else float("nan")


def runs_table(figures: dict[str, dict], walls: dict[str, float]) -> str:
    """One row per run and one of the ratios tracked / alone."""
    lines = [
        "| run | frames after the first | instances counted (in truth + invented) | matched | pos. cm | rot. deg "
        "| within 1 cm & 5 deg (of all counted) | evaluations / frame | work s / frame | latency s / frame "
        "| wall s (whole run) "
        "| present, not in truth | in truth, reported away | in truth, no row (failed) |",
        "|" + "---|" * 14,
    ]
    for name, f in figures.items():
        failed = f" ({f['failed']} failed)" if f["failed"] else ""
        lines.append(
            f"| {name} | {f['frames']}{failed} | {f['counted']} | {f['matched']} | {_f(f['position_cm'], '.2f')} "
            f"| {_f(f['rotation_deg'], '.1f')} | {_f(f['within_share'], '.0%')} ({f['within']} / {f['counted']}) "
            f"| {_f(f['evaluations'], '.0f')} | {_f(f['time_s'], '.2f')} | {_f(f['latency_s'], '.2f')} "
            f"| {walls[name]:.0f} "
            f"| {f['present_not_in_truth']} | {f['away_in_truth']} | {f['unreported']} |"
        )
    if {"tracked", "alone"} <= set(figures):
        t, a = figures["tracked"], figures["alone"]
        lines.append(
            f"| tracked / alone | | | | | | | {_f(_ratio(t['evaluations'], a['evaluations']), '.2f')} "
            f"| {_f(_ratio(t['time_s'], a['time_s']), '.2f')} | {_f(_ratio(t['latency_s'], a['latency_s']), '.2f')} "
            f"| {_f(_ratio(walls['tracked'], walls['alone']), '.2f')} "
            "| | | |"
        )
    return "\n".join(lines)


def events_table(summary: dict) -> str:
    """The tracked run's event detection per kind, per action and over all."""
    lines = ["| event | truth | tp | fp | fn | precision | recall |", "|" + "---|" * 7]
    groups = [*summary["by_event"].items(), *((f"[{a}]", c) for a, c in summary["by_action"].items())]
    for name, c in [*groups, ("all", summary["all"])]:
        lines.append(
            f"| {name} | {c['truth']} | {c['tp']} | {c['fp']} | {c['fn']} "
            f"| {_f(c['precision'], '.0%')} | {_f(c['recall'], '.0%')} |"
        )
    return "\n".join(lines)


def per_frame_table(truth_events: list[dict], reports: dict[str, dict], estimates: dict[str, dict]) -> str:
    """One line per frame: the events that happened, those the tracked run reported, and per run the
    errors of the matched instances, the evaluations and the work seconds."""
    names = list(reports)
    head = "| scene | frame | events | reported (tracked) |" + "".join(
        f" {n} pos. cm / rot. deg | {n} evaluations | {n} s |" for n in names
    )
    lines = [head, "|" + "---|" * (4 + 3 * len(names))]
    work = {n: frame_work(estimates[n]) for n in names}
    keys = sorted(set().union(*(set(estimates[n]) for n in names)))
    happened: dict = {}
    for e in truth_events:
        happened.setdefault((e["scene_id"], e["im_id"]), []).append(f"{e['obj_id']} {e['event']} ({e['action']})")
    for key in keys:
        tracked = work.get("tracked", {}).get(key, {}).get("events", [])
        cells = [
            str(key[0]),
            str(key[1]),
            ", ".join(happened.get(key, [])) or "-",
            ", ".join(f"{o} {e}" for o, e in tracked) or "-",
        ]
        for n in names:
            inst = [x for x in reports[n]["instances"] if (x["scene_id"], x["im_id"]) == key]
            w = work[n].get(key)
            cells.append(
                f"{_f(_mean([x['position_error_cm'] for x in inst]), '.2f')} / "
                f"{_f(_mean([x['rotation_error_deg'] for x in inst]), '.1f')}"
            )
            cells += [str(w["evaluations"]) if w else "failed", f"{w['time_s']:.2f}" if w else "-"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    """The bench's options."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="out/bench-sequences", help="where the runs and bench_sequences.md go")
    ap.add_argument("--dataset", default=None, help="the sequence dataset (default data/bench-sequences/<options>)")
    ap.add_argument(
        "--seed", type=int, default=seeds.DEFAULT, help="the generator's seed (held out: 1000-1999; tuning: 0-999)"
    )
    ap.add_argument("--scenes", type=int, default=3, help="scenes (one sequence each)")
    ap.add_argument("--frames", type=int, default=10, help="frames per scene")
    ap.add_argument("--objects", default="4", help="boxes per scene: N or lo-hi (drawn per scene)")
    ap.add_argument("--distractors", action="store_true", help="unlisted distractors beside the boxes in some scenes")
    ap.add_argument(
        "--runs", default="tracked,alone", help="which runs: tracked (frame by frame), alone (every frame alone)"
    )
    ap.add_argument("--width", type=int, default=640, help="image width (px)")
    ap.add_argument("--height", type=int, default=480, help="image height (px)")
    ap.add_argument("--camera", choices=gen.CAMERAS, default="fixed", help="fixed, or moving (orbiting slowly)")
    ap.add_argument("--method", default="pipf")
    ap.add_argument("--run-seed", type=int, default=0, help="the estimator's seed")
    ap.add_argument("--workers", type=int, default=2, help="Ray workers of both runs")
    ap.add_argument("--particles", type=int, default=None, help="passed to plausible estimate (default: its own)")
    ap.add_argument("--iterations", type=int, default=None, help="passed to plausible estimate (default: its own)")
    ap.add_argument("--config", default=None, help="passed to plausible estimate: a FILE.json of overrides")
    ap.add_argument("--reuse", action="store_true", help="keep the runs already in OUT")
    ap.add_argument("--per-frame", action="store_true", help="also one line per frame")
    return ap


def main(argv: list[str] | None = None) -> int:
    """Generate (or reuse), estimate tracked and alone (``--runs``), evaluate, print and write the tables;
    2 when ``--runs`` names an unknown run or leaves out the tracked one."""
    args = build_parser().parse_args(argv)
    wanted = [r.strip() for r in args.runs.split(",") if r.strip()]
    unknown = sorted(set(wanted) - set(RUNS))
    if unknown or "tracked" not in wanted:
        print(f"--runs {args.runs}: runs are {', '.join(RUNS)}, tracked among them", file=sys.stderr)
        return 2
    seeds.warn_unless_held_out(args.seed, "generator seed")
    out = Path(args.out)
    data = dataset(args)
    held = held_instances(data)
    walls, reports, estimates, figures = {}, {}, {}, {}
    for name, sequence in ((n, RUNS[n]) for n in wanted):
        run = out / name
        if not args.reuse and run.exists():
            shutil.rmtree(run)  # the job would skip the frames done by another dataset's run
        walls[name] = estimate(data, run, sequence, args)
        reports[name] = evaluate_poses.evaluate(str(data), str(run), args.method, plausibility=False, search_gap=False)
        estimates[name] = results_io.estimates_by_image(run)
        figures[name] = run_figures(reports[name], estimates[name], held)
    budget = f"particles {args.particles or 'default'}, iterations {args.iterations or 'default'}"
    budget += f", config {args.config}" if args.config else ""
    t, a = figures["tracked"], figures.get("alone", figures["tracked"])
    parts = [
        f"# Sequences: tracked vs every frame alone, seed {args.seed}, {_n(args.scenes, 'scene')} x "
        f"{_n(args.frames, 'frame')}, {args.objects} boxes" + (", distractors" if args.distractors else ""),
        f"\n{seeds.seed_note(args.seed, 'generator seed')}; method {args.method}, {budget}, "
        f"{args.workers} workers, run seed {args.run_seed}, "
        f"{args.width}x{args.height}, camera {args.camera}; dataset {data}",
        "\nFrames after each scene's first (the first is estimated alone in both runs: "
        f"{_f(t['first_evaluations'], '.0f')} / {_f(a['first_evaluations'], '.0f')} evaluations, "
        f"{_f(t['first_time_s'], '.2f')} / {_f(a['first_time_s'], '.2f')} s tracked / alone); "
        "every instance the truth holds and every one reported present that it does not is counted, "
        "wrong when reported away, invented or of a failed frame; wall time of the whole job, Ray's start included.\n",
        runs_table(figures, walls),
    ]
    if "events" in reports["tracked"]:
        ev = reports["tracked"]["events"]
        parts += [
            "\n## Events of the tracked run\n",
            "Detected only in the frame they happen: an event reported one frame late counts as a miss (fn) "
            f"and an invented event (fp) ({ev['late']} such here); an invented event counts under its "
            "frame's action ([none]: nothing happened in that frame).\n",
            events_table(ev),
        ]
    if args.per_frame:
        happened = events.truth_events(evaluate_poses.scene_events(Dataset(data)))
        parts += ["\n## Per frame\n", per_frame_table(happened, reports, estimates)]
    text = "\n".join(parts) + "\n"
    print(text, end="")
    out.mkdir(parents=True, exist_ok=True)
    path = out / "bench_sequences.md"
    path.write_text(text)
    print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
