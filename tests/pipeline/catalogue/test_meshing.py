"""Closed meshes from clouds (marching tetrahedra), and their physical properties."""

import numpy as np
import pytest
import trimesh
from scipy import ndimage

from plausible.pipeline.catalogue import meshing
from plausible.pipeline.catalogue.config import MeshConfig
from plausible.pipeline.geometry import mesh
from plausible.pipeline.synth.remesh import remesh_closed


def _sphere_points(n=20000, r=0.05, seed=0):
    x = np.random.default_rng(seed).normal(size=(n, 3))
    return r * x / np.linalg.norm(x, axis=1, keepdims=True)


def test_marching_tetrahedra_is_closed_and_outward():
    g = np.indices((30, 30, 30)).astype(float) - 14.5
    field = ndimage.gaussian_filter((np.sqrt((g**2).sum(0)) < 9).astype(float), 0.8)
    v, f = mesh.marching_tetrahedra(field, 0.5, np.zeros(3), 0.01)
    assert mesh.is_watertight(f)
    tm = trimesh.Trimesh(v, f, process=False)
    assert tm.is_watertight and tm.is_winding_consistent
    assert tm.volume == pytest.approx(4 / 3 * np.pi * 0.09**3, rel=0.05)
    assert mesh.signed_volume(v, f) > 0


def test_is_watertight_rejects_open_and_inconsistent_meshes():
    box = trimesh.creation.box((1, 1, 1))
    f = np.asarray(box.faces)
    assert mesh.is_watertight(f)
    assert not mesh.is_watertight(f[1:])
    flipped = f.copy()
    flipped[0] = flipped[0, ::-1]
    assert not mesh.is_watertight(flipped)


def test_closed_shell_of_a_sphere_has_its_volume():
    v, f, method = meshing.closed_mesh(_sphere_points(), MeshConfig())
    assert method == "shell" and mesh.is_watertight(f)
    assert mesh.signed_volume(v, f) == pytest.approx(4 / 3 * np.pi * 0.05**3, rel=0.04)


def test_an_open_shell_falls_back_to_the_carved_hull():
    pts = _sphere_points()
    cap = pts[pts[:, 2] < 0.0] + [0, 0, 0.5]  # the half a camera at the origin sees
    v, f, method = meshing.closed_mesh(cap, MeshConfig())
    assert method == "carved_hull" and mesh.is_watertight(f)
    assert mesh.signed_volume(v, f) == pytest.approx(2 / 3 * np.pi * 0.05**3, rel=0.12)


def test_the_solid_is_emptied_where_the_view_says_the_object_is_not():
    pts = _sphere_points()
    cap = pts[pts[:, 2] < 0.0] + [0, 0, 0.5]
    v, f, _ = meshing.closed_mesh(cap, MeshConfig(), outside=lambda q: q[:, 0] > 0.01)
    assert mesh.is_watertight(f)
    assert v[:, 0].max() < 0.01 + MeshConfig().voxel_m and v[:, 0].min() < -0.045


def test_properties_of_a_box():
    box = trimesh.creation.box((0.2, 0.1, 0.05))
    box.apply_translation((0.3, 0.0, 1.0))
    p = mesh.mesh_properties(np.asarray(box.vertices), np.asarray(box.faces), 500.0)
    assert p.volume_m3 == pytest.approx(0.001)
    assert p.mass_kg == pytest.approx(0.5)
    assert np.allclose(p.centroid_m, [0.3, 0, 1.0])
    assert np.allclose(np.abs(p.principal_axes), np.eye(3), atol=1e-9)  # long axis first
    assert np.allclose(p.obb_size_m, [0.2, 0.1, 0.05]) and np.allclose(p.bbox_size_m, [0.2, 0.1, 0.05])
    Ixx = 0.5 * (0.1**2 + 0.05**2) / 12
    assert p.principal_moments_kg_m2[0] == pytest.approx(Ixx)
    assert np.all(np.diff(p.principal_moments_kg_m2) > 0)


def test_remeshing_a_soup_of_overlapping_parts_gives_one_closed_surface():
    a = trimesh.creation.box((0.06, 0.06, 0.06))
    b = trimesh.creation.box((0.06, 0.06, 0.06))
    b.apply_translation((0.03, 0, 0))  # overlaps a: internal faces
    soup = trimesh.util.concatenate([a, b])
    v, f = remesh_closed(soup.vertices, soup.faces, 0.002, np.random.default_rng(0))
    assert mesh.is_watertight(f)
    assert mesh.signed_volume(v, f) == pytest.approx(0.09 * 0.06 * 0.06, rel=0.08)


def _front_half(pts, z=0.5):
    return pts[pts[:, 2] < 0.0] + [0, 0, z]  # the half a camera at the origin sees


def test_an_open_shell_with_inflation_closes_to_the_whole_ball():
    from plausible.pipeline.catalogue import rim_prior
    from plausible.pipeline.geometry import camera

    intr = camera.Intrinsics(600.0, 600.0, 99.5, 99.5, 200, 200)
    cap = _front_half(_sphere_points())
    maps = rim_prior.inflation_maps(cap, intr)
    table = (np.array([0.0, -1.0, 0.0]), 0.2)  # far below the ball: no clipping
    v, f, method = meshing.closed_mesh(cap, MeshConfig(), None, intr, None, (maps, table))
    assert method == "inflated" and mesh.is_watertight(f)
    assert mesh.signed_volume(v, f) == pytest.approx(4 / 3 * np.pi * 0.05**3, rel=0.15)
    # The support plane through the ball's centre cuts the solid in half.
    v2, f2, _ = meshing.closed_mesh(cap, MeshConfig(), None, intr, None, (maps, (np.array([0.0, -1.0, 0.0]), 0.0)))
    assert mesh.signed_volume(v2, f2) == pytest.approx(0.5 * mesh.signed_volume(v, f), rel=0.15)


def test_inflation_leaves_the_gap_between_two_balls_that_the_hull_fills():
    from plausible.pipeline.catalogue import rim_prior
    from plausible.pipeline.geometry import camera

    intr = camera.Intrinsics(600.0, 600.0, 99.5, 99.5, 200, 200)
    cap = _front_half(0.6 * _sphere_points())
    pts = np.vstack([cap - [0.05, 0, 0], cap + [0.05, 0, 0]])
    ball = 4 / 3 * np.pi * 0.03**3
    maps = rim_prior.inflation_maps(pts, intr)
    v, f, method = meshing.closed_mesh(pts, MeshConfig(), None, intr, None, (maps, (np.array([0.0, -1.0, 0.0]), 0.2)))
    assert method == "inflated" and mesh.is_watertight(f)
    # Two separate solids; the mesh is the larger closed shell, one ball.
    assert mesh.signed_volume(v, f) == pytest.approx(ball, rel=0.2)
    assert np.all(np.abs(np.abs(v[:, 0]) - 0.05) < 0.035)  # nothing in the gap between them
    vh, fh, mh = meshing.closed_mesh(pts, MeshConfig())
    # The hull of the two visible halves (one ball's worth of points) bridges the gap.
    assert mh == "carved_hull" and mesh.signed_volume(vh, fh) > 1.4 * ball and np.any(np.abs(vh[:, 0]) < 0.01)
