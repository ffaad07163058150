"""What can happen to an object between two frames of a sequence, and when it counts as moved.

The one vocabulary of events (FORMATS.md, "Sequences") that the generator writes into
``scene_events.json``, the tracker reports per instance row and the evaluation counts:
``added`` (absent before, present now), ``removed`` (the reverse), ``moved`` (present in both,
:func:`is_moved`), ``none`` (nothing happened; never written as a ground-truth event).

The one ``moved`` rule: an object present in two frames moved when its centre went farther than
:attr:`MovedRule.position_m` or it turned farther than :attr:`MovedRule.turn_deg` *up to its
symmetries* (a box turned half about one of its axes looks as it did: it did not move). The
generator (:mod:`plausible.pipeline.synth.sequences`) and the tracker
(:mod:`plausible.pipeline.pose.tracking`) both decide with it, each configured with a
:class:`MovedRule`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plausible.pipeline.geometry.symmetry import closest_symmetric_rotation
from plausible.pipeline.geometry.transforms import geodesic_angle

NONE = "none"  # nothing happened to the object
EVENT_KINDS = ("moved", "added", "removed")  # the events that are something happening
EVENTS = (NONE, *EVENT_KINDS)  # every value of an estimate row's ``event``


@dataclass(frozen=True)
class MovedRule:
    """When an object present in two frames moved (m, deg)."""

    position_m: float = 0.01  # its centre went farther than this ...
    turn_deg: float = 5.0  # ... or it turned farther than this, up to its symmetries


def is_moved(T_before: np.ndarray, T_after: np.ndarray, symmetries: np.ndarray, rule: MovedRule = MovedRule()) -> bool:
    """Whether an object went from ``T_before`` to ``T_after`` past ``rule``'s thresholds.

    Parameters
    ----------
    T_before, T_after : (4, 4) float64
        The object's poses in one frame (world, m).
    symmetries : (s, 3, 3) float64
        Its symmetry rotations (model frame; the identity among them): the turn is measured to the
        nearest of ``T_before``'s rotation composed with each.
    rule : MovedRule
    """
    if np.linalg.norm(T_after[:3, 3] - T_before[:3, 3]) > rule.position_m:
        return True
    R_after = T_after[:3, :3]
    turn_rad = geodesic_angle(closest_symmetric_rotation(R_after, T_before[:3, :3], symmetries), R_after)
    return bool(turn_rad > np.deg2rad(rule.turn_deg))
