"""Events and presence in sequences: what an estimate reported against what happened, counted.

A sequence's ground truth lists per frame the events since the previous frame (FORMATS.md,
"Sequences"; the generator's ``scene_events.json``): ``{"obj_id", "event", "action"}`` with
``event`` one of :data:`EVENT_KINDS` and ``action`` what the robot did (pick, place, push,
stack). The estimate reports an ``event`` per instance row. An event is keyed by
``(scene_id, im_id, obj_id, event)``: it is detected only when reported in the frame it
happens. An event reported one frame late is a miss (a false negative in its frame) *and* an
invented event (a false positive in the next frame); :func:`match_events` also lists such pairs
as ``late``, for information only. Instances of one obj_id are counted as a multiset.

Presence compares the instances reported present in a frame with the frame's ground truth:
those reported present that the frame does not hold, those it holds that were reported away,
and those it holds of which the frame has no row at all (a failed image).

Rows are plain dicts: the estimates rows of :mod:`plausible.schemas.estimates` (only
``scene_id``, ``im_id``, ``status``, ``obj_id``, ``present`` and ``event`` are read).
"""

from __future__ import annotations

from collections import Counter

from plausible.pipeline.events import EVENT_KINDS

NO_ACTION = "none"  # the action of a frame where nothing happened


def truth_events(scene_events: dict[int, dict], frames: set | None = None) -> list[dict]:
    """The ground-truth events as flat rows, sorted by scene, frame and obj_id.

    Parameters
    ----------
    scene_events : dict
        ``scene_id -> {"<im_id>" or im_id: [{"obj_id", "event", "action"}, ...]}`` (the
        ``scene_events.json`` of each scene).
    frames : set of (scene_id, im_id), optional
        Only the events of these frames (the frames the run estimated); all when None.

    Returns
    -------
    list of dict
        ``{"scene_id", "im_id", "obj_id", "event", "action"}`` per event.
    """
    out = []
    for scene_id, by_frame in scene_events.items():
        for im_id, events in by_frame.items():
            key = (int(scene_id), int(im_id))
            if frames is not None and key not in frames:
                continue
            for e in events:
                out.append(
                    {
                        "scene_id": key[0],
                        "im_id": key[1],
                        "obj_id": int(e["obj_id"]),
                        "event": str(e["event"]),
                        "action": str(e.get("action") or NO_ACTION),
                    }
                )
    return sorted(out, key=lambda e: (e["scene_id"], e["im_id"], e["obj_id"], e["event"]))


def reported_events(rows: list[dict]) -> list[dict]:
    """The events an estimate reported: ``{"scene_id", "im_id", "obj_id", "event"}`` per ``ok`` row
    whose ``event`` is one of :data:`EVENT_KINDS` (``none``, null and error rows report none)."""
    return [
        {"scene_id": int(r["scene_id"]), "im_id": int(r["im_id"]), "obj_id": int(r["obj_id"]), "event": r["event"]}
        for r in rows
        if r.get("status") == "ok" and r.get("event") in EVENT_KINDS and r.get("obj_id") is not None
    ]


def _key(e: dict) -> tuple[int, int, int, str]:
    return e["scene_id"], e["im_id"], e["obj_id"], e["event"]


def frame_actions(truth: list[dict]) -> dict[tuple[int, int], str]:
    """``(scene_id, im_id) -> action`` of the frames where something happened (the action of the
    frame's first event); a frame not in it had :data:`NO_ACTION`."""
    out: dict = {}
    for e in truth:
        out.setdefault((e["scene_id"], e["im_id"]), e["action"])
    return out


def match_events(truth: list[dict], reported: list[dict]) -> dict:
    """Pair reported events with those that happened, in the same frame only.

    Parameters
    ----------
    truth : list of dict
        :func:`truth_events` rows.
    reported : list of dict
        :func:`reported_events` rows.

    Returns
    -------
    dict
        ``matched`` (the truth rows detected), ``missed`` (truth rows not reported in their
        frame: false negatives), ``invented`` (reported rows that did not happen in that frame:
        false positives, each with the ``action`` of its frame, :data:`NO_ACTION` where nothing
        happened) and ``late`` (``{"scene_id", "im_id", "obj_id", "event", "action"}`` of the
        missed events reported in the next frame instead; each is also in ``missed`` and its
        report in ``invented``).
    """
    left = Counter(_key(e) for e in reported)
    matched, missed = [], []
    for e in truth:
        k = _key(e)
        if left[k] > 0:
            left[k] -= 1
            matched.append(e)
        else:
            missed.append(e)
    actions = frame_actions(truth)
    invented = []
    for e in reported:  # in the reported order; the surplus of each key
        k = _key(e)
        if left[k] > 0:
            left[k] -= 1
            invented.append({**e, "action": actions.get((e["scene_id"], e["im_id"]), NO_ACTION)})
    spare = Counter(_key(e) for e in invented)
    late = []
    for e in missed:
        nxt = (e["scene_id"], e["im_id"] + 1, e["obj_id"], e["event"])
        if spare[nxt] > 0:
            spare[nxt] -= 1
            late.append(dict(e))
    return {"matched": matched, "missed": missed, "invented": invented, "late": late}


def _ratio(num: int, den: int) -> float | None:
    return num / den if den else None


def detection_counts(tp: int, fp: int, fn: int) -> dict:
    """``tp``, ``fp``, ``fn``, ``truth`` (tp + fn), ``reported`` (tp + fp), ``precision`` and
    ``recall`` (None where their denominator is 0)."""
    return {
        "truth": tp + fn,
        "reported": tp + fp,
        "tp": tp,
        "fp": fp,
        "fn": fn,
        "precision": _ratio(tp, tp + fp),
        "recall": _ratio(tp, tp + fn),
    }


def event_summary(truth: list[dict], reported: list[dict]) -> dict:
    """Event detection counts (:func:`match_events`) per event kind, per action and over all.

    Returns
    -------
    dict
        ``by_event`` (each of :data:`EVENT_KINDS`) and ``by_action`` (each action of the truth,
        and :data:`NO_ACTION` when events were invented in frames where nothing happened): each
        :func:`detection_counts`; a false positive counts under the action of the frame it was
        reported in. ``all``: over every event; ``late``: how many missed events were reported
        one frame late (each also counted as one false negative and one false positive);
        ``missed``, ``invented`` and ``late_events``: the rows.
    """
    m = match_events(truth, reported)

    def counts(field: str, value: str) -> dict:
        return detection_counts(
            sum(e[field] == value for e in m["matched"]),
            sum(e[field] == value for e in m["invented"]),
            sum(e[field] == value for e in m["missed"]),
        )

    actions = sorted({e["action"] for e in truth} | {e["action"] for e in m["invented"]})
    return {
        "by_event": {k: counts("event", k) for k in EVENT_KINDS},
        "by_action": {a: counts("action", a) for a in actions},
        "all": detection_counts(len(m["matched"]), len(m["invented"]), len(m["missed"])),
        "late": len(m["late"]),
        "missed": m["missed"],
        "invented": m["invented"],
        "late_events": m["late"],
    }


def presence_summary(truth: dict[tuple[int, int], list[int]], rows: list[dict]) -> dict:
    """How the instances reported present and away in each frame compare with the frame's ground truth.

    Parameters
    ----------
    truth : dict
        ``(scene_id, im_id) -> obj_ids`` of the instances the frame holds (its ``scene_gt``), for
        every frame evaluated (a frame with none: ``[]``).
    rows : list of dict
        The estimates rows of those frames (others are left out); ``present`` null counts as present.

    Returns
    -------
    dict
        ``frames``; ``truth_instances``; ``reported_present`` and ``reported_away``;
        ``present_right`` and ``away_right``; ``present_not_in_truth`` (reported present, not in
        the frame's ground truth), ``away_in_truth`` (in the ground truth, reported away) and
        ``unreported`` (in the ground truth, no row: the image failed), so that
        ``truth_instances = present_right + away_in_truth + unreported``,
        ``reported_present = present_right + present_not_in_truth`` and
        ``reported_away = away_right + away_in_truth``; ``errors``: ``{"scene_id", "im_id",
        "obj_id", "error"}`` per wrong instance, ``error`` one of ``present_not_in_truth``,
        ``away_in_truth``, ``unreported``.
    """
    present: dict = {k: Counter() for k in truth}
    away: dict = {k: Counter() for k in truth}
    for r in rows:
        k = (int(r["scene_id"]), int(r["im_id"]))
        if k not in truth or r.get("status") != "ok" or r.get("obj_id") is None:
            continue
        (away if r.get("present") is False else present)[k][int(r["obj_id"])] += 1
    out = dict.fromkeys(
        (
            "truth_instances",
            "reported_present",
            "reported_away",
            "present_right",
            "away_right",
            "present_not_in_truth",
            "away_in_truth",
            "unreported",
        ),
        0,
    )
    errors = []
    for k in sorted(truth):
        held = Counter(int(o) for o in truth[k])
        for obj_id in sorted(set(held) | set(present[k]) | set(away[k])):
            g, p, a = held[obj_id], present[k][obj_id], away[k][obj_id]
            wrong = {
                "present_not_in_truth": max(0, p - g),
                "away_in_truth": min(a, max(0, g - p)),
            }
            wrong["unreported"] = max(0, g - p - a)
            out["truth_instances"] += g
            out["reported_present"] += p
            out["reported_away"] += a
            out["present_right"] += min(p, g)
            out["away_right"] += a - wrong["away_in_truth"]
            for name, n in wrong.items():
                out[name] += n
                errors += [{"scene_id": k[0], "im_id": k[1], "obj_id": obj_id, "error": name} for _ in range(n)]
    return {"frames": len(truth), **out, "errors": errors}
