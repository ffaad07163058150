"""Meshes ray cast with open3d (workers.mesh_raycast through ObjectDepth) against pyrender's
rasterisation of the same scene: same silhouettes and depths within rasterisation tolerance."""

import numpy as np
import trimesh
from scipy import ndimage

from plausible.pipeline.geometry import camera
from plausible.pipeline.geometry.transforms import make_transform, rpy_to_matrix
from plausible.pipeline.synth.views import look_at
from plausible.pipeline.types import ObjectModel
from plausible.workers.rendering import ObjectDepth


def _model(obj_id: int, mesh: trimesh.Trimesh) -> ObjectModel:
    ext = mesh.bounds[1] - mesh.bounds[0]
    return ObjectModel(obj_id, np.asarray(mesh.vertices), np.asarray(mesh.faces), ext, 0.2, False, 0.3, 0.5, 0.0)


def _mug() -> trimesh.Trimesh:
    """A concave mesh, centred: an open cup (a ring on a base) with a handle, 9 cm tall."""
    ring = trimesh.creation.annulus(r_min=0.035, r_max=0.04, height=0.09, sections=48)
    base = trimesh.creation.cylinder(radius=0.035, height=0.01, sections=48)
    base.apply_translation((0.0, 0.0, -0.04))
    handle = trimesh.creation.box((0.03, 0.012, 0.05))
    handle.apply_translation((0.05, 0.0, 0.0))
    mug = trimesh.util.concatenate([ring, base, handle])
    mug.apply_translation(-0.5 * (mug.bounds[0] + mug.bounds[1]))
    return mug


def test_ray_cast_meshes_match_pyrender_at_several_poses():
    """Two meshes (a concave mug, a faceted ball) on the table at four poses: open3d's ray cast and
    pyrender agree on which pixels show an object (> 97 % of the silhouettes' union, every
    disagreement on a silhouette's one-pixel rim: pyrender samples off the pixel centre) and on
    their depth (median < 1 mm; only depth edges differ by more than 1 cm)."""
    intr = camera.Intrinsics(400.0, 400.0, 159.5, 119.5, 320, 240)
    models = [_model(1, _mug()), _model(2, trimesh.creation.icosphere(subdivisions=2, radius=0.05))]
    depth = ObjectDepth()
    rng = np.random.default_rng(3)
    under = np.tile(make_transform(np.eye(3), [0.0, 0.0, -100.0]), (2, 1, 1))  # the table alone
    for eye in ([0.0, -0.5, 0.45], [0.4, 0.3, 0.6], [-0.3, -0.2, 0.3], [0.05, 0.0, 0.7]):
        T_world_cam = look_at(np.array(eye), np.zeros(3))
        ray = depth.view(models, intr, T_world_cam)
        raster = depth.view(models, intr, T_world_cam, ray_cast=False)
        assert ray.scene is None and raster.scene is not None
        T = np.stack(
            [
                make_transform(rpy_to_matrix(rng.uniform(-3, 3, 3)), [-0.06, 0.02, 0.08]),
                make_transform(rpy_to_matrix(rng.uniform(-3, 3, 3)), [0.07, -0.03, 0.05]),
            ]
        )
        d_ray, d_gl = depth.draw(ray, T), depth.draw(raster, T)
        on_ray = d_ray < depth.draw(ray, under) - 1e-4
        on_gl = d_gl < depth.draw(raster, under) - 1e-4
        union = on_ray | on_gl
        assert union.sum() > 1000
        assert np.mean(on_ray[union] == on_gl[union]) > 0.97
        rim = ndimage.binary_dilation(on_ray) & ~ndimage.binary_erosion(on_ray)
        assert not np.any((on_ray != on_gl) & ~rim)
        both = on_ray & on_gl
        diff = np.abs(d_ray[both] - d_gl[both])
        assert np.median(diff) < 1e-3 and np.mean(diff > 0.01) < 0.03
    depth.close()


def test_one_scene_per_model_mesh_built_once_and_mixed_with_exact_shapes():
    """A view of a box and two instances of one mesh makes one open3d scene; a second view (another
    image) reuses it; the box is drawn exactly, the mesh where it hides the box."""
    intr = camera.Intrinsics(500.0, 500.0, 159.5, 119.5, 320, 240)
    T_world_cam = make_transform(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 1.0])  # looking down from 1 m
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    box_model = ObjectModel(1, np.asarray(box.vertices), np.asarray(box.faces), np.full(3, 0.1), 0.2, True, 0.3, 0.5, 0)
    ball = _model(2, trimesh.creation.icosphere(subdivisions=3, radius=0.03))
    depth = ObjectDepth()
    view = depth.view([box_model, ball, ball], intr, T_world_cam)
    again = depth.view([ball], intr, np.array(T_world_cam))
    assert len(depth.meshes._shapes) == 1 and again.shapes[0] is view.shapes[1]
    assert view.shapes[0][0] == "box"
    T = np.stack(
        [
            make_transform(np.eye(3), [0.0, 0.0, 0.05]),
            make_transform(np.eye(3), [0.0, 0.0, 0.13]),  # on the box
            make_transform(np.eye(3), [0.15, 0.0, 0.03]),  # on the table
        ]
    )
    d = depth.draw(view, T)
    centre = camera.project(np.array([[0.0, 0.0, 1.0]]), intr)[0].round().astype(int)
    assert abs(d[centre[1], centre[0]] - (1.0 - 0.16)) < 1e-3  # the ball's top, over the box
    box_edge = camera.project(np.array([[0.045, 0.045, 0.9]]), intr)[0].round().astype(int)
    assert abs(d[box_edge[1], box_edge[0]] - 0.9) < 1e-6  # the box's top, exact
    side = camera.project(np.array([[0.15, 0.0, 0.94]]), intr)[0].round().astype(int)
    assert abs(d[side[1], side[0]] - 0.94) < 1e-3  # the other ball's top
    assert abs(d[5, 5] - 1.0) < 1e-6 and depth.renderer is None  # the table; no EGL context made
    depth.close()
    assert depth.meshes is None


def test_a_box_mesh_ray_cast_with_open3d_is_the_exact_box():
    """The same box as a plain mesh (no ray shape) and as a box: open3d's depth is the analytic slab
    intersection's at every pixel (float32), at five orientations: the pixel centres, the camera-z
    depth and the nearer-wins convention are :mod:`plausible.pipeline.geometry.raycast`'s."""
    from plausible.pipeline.geometry import raycast

    intr = camera.Intrinsics(100.0, 100.0, 64.5, 59.5, 130, 120)
    box = trimesh.creation.box((0.1, 0.06, 0.2))
    mesh_box = _model(1, box)
    assert mesh_box.ray_shape is None
    T_world_cam = look_at(np.array([0.3, -0.5, 0.6]), np.zeros(3))
    depth = ObjectDepth()
    view = depth.view([mesh_box], intr, T_world_cam)
    rng = np.random.default_rng(0)
    for _ in range(5):
        T = make_transform(rpy_to_matrix(rng.uniform(-3, 3, 3)), [0.02, 0.01, 0.1])[None]
        exact = raycast.boxes_depth(view.background_m, view.rays, view.T_cam_world @ T, np.array([[0.05, 0.03, 0.1]]))
        d = depth.draw(view, T)
        assert np.count_nonzero(d < view.background_m - 1e-4) > 200  # the box is in sight
        assert np.max(np.abs(d - exact)) < 1e-5
