"""Which seeds the benches tune on and which they measure on: the one home of both ranges.

Tune on :data:`TUNING` seeds (0-999); measure on :data:`HELD_OUT` seeds (1000-1999, the cuboid
generator's ``MEASUREMENT_SEEDS``), never tuned on. A figure from a tuning seed is a check, not a
measurement. Every bench defaults to the first held-out seed, says in its output which range the
seed it used is in (:func:`seed_note`) and warns when it is not a held-out one (:func:`warn_unless_held_out`).
"""

from __future__ import annotations

import sys

from plausible.jobs.generate.cuboids import MEASUREMENT_SEEDS

HELD_OUT = MEASUREMENT_SEEDS  # measure on these, never tune on them
TUNING = range(0, HELD_OUT.start)  # tune on these
DEFAULT = HELD_OUT.start  # every bench's default seed


def _span(r: range) -> str:
    return f"{r.start}-{r.stop - 1}"


def seed_kind(seed: int) -> str:
    """``held out``, ``tuning`` or ``outside both ranges``."""
    return "held out" if seed in HELD_OUT else "tuning" if seed in TUNING else "outside both ranges"


def seed_note(seed: int, what: str = "seed") -> str:
    """``seed 1011 (held out: 1000-1999, never tuned on)`` or ``seed 3 (tuning: 0-999; a check, not a
    measurement)``: what a bench prints beside its figures."""
    kind = seed_kind(seed)
    if kind == "held out":
        return f"{what} {seed} (held out: {_span(HELD_OUT)}, never tuned on)"
    span = f"tuning: {_span(TUNING)}" if kind == "tuning" else f"neither tuning {_span(TUNING)} nor held out"
    return f"{what} {seed} ({span}; a check, not a measurement: held out are {_span(HELD_OUT)})"


def warn_unless_held_out(seed: int, what: str = "seed") -> None:
    """A warning on stderr when ``seed`` is not a held-out seed."""
    if seed not in HELD_OUT:
        print(f"warning: {seed_note(seed, what)}", file=sys.stderr)
