"""Layouts of mesh clutter: stacked objects start on their support, touching ones beside it, apart ones apart."""

import itertools

import numpy as np

from plausible.pipeline.geometry.raycast import CORNER_SIGNS
from plausible.pipeline.synth import mesh_scenes


def _box(size) -> mesh_scenes.ObjectShape:
    hull = CORNER_SIGNS * np.asarray(size) / 2
    return mesh_scenes.ObjectShape(hull, np.eye(3), np.eye(3)[None], np.ones(1), True)


def _world(shape, T):
    return shape.hull_m @ T[:3, :3].T + T[:3, 3]


def test_each_relation_starts_where_it_says():
    shapes = [_box((0.10, 0.07, 0.05)), _box((0.06, 0.05, 0.04)), _box((0.08, 0.03, 0.03))]
    cfg = mesh_scenes.MeshSceneConfig(upright=1.0)
    seen = set()
    for seed in range(40):
        got = mesh_scenes.sample_layout(shapes, np.random.default_rng(seed), cfg)
        assert got is not None
        T, relations = got
        pts = [_world(s, Ti) for s, Ti in zip(shapes, T)]
        assert relations[0] == "apart" and all(r in mesh_scenes.RELATIONS for r in relations)
        for i, rel in enumerate(relations):
            seen.add(rel)
            low = pts[i][:, 2].min()
            if rel == "stacked":  # just above the top of some other object, over it
                tops = [p[:, 2].max() for k, p in enumerate(pts) if k != i]
                assert min(abs(low - cfg.drop_m - t) for t in tops) < 1e-9
            else:
                assert abs(low - cfg.drop_m) < 1e-9  # on the table
        for i, j in itertools.combinations(range(len(shapes)), 2):
            if "apart" in (relations[i], relations[j]) and "stacked" not in (relations[i], relations[j]):
                lo_i, hi_i, lo_j, hi_j = pts[i].min(0), pts[i].max(0), pts[j].min(0), pts[j].max(0)
                if relations[max(i, j)] == "apart":  # placed apart: 1 cm between the footprints' boxes
                    assert np.any(lo_i[:2] > hi_j[:2] + 0.0099) or np.any(lo_j[:2] > hi_i[:2] + 0.0099)
    assert seen == set(mesh_scenes.RELATIONS)


def test_draw_objects_respects_the_instance_cap():
    cfg = mesh_scenes.MeshSceneConfig(objects=(6, 6), max_instances=2)
    for seed in range(10):
        ids = mesh_scenes.draw_objects([1, 2, 3], np.random.default_rng(seed), cfg)
        assert len(ids) == 6 and all(ids.count(i) <= 2 for i in ids)
