"""The catalogue job's per-annotation commit: a run killed mid-way leaves whole annotations (files,
then a journal line), a rerun skips them and ends with the catalogue of a run never killed; a
recording shows annotations that another worker extracted; rows failed by lost workers are retried."""

from __future__ import annotations

import json

import numpy as np
import pytest

from plausible.datasets import catalogue_io
from plausible.datasets.stroke_dataset import StrokeDataset
from plausible.jobs.catalogue import job as build_catalogue
from plausible.jobs.catalogue import recording as catalogue_recording
from plausible.jobs.catalogue.worker import CatalogueWorker, failure_row
from plausible.jobs.generate.strokes import StrokeGeneratorConfig, generate
from plausible.pipeline.catalogue.config import CatalogueConfig
from plausible.schemas import catalogue as S


class Killed(BaseException):
    """The job dying at a point of its choosing (no clean-up of its outputs, as SIGKILL)."""


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """4 generated annotations of boxes and cylinders, 2 per image (320x240)."""
    cfg = StrokeGeneratorConfig(
        annotations=4,
        kinds=("box", "cylinder"),
        objects_per_scene=(2, 2),
        width=320,
        height=240,
        min_pixels=150,
        seed=3,
    )
    return generate(tmp_path_factory.mktemp("data") / "strokes_commit", cfg, progress=False)


def _outputs(out) -> tuple[list[dict], dict[str, bytes]]:
    """Rows (less their wall times) and PLY bytes: what must not depend on how the run got there."""
    cat = catalogue_io.catalogue_dir(out)
    rows = [
        {k: v for k, v in r.items() if k != S.WALL_TIME_S}
        for r in catalogue_io.load_catalogue(catalogue_io.catalogue_path(out))
    ]
    return rows, {p.relative_to(cat).as_posix(): p.read_bytes() for p in sorted(cat.glob("*/*.ply"))}


@pytest.fixture(scope="module")
def undisturbed(dataset, tmp_path_factory, ray_local):
    out = tmp_path_factory.mktemp("undisturbed")
    build_catalogue.run(str(dataset), str(out), workers=2, recordings=False, progress=False)
    assert not catalogue_io.journal_path(out).exists()
    return _outputs(out)


def test_a_killed_run_leaves_whole_annotations_and_a_rerun_skips_them(dataset, undisturbed, tmp_path, monkeypatch):
    commit = catalogue_io.CatalogueWriter.commit

    def commit_twice_then_die(self, row):
        commit(self, row)
        if len(self.rows) == 2:
            raise Killed

    monkeypatch.setattr(catalogue_io.CatalogueWriter, "commit", commit_twice_then_die)
    monkeypatch.setattr(build_catalogue, "SAVE_EVERY_S", 1e9)  # the commits stay in the journal
    with pytest.raises(Killed):
        build_catalogue.run(str(dataset), str(tmp_path), workers=2, recordings=False, progress=False)
    monkeypatch.undo()
    # catalogue.parquet is as the run began (empty); the two commits are in the journal, with their files.
    assert catalogue_io.load_catalogue(catalogue_io.catalogue_path(tmp_path)) == []
    committed = build_catalogue.committed_rows(tmp_path)
    assert len(committed) == 2
    cat = catalogue_io.catalogue_dir(tmp_path)
    for r in committed.values():
        assert r[S.STATUS] == S.STATUS_OK and (cat / r[S.POINTS_PATH]).is_file() and (cat / r[S.MESH_PATH]).is_file()
    mtimes = {
        p: p.stat().st_mtime_ns for r in committed.values() for p in (cat / r[S.POINTS_PATH], cat / r[S.MESH_PATH])
    }
    with catalogue_io.journal_path(tmp_path).open("a") as f:
        f.write('{"annotation_id": "torn')  # a line the kill cut short: left out
    again = build_catalogue.run(str(dataset), str(tmp_path), workers=2, recordings=False, progress=False)
    assert again["counts"]["processed"] == 2 and again["counts"]["skipped"] == 2
    assert _outputs(tmp_path) == undisturbed
    assert all(p.stat().st_mtime_ns == t for p, t in mtimes.items())  # the committed ones were not redone
    assert not catalogue_io.journal_path(tmp_path).exists()


def test_the_journal_holds_what_catalogue_parquet_does_not_yet(tmp_path):
    item = {"annotation_id": "a", "scene_id": 1, "im_id": 0, "strokes": [("geometric", [[0, 0]] * 3)]}
    rows = [failure_row({**item, "annotation_id": aid}, "degenerate_hull", "flat", "d", 0) for aid in "abc"]
    writer = catalogue_io.CatalogueWriter(tmp_path, {}, save_every_s=1e9)
    writer.commit(rows[0])
    writer.commit(rows[1])
    journal = catalogue_io.journal_path(tmp_path)
    assert [json.loads(line)[S.ANNOTATION_ID] for line in journal.read_text().splitlines()] == ["a", "b"]
    assert catalogue_io.load_catalogue(catalogue_io.catalogue_path(tmp_path)) == []
    writer.save()  # catalogue.parquet now has them: the journal is emptied
    assert journal.read_text() == "" and len(catalogue_io.load_catalogue(catalogue_io.catalogue_path(tmp_path))) == 2
    writer.commit(rows[2])
    assert [r[S.ANNOTATION_ID] for r in catalogue_io.read_journal(journal)] == ["c"]
    assert catalogue_io.read_journal(journal)[0] == catalogue_io.canonical_row(rows[2])
    writer.close()
    assert not journal.exists()
    assert [r[S.ANNOTATION_ID] for r in catalogue_io.load_catalogue(catalogue_io.catalogue_path(tmp_path))] == [
        "a",
        "b",
        "c",
    ]


def test_a_recording_shows_annotations_another_worker_extracted(dataset, tmp_path, monkeypatch):
    items, _ = build_catalogue.collect_items(StrokeDataset(str(dataset)))
    key = (items[0]["scene_id"], items[0]["im_id"])
    first, second = [it for it in items if (it["scene_id"], it["im_id"]) == key]
    config = CatalogueConfig().to_dict()
    a = CatalogueWorker(str(dataset), "test", str(tmp_path / "a"), config, 0)  # its actor died after `first`
    b = CatalogueWorker(str(dataset), "test", str(tmp_path / "b"), config, 0)
    rows = [a.process(first), b.process(second)]
    assert all(r[S.STATUS] == S.STATUS_OK for r in rows)
    shown = {}
    write = catalogue_recording.write_image_recording
    monkeypatch.setattr(
        catalogue_recording, "write_image_recording", lambda *args: shown.update(args[-1]) or write(*args)
    )
    assert b.record(*key, *rows, items=[first, second]) is not None
    assert set(shown) == {first["annotation_id"], second["annotation_id"]}
    np.testing.assert_array_equal(
        shown[first["annotation_id"]]["extraction"].points_cam, a._kept[first["annotation_id"]]["extraction"].points_cam
    )
    assert not (catalogue_io.catalogue_dir(tmp_path / "b") / rows[0][S.POINTS_PATH]).exists()  # b wrote nothing of it


def test_rows_failed_by_a_lost_worker_are_tried_again(tmp_path):
    item = {"annotation_id": "a", "scene_id": 1, "im_id": 0, "strokes": []}
    lost = failure_row(item, "error", f"{build_catalogue.WORKER_FAILED}: ActorDiedError: gone", "d", 0)
    bug = failure_row(item, "error", "ValueError: a bug (extraction.py:1)", "d", 0)
    refused = failure_row(item, "no_geometric_stroke", "none", "d", 0)
    assert not build_catalogue._is_done(lost, tmp_path, "d", 0)
    assert build_catalogue._is_done(bug, tmp_path, "d", 0) and build_catalogue._is_done(refused, tmp_path, "d", 0)
    assert not build_catalogue._is_done(refused, tmp_path, "other digest", 0)
