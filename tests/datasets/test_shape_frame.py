"""Models whose frame is turned against their box's sides, or a can's axis, get their shape's own frame."""

import dataclasses

import numpy as np
import trimesh

from plausible.datasets.dataset import _mesh_cylinder_axis, in_shape_frame
from plausible.pipeline.geometry.transforms import rpy_to_matrix
from plausible.pipeline.types import ObjectModel


def _model(mesh, is_box=False, axis=-1):
    ext = mesh.bounds[1] - mesh.bounds[0]
    return ObjectModel(
        1, np.asarray(mesh.vertices), np.asarray(mesh.faces), ext, 0.2, is_box, 0.3, 0.5, 0.0, cylinder_axis=axis
    )


def test_a_turned_box_model_is_a_box_in_its_shape_frame():
    box = trimesh.creation.box([0.12, 0.08, 0.06])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = rpy_to_matrix(np.array([0.3, -0.5, 1.1])), [0.01, 0.0, -0.02]
    turned = box.copy().apply_transform(T)
    model = in_shape_frame(_model(turned))
    assert model.is_box and model.T_model_shape is not None
    assert np.allclose(sorted(model.size), [0.06, 0.08, 0.12], atol=1e-6)
    # the shape frame's vertices, put back with T_model_shape, are the model's
    back = model.vertices @ model.T_model_shape[:3, :3].T + model.T_model_shape[:3, 3]
    assert np.allclose(back, turned.vertices, atol=1e-9)
    # and a pose of the shape frame converts to the model frame's and back
    T_cam_shape = np.eye(4)
    T_cam_shape[:3, 3] = [0.1, 0.2, 1.0]
    assert np.allclose(model.T_model_to_shape(model.T_shape_to_model(T_cam_shape)), T_cam_shape)


def test_aligned_models_are_left_alone_and_cans_are_cylinders():
    box = trimesh.creation.box([0.1, 0.05, 0.02])
    m = _model(box, is_box=True)
    assert in_shape_frame(m) is m
    can = trimesh.creation.cylinder(radius=0.033, height=0.122, sections=64)
    assert _mesh_cylinder_axis(can) == 2
    lying = can.copy().apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    assert _mesh_cylinder_axis(lying) == 1
    tilted = can.copy().apply_transform(trimesh.transformations.rotation_matrix(0.4, [1, 0, 0]))
    assert _mesh_cylinder_axis(tilted) == -1
    shaped = in_shape_frame(dataclasses.replace(_model(tilted)))
    assert shaped.cylinder_axis >= 0 and shaped.T_model_shape is not None
