"""Hausdorff similarity, Chamfer distance and F-score."""

import numpy as np
import pytest
import trimesh

from plausible.pipeline.evaluation import shape_similarity as ss
from plausible.pipeline.geometry.sampling import sample_surface


def test_surface_samples_are_on_the_mesh_and_spread_by_area():
    box = trimesh.creation.box((0.2, 0.1, 0.1))
    p = sample_surface(np.asarray(box.vertices), np.asarray(box.faces), 20000, np.random.default_rng(0))
    on_face = np.isclose(np.abs(p), [0.1, 0.05, 0.05]).any(axis=1)
    assert on_face.all()
    # The two 0.1 x 0.1 end faces hold 0.02 / 0.1 of the area.
    assert np.mean(np.isclose(np.abs(p[:, 0]), 0.1)) == pytest.approx(0.2, abs=0.02)


def test_identical_clouds_are_fully_similar():
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 100, (2000, 3))
    m = ss.compare(a, a, 150.0, 5.0)
    assert m["similarity"] == 100.0 and m["fscore"] == 1.0 and m["chamfer"] == 0.0


def test_a_missing_part_and_a_stray_point_set_the_hausdorff_distance():
    x = np.linspace(0, 100, 101)
    true = np.stack([x, np.zeros_like(x), np.zeros_like(x)], axis=1)
    pred = true[x <= 80]  # the last 20 mm missing
    m = ss.compare(pred, true, 100.0, 5.0)
    assert m["hausdorff_true_to_pred"] == pytest.approx(20.0) and m["hausdorff_pred_to_true"] == 0.0
    assert m["similarity"] == pytest.approx(80.0)
    assert m["precision"] == 1.0 and m["recall"] == pytest.approx(86 / 101)
    stray = np.vstack([pred, [[50.0, 30.0, 0.0]]])
    assert ss.compare(stray, true, 100.0, 5.0)["hausdorff"] == pytest.approx(30.0)


def test_similarity_is_clipped_at_zero():
    assert ss.similarity(250.0, 100.0) == 0.0
    assert ss.similarity(10.0, 100.0) == pytest.approx(90.0)


def test_fscore():
    f, p, r = ss.fscore(np.array([1.0, 2.0, 10.0, 1.0]), np.array([1.0, 7.0]), 5.0)
    assert (p, r) == (0.75, 0.5) and f == pytest.approx(0.6)
