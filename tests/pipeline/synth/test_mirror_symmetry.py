"""Mirror planes and axes of revolution of models."""

import numpy as np
import trimesh

from plausible.pipeline.synth import mirror_symmetry as ms


def test_a_box_has_its_three_planes_and_no_axis():
    box = trimesh.creation.box((0.1, 0.07, 0.05))
    sym = ms.detect_mirror_symmetry(box.vertices, box.faces, np.random.default_rng(0))
    normals = np.abs(np.array([n for n, _ in sym.planes]))
    assert (
        len(sym.planes) == 3
        and np.allclose(np.sort(normals, axis=0), np.eye(3)[::-1][::-1], atol=1e-6)
        or sorted(np.argmax(normals, axis=1).tolist()) == [0, 1, 2]
    )
    assert not sym.axes


def test_a_cylinder_has_an_axis_of_revolution_and_an_l_shape_no_diagonal_plane():
    cyl = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=64)
    sym = ms.detect_mirror_symmetry(cyl.vertices, cyl.faces, np.random.default_rng(0))
    assert any(abs(a[2]) > 0.99 for a, _ in sym.axes)
    a = trimesh.creation.box((0.1, 0.02, 0.02))
    b = trimesh.creation.box((0.02, 0.08, 0.02))
    b.apply_translation((-0.04, 0.03, 0))
    ell = trimesh.util.concatenate([a, b])
    ell.apply_translation(-ell.bounds.mean(axis=0))
    sym = ms.detect_mirror_symmetry(ell.vertices, ell.faces, np.random.default_rng(0))
    assert [abs(n[2]) > 0.99 for n, _ in sym.planes] == [True]  # only z = 0


def test_view_planes_transforms_planes_and_picks_the_facing_axis_plane():
    sym = ms.MirrorSymmetry(planes=((np.array([1.0, 0, 0]), 0.0),), axes=((np.array([0, 0, 1.0]), np.zeros(3)),))
    T = np.eye(4)
    T[:3, 3] = [0.1, 0.0, 0.5]
    planes = ms.view_planes(sym, T)
    n0, d0 = planes[0]
    assert np.allclose(n0, [1, 0, 0]) and np.isclose(d0, -0.1)
    n1, d1 = planes[1]
    assert abs(n1[2]) < 1e-9 and np.isclose(n1 @ np.array([0.1, 0, 0.5]) + d1, 0.0)
