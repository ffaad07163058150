import numpy as np
import trimesh

from plausible.pipeline.geometry import camera
from plausible.pipeline.geometry.transforms import make_transform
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


def test_ray_casting_draws_what_pyrender_rasterises():
    """The evaluator ray casts scenes of boxes (pipeline.raycast); pyrender, which the generators and
    other shapes use, must see the same scene: same silhouettes, depths within its sub-pixel sample
    offset (llvmpipe reads the depth of multisample 0, not of the pixel centre)."""
    from plausible.pipeline.geometry import raycast
    from plausible.pipeline.geometry.raycast import TABLE_HALF_SIZE_M
    from plausible.pipeline.geometry.transforms import invert_transform, rpy_to_matrix
    from plausible.pipeline.synth.views import look_at

    intr = camera.Intrinsics(300.0, 300.0, 159.5, 119.5, 320, 240)
    T_world_cam = look_at(np.array([0.0, -0.6, 0.7]), np.zeros(3))
    half = np.array([[0.1, 0.05, 0.15], [0.05, 0.05, 0.05], [0.06, 0.06, 0.1]])
    rng = np.random.default_rng(0)
    T_world_obj = np.stack(
        [
            make_transform(rpy_to_matrix(rng.uniform(-3, 3, 3)), [0.15 * np.cos(a), 0.15 * np.sin(a), 0.1])
            for a in (0.0, 2.0, 4.0)
        ]
    )
    r = Renderer(320, 240)
    gl = r.render_depth(r.make_scene([trimesh.creation.box(2 * h) for h in half], intr, T_world_cam), T_world_obj)
    r.close()
    rays = raycast.RayGrid.of(intr)
    T_cam_world = invert_transform(T_world_cam)
    rc = raycast.boxes_depth(
        raycast.table_depth(rays, T_cam_world, TABLE_HALF_SIZE_M), rays, T_cam_world @ T_world_obj, half
    )
    assert np.array_equal(gl > 0, rc > 0)
    diff = np.abs(gl - rc)
    assert np.median(diff) < 1e-3 and np.mean(diff > 0.01) < 0.03  # only depth edges differ by more


def test_one_depth_renderer_ray_casts_cylinders_exactly_and_rasterises_when_asked():
    """ObjectDepth, which the evaluator scores with and the report draws with: a can is ray cast (its
    depth the pyrender mesh's within the mesh's facets), a mesh rasterised when ray casting is off."""
    from plausible.pipeline.types import ObjectModel
    from plausible.workers.rendering import ObjectDepth

    intr = camera.Intrinsics(500.0, 500.0, 159.5, 119.5, 320, 240)
    T_world_cam = make_transform(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 1.0])  # looking down from 1 m
    can = trimesh.creation.cylinder(radius=0.04, height=0.1, sections=64)
    ext = can.bounds[1] - can.bounds[0]
    model = ObjectModel(
        1, np.asarray(can.vertices), np.asarray(can.faces), ext, 0.2, False, 0.3, 0.5, 0.0, cylinder_axis=2
    )
    mesh_only = ObjectModel(2, np.asarray(can.vertices), np.asarray(can.faces), ext, 0.2, False, 0.3, 0.5, 0.0)
    T = make_transform(np.eye(3), [0.02, 0.0, 0.05])[None]
    depth = ObjectDepth()
    ray = depth.view([model], intr, T_world_cam)
    assert ray.rays is not None and ray.scene is None and depth.renderer is None  # no EGL context needed
    raster = depth.view([mesh_only], intr, T_world_cam, ray_cast=False)
    assert raster.scene is not None and depth.renderer is not None
    d_ray, d_raster = depth.draw(ray, T), depth.draw(raster, T)
    on_top = (np.abs(d_ray - 0.9) < 1e-4) & (np.abs(d_raster - 0.9) < 1e-3)
    assert on_top.sum() > 0.95 * (np.abs(d_ray - 0.9) < 1e-4).sum() > 0  # the can's top, seen alike
    assert np.allclose(d_ray[5, 5], 1.0, atol=1e-4) and np.allclose(d_raster[5, 5], 1.0, atol=1e-4)  # the table
    depth.close()
    assert depth.renderer is None
