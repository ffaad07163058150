"""The estimate job on a sequence dataset, on a real 2-worker Ray and real pybullet and pyrender: frames in
order, each tracked from the last one (far fewer evaluations), present and event columns, no BOP row for an
instance away, a rerun that starts a scene's first frame left from its last committed frame, and
``--sequence off``."""

import json
from dataclasses import replace

import numpy as np
import pyarrow.parquet as pq
import pytest

from plausible.datasets import results_io
from plausible.jobs.estimate import job
from plausible.schemas import estimates as S

FRAMES = 5  # the shared run's (tests/conftest.py: SEQUENCE_FRAMES)
CONFIG = job.build_config("pipf", 0, 16, 2)  # the shared run's (tests/conftest.py sequence_run)


@pytest.fixture(scope="module")
def dataset(sequence_run):
    return sequence_run[0]


def _rows(out) -> dict[int, list[dict]]:
    by_frame: dict[int, list[dict]] = {}
    for r in pq.read_table(out / "estimates").to_pylist():
        by_frame.setdefault(r[S.IM_ID], []).append(r)
    return by_frame


@pytest.fixture(scope="module")
def tracked(sequence_run):
    return sequence_run[1], sequence_run[2]


def test_the_frames_are_tracked_in_order_with_events(tracked, dataset):
    out, summary = tracked
    assert summary["sequence"] is True and summary["counts"]["ok"] == FRAMES
    rows = _rows(out)
    first = rows[0][0][S.EVALUATIONS]
    for im_id in range(1, FRAMES):  # every later frame starts from the one before: a small search
        assert rows[im_id][0][S.EVALUATIONS] < first / 3
    assert {r[S.EVENT] for r in rows[0]} == {"none"}
    events = json.loads((dataset / "test" / "000001" / "scene_events.json").read_text())
    truth = {(int(i), e["obj_id"], e["event"]) for i, evs in events.items() for e in evs}
    found = {(i, r[S.OBJ_ID], r[S.EVENT]) for i, rs in rows.items() for r in rs if r[S.EVENT] != "none"}
    assert len(truth & found) >= len(truth) // 2  # a budget this small still finds most
    for rs in rows.values():
        for r in rs:
            assert r[S.EVENT] in S.EVENTS
            assert (r[S.R_M2C] is None) == (not r[S.PRESENT])
            assert not r[S.CORRECTED] or r[S.EVENT] == "none"  # a correction is no event
            sure = r[S.EVENT_CONFIDENCE]
            assert (sure is None) if r[S.EVENT] == "none" else (sure is None or 0.0 < sure < 1.0 + 1e-12)
    sure = [r[S.EVENT_CONFIDENCE] for rs in rows.values() for r in rs if (r[S.IM_ID], r[S.OBJ_ID], r[S.EVENT]) in truth]
    assert sure and all(c is not None and c >= 0.5 for c in sure)  # a change found scores at least as it undone


def test_instances_away_have_no_bop_row(tracked, dataset):
    out, _ = tracked
    rows = _rows(out)
    csv = results_io.load_bop_csv(results_io.bop_csv_path(out, "pipf", dataset.name, "test"))
    present = sum(r[S.PRESENT] for rs in rows.values() for r in rs)
    assert len(csv) == present
    away = {(i, r[S.OBJ_ID]) for i, rs in rows.items() for r in rs if not r[S.PRESENT]}
    assert not away & {(r["im_id"], r["obj_id"]) for r in csv}


def test_the_scene_recording_follows_the_frames(tracked):
    import subprocess
    import sys
    from pathlib import Path

    from rerun.chunk import RrdReader

    from plausible.jobs.estimate import sequence_recording as SR

    out, _ = tracked
    path = SR.sequence_recording_path(out, 1)
    rerun = Path(sys.executable).parent / "rerun"
    assert subprocess.run([str(rerun), "rrd", "verify", str(path)], capture_output=True).returncode == 0
    assert len(list((out / "recordings").glob("000001_0000*.rrd"))) == FRAMES  # and one per frame
    reader = RrdReader(path)
    frames, texts = set(), []
    for chunk in reader.stream(store=reader.recordings()[0]).to_chunks():
        rb = chunk.to_record_batch()
        if SR.FRAME in rb.schema.names:
            frames |= set(rb.column(SR.FRAME).to_pylist())
        if str(chunk.entity_path).lstrip("/") == SR.EVENTS:
            texts += [t[0] for t in rb.column("TextLog:text").to_pylist()]
    assert frames == set(range(FRAMES))
    assert len(texts) == FRAMES and texts[0] == "frame 0: no change"
    rows = _rows(out)
    for i in range(1, FRAMES):  # the log says what the rows say
        for r in rows[i]:
            if r[S.EVENT] != "none":
                assert f"obj {r[S.OBJ_ID]} {r[S.EVENT]}" in texts[i]


def test_a_rerun_starts_from_the_last_committed_frame(tracked, dataset, tmp_path, ray_local):
    out_full, _ = tracked
    out = tmp_path / "resumed"
    job.run(str(dataset), str(out), CONFIG, workers=2, progress=False, recordings="none", limit=3)
    summary = job.run(str(dataset), str(out), CONFIG, workers=2, progress=False, recordings="none")
    assert summary["counts"] == {"ok": FRAMES - 3, "error": 0, "skipped": 3}
    full, resumed = _rows(out_full), _rows(out)
    first = full[0][0][S.EVALUATIONS]
    assert resumed[3][0][S.EVALUATIONS] < first / 3  # tracked from frame 2's committed rows
    for a, b in zip(sorted(full[3], key=lambda r: r[S.OBJ_ID]), sorted(resumed[3], key=lambda r: r[S.OBJ_ID])):
        assert a[S.PRESENT] == b[S.PRESENT]
        if a[S.PRESENT]:
            assert np.linalg.norm(np.subtract(a[S.T_M2C_MM], b[S.T_M2C_MM])) < 10.0


def test_sequence_off_estimates_every_frame_alone(dataset, tmp_path, ray_local):
    small = job.build_config("pipf", 0, 8, 1)  # every frame alone is a full search: a smaller one (no support tree)
    config = replace(small, sequence=replace(small.sequence, mode="off"), tree=replace(small.tree, beam=0))
    summary = job.run(
        str(dataset), str(tmp_path / "alone"), config, workers=2, progress=False, recordings="none", limit=2
    )
    rows = _rows(tmp_path / "alone")
    assert summary["sequence"] is False
    assert all(r[S.PRESENT] and r[S.EVENT] == "none" for rs in rows.values() for r in rs)
    assert rows[1][0][S.EVALUATIONS] > rows[0][0][S.EVALUATIONS] / 3  # a full search, not a track


def test_the_overlays_draw_the_instances_present(tracked, dataset):
    from plausible.jobs.evaluate import overlay

    out, _ = tracked
    paths = overlay.run(str(dataset), str(out))
    assert len(paths) == FRAMES and all(p.stat().st_size > 0 for p in paths)
    rows = _rows(out)
    lines = overlay.legend_lines([r for r in rows[1] if r[S.PRESENT]], {})
    assert len(lines) == sum(r[S.PRESENT] for r in rows[1])
    moved = [r for r in rows[1] if r[S.PRESENT] and r[S.EVENT] != "none"]
    assert sum(f"({r[S.EVENT]})" in ln for r in moved for ln in lines) == len(moved)


def test_a_tracked_frame_fits_no_pose_hypotheses_unless_asked(tracked, dataset):
    from plausible.datasets.dataset import Dataset
    from plausible.jobs.estimate import sequence, steps
    from plausible.pipeline.types import ImageKey

    out, _ = tracked
    ds = Dataset(dataset)
    models = steps.ModelCache(ds)
    rows = [r for r in _rows(out)[0] if r[S.STATUS] == "ok"]
    key = ImageKey(1, 1)
    insts = steps.image_evidence(ds, key, CONFIG, models.get).models
    prior = sequence.priors_from_rows({ImageKey(1, 0): rows}, lambda k: insts)[1][1]
    plain = steps.prepare_image(ds, key, CONFIG, models, prior, sequence=True)
    asked = replace(CONFIG, sequence=replace(CONFIG.sequence, hypotheses=True))
    fitted = steps.prepare_image(ds, key, asked, models, prior, sequence=True)
    assert plain.estimator.phase == "carry" and plain.estimator.hyps is None  # its relocations fit the free points
    assert fitted.estimator.hyps is not None
