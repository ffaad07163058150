"""Model frames, symmetries checked on the mesh, and stable resting poses as data."""

import numpy as np
import pytest
import trimesh

from plausible.jobs.common import model_geometry


def test_a_box_rests_most_often_on_its_largest_face():
    box = trimesh.creation.box((0.10, 0.07, 0.05))
    R, z, p = model_geometry.stable_poses(box.vertices, box.faces)
    assert len(R) == 6 and np.allclose(np.linalg.det(R), 1) and np.all(np.diff(p) <= 1e-12)
    assert z[0] == pytest.approx(0.025) and z[-1] == pytest.approx(0.05)
    for Ri, zi in zip(R, z):  # resting on the table: lowest point at z = 0 with the origin zi above it
        assert (box.vertices @ Ri.T)[:, 2].min() + zi == pytest.approx(0.0, abs=1e-9)


def test_a_mug_like_cup_has_no_rotational_symmetry_and_a_can_has_its_axis():
    can = trimesh.creation.cylinder(radius=0.035, height=0.11, sections=64)
    handle = trimesh.creation.box((0.02, 0.01, 0.04))
    handle.apply_translation([0.045, 0.0, 0.03])  # near the rim, as on a mug
    cup = trimesh.util.concatenate([can, handle])
    for mesh, n_cont in ((can, 1), (cup, 0)):
        T = model_geometry.canonical_frame(mesh.vertices, mesh.faces)
        v = (mesh.vertices - T[:3, 3]) @ T[:3, :3]
        assert np.allclose(v.min(axis=0) + v.max(axis=0), 0, atol=1e-9) and np.linalg.det(T[:3, :3]) > 0
        discrete, continuous = model_geometry.rotational_symmetries(v, mesh.faces, np.eye(3))
        assert len(continuous) == n_cont
        if n_cont:  # the can's axis is its long one, and it flips end over end
            assert np.ptp(v @ continuous[0]) == pytest.approx(0.11, abs=1e-6) and discrete
        else:  # the handle breaks every half turn the planes suggest
            assert not discrete
