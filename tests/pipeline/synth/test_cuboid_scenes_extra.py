"""The harder cuboid layouts: columns up to three high among boxes pushed together, boxes and cylinders mixed."""

import numpy as np
import pytest

from plausible.pipeline.synth import cuboid_scenes as cs


def _footprint(obj_id: int, pose: np.ndarray) -> np.ndarray:
    """(k, 2) the convex outline on the table of a model at ``pose``, 1 mm shrunk (a cylinder as a 24-gon)."""
    from scipy.spatial import ConvexHull

    if cs.is_cylinder(obj_id):
        r, h = cs.cylinder_dims_m(obj_id)
        a = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        ring = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1) * (r - 0.001)
        pts = np.concatenate([ring + [0, 0, z] for z in (-h / 2 + 0.001, h / 2 - 0.001)])
    else:
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        pts = signs * (cs.box_size_m(obj_id) / 2 - 0.001)
    xy = (pts @ cs.quat_to_matrix(pose[3:]).T + pose[:3])[:, :2]
    return xy[ConvexHull(xy).vertices]


def _footprint_overlaps(ids, poses, roles) -> int:
    """Pairs of objects on the table whose outlines overlap."""
    polys = [_footprint(ids[k], poses[k]) for k, r in enumerate(roles) if r not in cs.ON_PREVIOUS]
    return sum(cs._overlap(a, b, 0.0) for i, a in enumerate(polys) for b in polys[i + 1 :])


def test_the_harder_categories_are_selected_by_name_only():
    assert set(cs.EXTRA_CATEGORIES) == {"clutter6", "clutter8", "mixed"}
    assert not set(cs.EXTRA_CATEGORIES) & set(cs.CATEGORIES)
    with pytest.raises(ValueError, match="needs 8 boxes"):
        cs.initial_layout("clutter8", np.random.default_rng(0), cs.TABLETOP_POOLS)


@pytest.mark.parametrize("category", cs.EXTRA_CATEGORIES)
def test_layouts_stack_on_the_object_before_and_leave_the_table_footprints_apart(category):
    tallest = []
    for seed in range(30):
        ids, poses, roles = cs.initial_layout(category, np.random.default_rng(seed), cs.REALISTIC_POOLS)
        n = {"clutter6": 6, "clutter8": 8}.get(category)
        assert len(ids) == n if n else 4 <= len(ids) <= 6
        assert len(set(ids)) == len(ids)  # one instance per model
        assert cs.acceptable(category, ids, poses, 0.0, [1.0] * len(ids), roles)
        assert _footprint_overlaps(ids, poses, roles) == 0
        height, run = 1, 1
        for k, role in enumerate(roles):
            if role in cs.ON_PREVIOUS:
                assert cs.rests_on((ids[k], poses[k]), (ids[k - 1], poses[k - 1]), tol_m=0.0015)
                run += 1
            else:
                run = 1
            height = max(height, run)
        tallest.append(height)
        cyl = [cs.is_cylinder(i) for i in ids]
        if category == "mixed":
            assert 1 <= sum(cyl) <= 2 and set(roles) <= {"clutter", "bottom", "top", "upright", "lying"}
            for i, r in zip(ids, roles):
                assert cs.is_cylinder(i) == (r in ("upright", "lying", "top"))
        else:
            assert not any(cyl) and set(roles) <= {"clutter", "bottom", "middle", "top"}
    if category == "clutter8":
        assert min(tallest) == 3  # always a column of three
    elif category == "clutter6":
        assert min(tallest) >= 2 and max(tallest) == 3


def test_the_check_refuses_a_box_fallen_off_its_column_and_a_cylinder_stood_up():
    ids, poses, roles = cs.initial_layout("clutter8", np.random.default_rng(1), cs.REALISTIC_POOLS)
    top = roles.index("top")
    fallen = poses.copy()
    fallen[top, 2] = cs.box_size_m(ids[top])[2] / 2  # on the table now
    assert not cs.acceptable("clutter8", ids, fallen, 0.0, [1.0] * len(ids), roles)
    with pytest.raises(ValueError, match="roles"):
        cs.acceptable("clutter8", ids, poses, 0.0, [1.0] * len(ids))
    for seed in range(30):
        ids, poses, roles = cs.initial_layout("mixed", np.random.default_rng(seed), cs.REALISTIC_POOLS)
        if "lying" in roles:
            break
    k = roles.index("lying")
    stood = poses.copy()
    stood[k, 3:] = [0.0, 0.0, 0.0, 1.0]
    assert cs.acceptable("mixed", ids, poses, 0.0, [1.0] * len(ids), roles)
    assert not cs.acceptable("mixed", ids, stood, 0.0, [1.0] * len(ids), roles)
