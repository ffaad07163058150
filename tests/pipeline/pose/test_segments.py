"""Planar patches of a ray-cast box on a table, and the placements they propose."""

import numpy as np

from plausible.pipeline.geometry import camera, raycast, symmetry
from plausible.pipeline.geometry.transforms import invert_transform, make_transform, pose7_to_matrix, rpy_to_matrix
from plausible.pipeline.pose import segments
from plausible.pipeline.synth.views import look_at

INTR = camera.Intrinsics.from_K(np.array([[572.4, 0, 319.5], [0, 573.6, 239.5], [0, 0, 1]]), 640, 480)
HALF = np.array([0.06, 0.04, 0.03])
T_WORLD_OBJ = make_transform(rpy_to_matrix(np.array([0.0, 0.0, 0.4])), np.array([0.02, -0.01, 0.03]))


def _observed(noise_m=0.0, seed=0):
    T_world_cam = look_at(np.array([0.5, -0.4, 0.6]), np.array([0.0, 0.0, 0.03]))
    T_cam_world = invert_transform(T_world_cam)
    rays = raycast.RayGrid.of(INTR)
    depth = raycast.boxes_depth(
        raycast.table_depth(rays, T_cam_world, 1.0), rays, (T_cam_world @ T_WORLD_OBJ)[None], HALF[None]
    )
    depth = depth + np.random.default_rng(seed).normal(0, noise_m, depth.shape) * (depth > 0)
    cloud = camera.organized_cloud(depth, INTR)
    world = cloud @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
    mask = np.isfinite(world[..., 2]) & (world[..., 2] > 0.01)
    return world, mask, T_world_cam[:3, 3]


def test_visible_faces_become_patches_of_their_size():
    world, mask, eye = _observed(noise_m=0.001)
    p = segments.face_patches(world, mask, eye)
    assert 2 <= len(p) <= 3  # the top and one or two sides
    top = int(np.argmax(p.normals[:, 2]))
    assert p.normals[top, 2] > 0.99
    assert np.allclose(p.extents[top], [0.12, 0.08], atol=0.006)
    assert np.allclose(p.centres[top], [0.02, -0.01, 0.06], atol=0.006)


def test_the_best_match_places_the_box_where_it_is():
    world, mask, eye = _observed(noise_m=0.001)
    p = segments.face_patches(world, mask, eye)
    pairs, w = segments.face_matches(p, HALF)
    top = int(np.argmax(p.normals[:, 2]))
    on_top = pairs[:, 0] == top
    k = np.flatnonzero(on_top)[np.argmax(w[on_top])]
    pose = segments.face_placement(
        p, int(pairs[k, 0]), segments.box_faces(HALF)[pairs[k, 1]], HALF, np.random.default_rng(0)
    )
    T = pose7_to_matrix(pose)
    assert np.linalg.norm(T[:3, 3] - T_WORLD_OBJ[:3, 3]) < 0.01
    syms = symmetry.box_symmetries(2 * HALF)
    cos = [(np.trace(T_WORLD_OBJ[:3, :3].T @ T[:3, :3] @ S) - 1) / 2 for S in syms]
    assert np.degrees(np.arccos(np.clip(max(cos), -1, 1))) < 4.0


def test_a_patch_larger_than_every_face_matches_nothing():
    p = segments.FacePatches(
        np.zeros((1, 3)), np.array([[0, 0, 1.0]]), np.array([[1.0, 0, 0]]), np.array([[0.3, 0.2]]), np.array([500])
    )
    pairs, _ = segments.face_matches(p, HALF)
    assert len(pairs) == 0
