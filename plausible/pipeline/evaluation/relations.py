"""Stated support relations against the estimate's ``supported_by``.

A dataset may state what its objects rest on (``dataset_info.json``'s ``relations``, README
"Evaluation"): ``{"obj_id": 4, "on": [0, 2]}`` says object 4 rests on the table (0) and on
object 2, as FORMATS.md's ``supported_by`` writes it. A relation holds when an estimated
instance of that ``obj_id`` has every id of ``on`` in its ``supported_by`` (it may touch more);
an object with no estimate breaks its relations.
"""

from __future__ import annotations


def relations_held(relations: list[dict], supported_by: list[tuple[int, list[int] | None]]) -> list[dict]:
    """Each stated relation, with whether the estimate holds it.

    Parameters
    ----------
    relations : list of {"obj_id": int, "on": list of int}
        0 in ``on`` is the support plane.
    supported_by : list of (obj_id, supported_by or None)
        The image's estimated instances (None: the run gave no ``supported_by``).

    Returns
    -------
    list of dicts ``obj_id``, ``on`` and ``held`` (bool), in the relations' order
    """
    out = []
    for rel in relations:
        want = {int(s) for s in rel["on"]}
        held = any(
            int(obj_id) == int(rel["obj_id"]) and sup is not None and want <= {int(s) for s in sup}
            for obj_id, sup in supported_by
        )
        out.append({"obj_id": int(rel["obj_id"]), "on": sorted(want), "held": bool(held)})
    return out
