"""The mesh-clutter generator: models in their own frames with symmetries, scenes at rest, BOP files."""

import json

import numpy as np
import pytest

from plausible.datasets import bop_io, models_io
from plausible.datasets.dataset import Dataset
from plausible.jobs.generate import meshes as synth_meshes
from plausible.pipeline.geometry.transforms import matrix_to_pose7
from plausible.pipeline.pose.config import PhysicsConfig
from plausible.pipeline.synth.mesh_scenes import MeshSceneConfig
from plausible.pipeline.types import ImageKey


@pytest.fixture(scope="module")
def mesh_dataset(tmp_path_factory):
    cfg = synth_meshes.MeshGeneratorConfig(
        scenes=2, kinds=("slab", "can", "box"), width=320, height=240, layout=MeshSceneConfig(objects=(3, 4))
    )
    return synth_meshes.generate(tmp_path_factory.mktemp("data") / "meshes", cfg, progress=False)


def test_models_are_centred_with_their_symmetries(mesh_dataset):
    info = bop_io.load_models_info(mesh_dataset / "models" / "models_info.json")
    models = models_io.load_models(mesh_dataset / "models")
    names = {i: m.name for i, m in models.items()}
    assert names == {1: "slab", 2: "can", 3: "box"}
    for m in models.values():  # the frame FORMATS.md asks for: bounding-box centre
        assert np.allclose(m.vertices.min(axis=0) + m.vertices.max(axis=0), 0, atol=1e-6)
    assert "symmetries_continuous" in info[2] and "symmetries_continuous" not in info[1]
    assert all(len(models[i].symmetries) == 3 and models[i].is_box for i in (1, 3))
    assert np.allclose(sorted(models[1].size), sorted(synth_meshes.PRIMITIVES["slab"]))
    assert (mesh_dataset / "models_eval" / "obj_000001.ply").is_file()


def test_scenes_are_at_rest_and_complete(mesh_dataset):
    from plausible.workers.physics.world import PhysicsWorld

    ds = Dataset(mesh_dataset)
    meta = json.loads((mesh_dataset / "dataset_info.json").read_text())["scenes"]
    world = PhysicsWorld(PhysicsConfig.plain(max_time_s=1.0, min_time_s=1.0))
    for key in ds.image_keys():
        rec = ds.load_image(key)
        n = len(rec.gt)
        assert 3 <= n <= 4 and sum(c for _, c in rec.targets) == n
        assert meta[str(key.scene_id)]["roles"] == [ds.load_model(g.obj_id).name for g in rec.gt]
        assert set(meta[str(key.scene_id)]["relations"]) <= {"apart", "touching", "stacked", "leaning"}
        T_true = np.array(meta[str(key.scene_id)]["camera"]["cam_R_w2c_true"]).reshape(3, 3)
        t_true = np.array(meta[str(key.scene_id)]["camera"]["cam_t_w2c_true"]) / 1000
        T_wc = np.eye(4)
        T_wc[:3, :3], T_wc[:3, 3] = T_true.T, -T_true.T @ t_true
        states = np.stack([matrix_to_pose7(T_wc @ g.T_cam_obj) for g in rec.gt])
        world.set_bodies([world.shapes.body_spec(ds.load_model(g.obj_id)) for g in rec.gt])
        after, _, _ = world.project(states)
        assert np.linalg.norm(after[:, :3] - states[:, :3], axis=1).max() < 0.003  # the truth is at rest
        assert states[:, 2].min() > 0 and np.all(np.abs(states[:, :2]) < 0.3)
        gt_info = bop_io.load_scene_gt_info(ds.scene_dir(key.scene_id) / "scene_gt_info.json")[0]
        assert all(e["visib_fract"] >= 0.05 for e in gt_info)
        assert rec.T_world_cam is not None and np.count_nonzero(rec.depth_m) > 0.5 * rec.depth_m.size
    world.close()
    assert ds.image_keys() == [ImageKey(1, 0), ImageKey(2, 0)]


def test_another_models_folder_replaces_the_dataset_models(mesh_dataset, tmp_path):
    import trimesh

    big = trimesh.creation.cylinder(radius=0.05, height=0.2, sections=32)
    entry = models_io.ModelEntry(2, big.vertices, big.faces, "big_can", 0.3)
    models_io.save_models(tmp_path / "models", [entry])
    ds = models_io.with_models(Dataset(mesh_dataset), tmp_path / "models")
    assert ds.image_keys() == Dataset(mesh_dataset).image_keys()  # the images are the dataset's
    model = ds.load_model(2)
    assert model.name == "big_can" and model.mass_kg == 0.3 and np.allclose(sorted(model.size), [0.1, 0.1, 0.2])
    with pytest.raises(bop_io.DatasetError, match="unknown obj_id 3"):
        ds.load_model(3)
    with pytest.raises(bop_io.DatasetError, match="models_info.json: file not found"):
        models_io.with_models(Dataset(mesh_dataset), tmp_path)
