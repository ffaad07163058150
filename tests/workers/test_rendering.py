import numpy as np
import trimesh

from plausible.pipeline import camera
from plausible.pipeline.poses import make_transform
from plausible.workers.rendering import Renderer


def test_depth_and_pixel_convention_match_the_pinhole_model():
    intr = camera.Intrinsics(500.0, 500.0, 159.5, 119.5, 320, 240)
    T_world_cam = make_transform(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 1.0])  # looking down from 1 m
    r = Renderer(320, 240)
    box = trimesh.creation.box((0.2, 0.1, 0.05))
    scene = r.make_scene([box], intr, T_world_cam, with_table=True)
    T = make_transform(np.eye(3), [0.03, 0.02, 0.025])
    depth = r.render_depth(scene, T[None])
    # the box's top face is 1 m - 0.05 m from the camera; the table 1 m
    top_px = camera.project(np.array([[0.03, -0.02, 0.95]]), intr)[0].round().astype(int)
    assert abs(depth[top_px[1], top_px[0]] - 0.95) < 1e-4
    assert abs(depth[5, 5] - 1.0) < 1e-4
    # the box's +x edge (world x = 0.13) projects where the depth steps
    u_edge = camera.project(np.array([[0.13, -0.02, 0.95]]), intr)[0, 0]
    row = depth[top_px[1]]
    on_box = np.flatnonzero(np.abs(row - 0.95) < 1e-3)
    assert abs(on_box.max() - u_edge) <= 1.0
    rgb, d2 = r.render_rgbd(scene, T[None])
    assert rgb.shape == (240, 320, 3) and np.allclose(d2, depth)
    r.close()
