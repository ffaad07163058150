"""Shape checks at the core's boundaries: the right shapes pass through, wrong ones raise a clear error."""

import numpy as np
import pytest

from plausible.pipeline.geometry import camera, checks, raycast
from plausible.pipeline.geometry.transforms import transform_points


def test_points_pass_as_float64_without_a_copy():
    a = np.zeros((5, 3))
    assert checks.points("p", a) is a
    assert checks.points("p", [[1, 2, 3]]).dtype == np.float64


def test_an_empty_sequence_is_no_points_and_no_poses():
    assert checks.points("p", []).shape == (0, 3)
    assert checks.poses("T", []).shape == (0, 4, 4)


@pytest.mark.parametrize(
    "check, value, message",
    [
        (checks.points, np.zeros((5, 2)), r"^p: expected \(n, 3\) points, got shape \(5, 2\)$"),
        (checks.points, np.zeros(6), r"^p: expected \(n, 3\) points, got shape \(6,\)$"),
        (checks.points, np.zeros((2, 4, 3)), r"got shape \(2, 4, 3\)"),
        (checks.pose, np.eye(3), r"^p: expected \(4, 4\) pose, got shape \(3, 3\)$"),
        (checks.pose, np.zeros(16), r"got shape \(16,\)"),
        (checks.poses, np.eye(4), r"^p: expected \(n, 4, 4\) poses, got shape \(4, 4\)$"),
        (checks.pixels, np.zeros((3, 3)), r"^p: expected \(n, 2\) pixel coordinates"),
        (checks.vector, np.zeros((1, 3)), r"^p: expected \(3\) vector, got shape \(1, 3\)$"),
        (checks.organized_cloud, np.zeros((10, 3)), r"expected \(n, n, 3\) organised cloud"),
    ],
)
def test_a_wrong_shape_raises_naming_the_argument_and_the_shape(check, value, message):
    with pytest.raises(ValueError, match=message):
        check("p", value)


def test_transform_points_rejects_a_flat_point_list_and_a_rotation_for_a_pose():
    with pytest.raises(ValueError, match=r"points: expected \(n, 3\) points, got shape \(6,\)"):
        transform_points(np.eye(4), np.arange(6.0))
    with pytest.raises(ValueError, match=r"T: expected \(4, 4\) pose, got shape \(3, 3\)"):
        transform_points(np.eye(3), np.zeros((2, 3)))
    assert np.allclose(transform_points(np.eye(4), [[1.0, 2.0, 3.0]]), [[1.0, 2.0, 3.0]])


def test_project_and_backproject_reject_what_they_would_misread():
    intr = camera.Intrinsics(500.0, 500.0, 320.0, 240.0, 640, 480)
    with pytest.raises(ValueError, match=r"points_cam: expected \(n, 3\) points, got shape \(3,\)"):
        camera.project(np.array([0.0, 0.0, 1.0]), intr)  # one point without its row axis
    with pytest.raises(ValueError, match=r"depth_m: expected \(2\) depths"):
        camera.backproject(np.zeros((2, 2)), np.ones(3), intr)


def test_ray_casting_wants_one_pose_per_box():
    intr = camera.Intrinsics(50.0, 50.0, 32.0, 24.0, 64, 48)
    rays = raycast.RayGrid.of(intr)
    T = np.eye(4)
    T[2, 3] = 1.0
    with pytest.raises(ValueError, match=r"T_cam_obj: expected \(n, 4, 4\) poses, got shape \(4, 4\)"):
        raycast.boxes_depth(np.zeros((48, 64)), rays, T, np.array([[0.1, 0.1, 0.1]]))
    with pytest.raises(ValueError, match="T_cam_obj: 2 poses for 1 half_extents"):
        raycast.boxes_depth(np.zeros((48, 64)), rays, np.stack([T, T]), np.array([[0.1, 0.1, 0.1]]))


def test_the_estimators_reject_points_without_three_coordinates():
    from plausible.pipeline import seeding
    from plausible.pipeline.pose.evidence import SceneEvidence
    from plausible.pipeline.pose.icp import RegistrationEstimator
    from plausible.pipeline.pose.particle_filter import ParticleFilter

    seed = seeding.image_seed(0, 1, 0)
    flat = np.zeros((50, 2))  # pixels handed over for points
    with pytest.raises(ValueError, match=r"^points_world: expected \(n, 3\) points, got shape \(50, 2\)$"):
        SceneEvidence.of(flat, np.array([[0.02, 0.02, 0.02]]))
    with pytest.raises(ValueError, match=r"^half_extents: expected \(n, 3\) half extents, got shape \(3,\)$"):
        SceneEvidence.of(np.zeros((50, 3)), np.array([0.02, 0.02, 0.02]))
    with pytest.raises(ValueError, match=r"^camera_world: expected \(3\) vector"):
        SceneEvidence.of(np.zeros((50, 3)), np.array([[0.02, 0.02, 0.02]]), np.eye(4))
    nothing = SceneEvidence.of(np.zeros((0, 3)), np.array([[0.02, 0.02, 0.02]]), np.zeros(3))
    for make in (lambda: ParticleFilter(nothing, seed), lambda: RegistrationEstimator(nothing, seed)):
        with pytest.raises(ValueError, match="no observed points above the support plane"):
            make()
    with pytest.raises(ValueError, match="camera centre"):
        RegistrationEstimator(SceneEvidence.of(np.zeros((50, 3)), np.array([[0.02, 0.02, 0.02]])), seed)


def test_the_catalogue_geometry_rejects_a_flat_point_array_it_used_to_reshape():
    from plausible.pipeline.catalogue import meshing, reflection
    from plausible.pipeline.catalogue.config import MeshConfig, ReflectionConfig

    flat = np.random.default_rng(0).normal(size=300)  # 100 points, flattened
    with pytest.raises(ValueError, match=r"^points: expected \(n, 3\) points, got shape \(300,\)$"):
        meshing.closed_mesh(flat, MeshConfig())
    with pytest.raises(ValueError, match=r"^points: expected \(n, 3\) points, got shape \(300,\)$"):
        reflection.fit_symmetry_plane(flat, ReflectionConfig())
    with pytest.raises(ValueError, match=r"^weights: expected \(100\) weights, got shape \(50,\)$"):
        reflection.fit_symmetry_plane(flat.reshape(-1, 3), ReflectionConfig(), weights=np.ones(50))


def test_intrinsics_take_a_camera_matrix_or_its_nine_entries_only():
    K = np.array([[500.0, 0.0, 320.0], [0.0, 510.0, 240.0], [0.0, 0.0, 1.0]])
    assert camera.Intrinsics.from_K(K.reshape(-1), 640, 480) == camera.Intrinsics.from_K(K, 640, 480)
    with pytest.raises(ValueError, match=r"^K: expected \(3, 3\) camera matrix, got shape \(1, 9\)$"):
        camera.Intrinsics.from_K(K.reshape(1, 9), 640, 480)
