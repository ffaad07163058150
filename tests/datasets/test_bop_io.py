import numpy as np
import pytest
import trimesh

from plausible.datasets import bop_io
from plausible.datasets.bop_io import CameraRecord, DatasetError, GtInstance


def test_camera_gt_targets_roundtrip_in_mm(tmp_path):
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    cams = {0: CameraRecord(K, 0.1, np.eye(3), np.array([0.01, 0.02, 0.5])), 3: CameraRecord(K, 1.0)}
    bop_io.save_scene_camera(tmp_path / "c.json", cams)
    raw = (tmp_path / "c.json").read_text()
    assert "500.0" in raw and '"cam_t_w2c": [\n      10.0' in raw
    back = bop_io.load_scene_camera(tmp_path / "c.json")
    assert np.allclose(back[0].t_w2c_m, [0.01, 0.02, 0.5]) and back[3].R_w2c is None
    gt = {0: [GtInstance(4, np.eye(3), np.array([0.1, 0.0, 1.0]))]}
    bop_io.save_scene_gt(tmp_path / "g.json", gt)
    assert np.allclose(bop_io.load_scene_gt(tmp_path / "g.json")[0][0].t_m2c_m, [0.1, 0, 1])
    bop_io.save_targets(tmp_path / "t.json", [{"scene_id": 1, "im_id": 0, "obj_id": 2, "inst_count": 1}])
    assert bop_io.load_targets(tmp_path / "t.json")[0]["obj_id"] == 2


def test_depth_png_roundtrip_with_scale(tmp_path):
    d = np.array([[0.0, 0.5], [1.2345, 3.0]], dtype=np.float32)
    bop_io.save_depth(tmp_path / "d.png", d, 0.1)
    assert np.allclose(bop_io.load_depth(tmp_path / "d.png", 0.1), d, atol=1e-4)


def test_mesh_roundtrip_converts_units(tmp_path):
    bop_io.save_mesh(tmp_path / "m.ply", trimesh.creation.box((0.1, 0.2, 0.3)))
    raw = trimesh.load(tmp_path / "m.ply", process=False)
    assert np.allclose(raw.extents, [100, 200, 300])
    assert np.allclose(bop_io.load_mesh(tmp_path / "m.ply").extents, [0.1, 0.2, 0.3])


@pytest.mark.parametrize("content, message", [(b"garbage", "not a readable PNG"), (None, "file not found")])
def test_bad_depth_names_the_file(tmp_path, content, message):
    p = tmp_path / "depth" / "000000.png"
    p.parent.mkdir()
    if content is not None:
        p.write_bytes(content)
    with pytest.raises(DatasetError, match=message) as e:
        bop_io.load_depth(p, 1.0)
    assert str(p) in str(e.value)


def test_bad_json_fields_name_file_and_field(tmp_path):
    p = tmp_path / "scene_camera.json"
    p.write_text('{"0": {"cam_K": [1, 2, 3], "depth_scale": 1}}')
    with pytest.raises(DatasetError, match="cam_K must be 9"):
        bop_io.load_scene_camera(p)
    p.write_text("{not json")
    with pytest.raises(DatasetError, match="not valid JSON"):
        bop_io.load_scene_camera(p)
