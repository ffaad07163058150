import numpy as np

from plausible.pipeline.geometry import symmetry
from plausible.pipeline.geometry.transforms import geodesic_angle, rpy_to_matrix


def test_box_symmetry_group_sizes():
    assert len(symmetry.box_symmetries(np.array([0.1, 0.2, 0.3]))) == 4
    assert len(symmetry.box_symmetries(np.array([0.1, 0.1, 0.3]))) == 8
    assert len(symmetry.box_symmetries(np.array([0.1, 0.1, 0.1]))) == 24


def test_symmetric_error_ignores_symmetric_flips_only():
    syms = symmetry.box_symmetries(np.array([0.1, 0.2, 0.3]))
    R = rpy_to_matrix(np.array([0.2, -0.1, 1.0]))
    flipped = R @ rpy_to_matrix(np.array([0.0, 0.0, np.pi]))
    assert geodesic_angle(flipped, symmetry.closest_symmetric_rotation(flipped, R, syms)) < 1e-9
    turned = R @ rpy_to_matrix(np.array([0.0, 0.0, np.pi / 2]))  # not a symmetry of this box
    assert np.isclose(geodesic_angle(turned, symmetry.closest_symmetric_rotation(turned, R, syms)), np.pi / 2)
