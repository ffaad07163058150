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


def test_camera_json_roundtrip(tmp_path):
    import json

    K = np.array([[572.4, 0, 319.5], [0, 573.6, 239.5], [0, 0, 1]])
    bop_io.save_camera_json(tmp_path / "camera.json", bop_io.DatasetCamera(K, 640, 480, 0.1))
    raw = json.loads((tmp_path / "camera.json").read_text())
    assert raw == {"cx": 319.5, "cy": 239.5, "depth_scale": 0.1, "fx": 572.4, "fy": 573.6, "height": 480, "width": 640}
    back = bop_io.load_camera_json(tmp_path / "camera.json")
    assert np.allclose(back.K, K) and (back.width, back.height, back.depth_scale) == (640, 480, 0.1)
    (tmp_path / "bad.json").write_text('{"fx": 1, "fy": 1, "cx": 0, "cy": 0, "width": 640}')
    with pytest.raises(DatasetError, match="lacks 'height'"):
        bop_io.load_camera_json(tmp_path / "bad.json")


def test_mask_png_is_8_bit_0_or_255_and_roundtrips(tmp_path):
    from PIL import Image

    m = np.zeros((4, 5), bool)
    m[1:3, 2:4] = True
    path = bop_io.mask_path(tmp_path / "000001", 0, 3, visib=True)
    assert path == tmp_path / "000001" / "mask_visib" / "000000_000003.png"
    bop_io.save_mask(path, m)
    with Image.open(path) as im:
        assert im.mode == "L" and sorted(np.unique(np.array(im))) == [0, 255]
    assert np.array_equal(bop_io.load_mask(path), m)
    assert bop_io.mask_path(tmp_path, 2, 1) == tmp_path / "mask" / "000002_000001.png"


def test_bbox_and_gt_info_follow_calc_gt_info():
    assert bop_io.bbox_xywh(np.zeros((3, 3), bool)) == [-1, -1, -1, -1]
    one = np.zeros((3, 4), bool)
    one[2, 1] = True
    assert bop_io.bbox_xywh(one) == [1, 2, 0, 0]  # BOP: w = x_max - x_min
    mask = np.zeros((6, 8), bool)
    mask[0:3, 0:4] = True  # cut by the top and left borders
    visib = mask.copy()
    visib[:, 0] = False
    valid = np.ones_like(mask)
    valid[0, 0] = False
    full = np.zeros((18, 24), bool)
    full[4:9, 6:12] = True  # the whole silhouette on a canvas with the image at (8, 6)
    e = bop_io.gt_info_entry(mask, visib, valid, full, (8, 6))
    assert e == {
        "px_count_all": 30,
        "px_count_valid": 11,
        "px_count_visib": 9,
        "visib_fract": 9 / 30,
        "bbox_obj": [-2, -2, 5, 4],
        "bbox_visib": [1, 0, 2, 2],
    }
    hidden = bop_io.gt_info_entry(mask, np.zeros_like(mask), valid)
    assert hidden["visib_fract"] == 0.0 and hidden["bbox_obj"] == hidden["bbox_visib"] == [-1] * 4
    assert hidden["px_count_all"] == 12


def test_models_eval_copies_the_models(tmp_path):
    bop_io.save_mesh(bop_io.model_path(tmp_path, 2), trimesh.creation.box((0.1, 0.2, 0.3)))
    bop_io.save_models_info(tmp_path / "models" / "models_info.json", {2: {"diameter": 374.2}})
    assert bop_io.save_models_eval(tmp_path) == [2]
    assert (tmp_path / "models_eval" / "obj_000002.ply").read_bytes() == bop_io.model_path(tmp_path, 2).read_bytes()
    assert bop_io.load_models_info(tmp_path / "models_eval" / "models_info.json") == {2: {"diameter": 374.2}}
