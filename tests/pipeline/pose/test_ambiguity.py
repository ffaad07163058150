"""The estimate's per-object margins: distinct hypotheses archived, symmetric turns not counted."""

import numpy as np

from plausible.pipeline.geometry import symmetry
from plausible.pipeline.geometry.transforms import rotvec_to_quat
from plausible.pipeline.pose import ambiguity

HALF = np.array([[0.05, 0.04, 0.03], [0.06, 0.03, 0.02]])
SYMS = [symmetry.box_symmetries(2 * h) for h in HALF]


def _scene(yaw0=0.0, x1=0.2):
    return np.array([[0.0, 0.0, 0.03, *rotvec_to_quat(np.array([0, 0, yaw0]))], [x1, 0.0, 0.02, 1.0, 0.0, 0.0, 0.0]])


def test_a_quarter_turn_is_an_alternative_a_half_turn_is_not():
    best = _scene()
    archive = ambiguity.HypothesisArchive(SYMS)
    archive.add(np.stack([best, _scene(yaw0=np.pi), _scene(yaw0=np.pi / 2)]), np.array([-10.0, -10.5, -11.0]))
    # the half turn is the same place (a box symmetry); the quarter turn is another
    assert len(archive.places[0]) == 2 and len(archive.places[1]) == 1
    margins = archive.margins(best, -10.0)
    assert np.isclose(margins[0], 1.0)
    assert margins[1] == ambiguity.NO_ALTERNATIVE  # the second box never moved


def test_moved_object_gets_the_margin_of_its_best_rival_and_confidence_orders_them():
    best = _scene()
    archive = ambiguity.HypothesisArchive(SYMS)
    archive.add(np.stack([best, _scene(x1=0.3), _scene(x1=0.5)]), np.array([-5.0, -5.2, -40.0]))
    m = archive.margins(best, -5.0)
    assert np.isclose(m[1], 0.2) and m[0] == ambiguity.NO_ALTERNATIVE
    c = ambiguity.confidence(m)
    assert 0.5 < c[1] < 0.6 and c[0] > 0.999


def test_capacity_keeps_the_best():
    archive = ambiguity.HypothesisArchive(SYMS, capacity=3)
    scenes = np.stack([_scene(x1=0.2 + 0.05 * i) for i in range(6)])
    archive.add(scenes, -np.arange(6.0))
    assert sorted(archive.loglik[1]) == [-2.0, -1.0, 0.0]
    assert archive.loglik[0] == [0.0]  # object 0 never moved: one place, its best score
