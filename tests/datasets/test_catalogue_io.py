"""Catalogue files: Parquet rows validated on write and read, point PLYs in mm, meshes."""

import numpy as np
import pyarrow.parquet as pq
import pytest
import trimesh

from plausible.datasets import catalogue_io
from plausible.datasets.bop_io import DatasetError
from plausible.schemas import catalogue as S


def _ok_row(aid="000001_000000_00"):
    return {
        S.ANNOTATION_ID: aid,
        S.SCENE_ID: 1,
        S.IM_ID: 0,
        S.OBJ_ID: 2,
        S.STATUS: S.STATUS_OK,
        S.N_GEOMETRIC: 2,
        S.N_SYMMETRY: 1,
        S.N_SEGMENT: 100,
        S.N_POINTS: 500,
        S.POINTS_PATH: "points/x.ply",
        S.MESH_PATH: "meshes/x.ply",
        S.MESH_METHOD: "shell",
        S.WATERTIGHT: True,
        S.VOLUME_MM3: 1000.0,
        S.CENTROID_MM: [1.0, 2.0, 3.0],
        S.MASS_KG: 0.1,
        S.BBOX_SIZE_MM: [1.0, 2.0, 3.0],
        S.PRINCIPAL_AXES: list(np.eye(3).reshape(-1)),
        S.SYMMETRY_PLANES: [{"normal": [0.0, 0.0, 1.0], "offset_mm": -5.0, "straight": True}],
        S.WARNINGS: ["w"],
        S.WALL_TIME_S: 1.5,
        S.CONFIG_DIGEST: "abc",
        S.SEED: 0,
    }


def _failed_row(aid="000001_000000_01"):
    return {
        S.ANNOTATION_ID: aid,
        S.SCENE_ID: 1,
        S.IM_ID: 0,
        S.STATUS: S.STATUS_FAILED,
        S.FAILURE: "degenerate_hull",
        S.REASON: "flat",
        S.N_GEOMETRIC: 1,
        S.N_SYMMETRY: 0,
        S.WALL_TIME_S: 0.1,
        S.CONFIG_DIGEST: "abc",
        S.SEED: 0,
    }


def test_catalogue_round_trip_with_failed_rows(tmp_path):
    path = tmp_path / "catalogue.parquet"
    catalogue_io.save_catalogue(path, [_failed_row(), _ok_row()])
    rows = catalogue_io.load_catalogue(path)
    assert [r[S.ANNOTATION_ID] for r in rows] == ["000001_000000_00", "000001_000000_01"]
    assert rows[0][S.SYMMETRY_PLANES][0]["offset_mm"] == -5.0
    assert rows[1][S.CENTROID_MM] is None and rows[1][S.FAILURE] == "degenerate_hull"
    assert pq.read_table(path).schema.equals(S.CATALOGUE_SCHEMA)


@pytest.mark.parametrize(
    "change, message",
    [
        ({S.CENTROID_MM: [1.0, 2.0]}, "must hold 3"),
        ({S.STATUS: "meh"}, "unknown status"),
        ({S.MESH_PATH: None}, "lacks"),
        ({S.FAILURE: "degenerate_hull"}, "ok rows have no failure"),
    ],
)
def test_invalid_rows_are_refused_and_nothing_is_written(tmp_path, change, message):
    path = tmp_path / "catalogue.parquet"
    with pytest.raises(S.SchemaError, match=message):
        catalogue_io.save_catalogue(path, [{**_ok_row(), **change}])
    assert not path.exists() and not list(tmp_path.iterdir())


def test_failed_rows_need_a_known_code_and_ids_are_unique(tmp_path):
    with pytest.raises(S.SchemaError, match="failure code"):
        catalogue_io.save_catalogue(tmp_path / "c.parquet", [{**_failed_row(), S.FAILURE: "oops"}])
    with pytest.raises(S.SchemaError, match="repeated"):
        catalogue_io.save_catalogue(tmp_path / "c.parquet", [_ok_row("a"), _ok_row("a")])


def test_a_bad_catalogue_file_is_a_dataset_error(tmp_path):
    p = tmp_path / "catalogue.parquet"
    p.write_bytes(b"not parquet")
    with pytest.raises(DatasetError, match="not a readable Parquet"):
        catalogue_io.load_catalogue(p)


def test_points_round_trip_in_mm(tmp_path):
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.1, 0.1, (100, 3)) + [0, 0, 0.6]
    nrm = rng.normal(size=(100, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    src = rng.integers(0, 4, 100).astype(np.uint8)
    path = tmp_path / "points" / "a.ply"
    catalogue_io.save_points(path, pts, nrm, source=src)
    pc = catalogue_io.load_points(path)
    assert np.allclose(pc.points_m, pts, atol=1e-6) and np.allclose(pc.normals, nrm, atol=1e-6)
    assert np.array_equal(pc.source, src) and pc.colors is None
    tm = trimesh.load(path)  # other tools read it, in mm
    assert np.allclose(np.asarray(tm.vertices), pts * 1000, atol=1e-3)


def test_mesh_round_trip(tmp_path):
    box = trimesh.creation.box((0.1, 0.2, 0.3))
    path = tmp_path / "meshes" / "a.ply"
    catalogue_io.save_mesh(path, box.vertices, box.faces)
    back = catalogue_io.load_mesh(path)
    assert back.is_watertight and back.volume == pytest.approx(0.006)
