"""Estimates against hand-labelled 2D boxes: is each listed object's estimate on its own object?

An estimated instance's *silhouette box* is the box around the pixels where it is the nearest
estimate (its visible silhouette: the parts in front of the other estimates). It is compared
with the labelled box of its ``obj_id`` (the box around the object's visible part, drawn on the
RGB image) by intersection over union; an estimate is *on its box* at IoU >=
:data:`ON_BOX_IOU`. A labelled object no estimate covers, and an estimate with no labelled box,
count as IoU 0.

Boxes are ``(x0, y0, x1, y1)`` in pixels: the first and last column and row, inclusive (a box
of one pixel has x0 == x1), as ``boxes2d_eval_only.json`` gives them.
"""

from __future__ import annotations

import numpy as np

ON_BOX_IOU = 0.5  # an estimate whose silhouette box overlaps its labelled box this much is on its object


def mask_box(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """The box around a mask's pixels.

    Parameters
    ----------
    mask : (h, w) bool

    Returns
    -------
    (x0, y0, x1, y1) int, inclusive pixel columns and rows; None when the mask is empty
    """
    rows = np.flatnonzero(np.any(mask, axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(np.any(mask, axis=0))
    return int(cols[0]), int(rows[0]), int(cols[-1]), int(rows[-1])


def silhouette_boxes(labels: np.ndarray, n: int) -> list[tuple[int, int, int, int] | None]:
    """The box around each instance's visible silhouette.

    Parameters
    ----------
    labels : (h, w) int
        The index of the nearest estimated instance at each pixel, -1 where none is.
    n : int
        The number of instances.

    Returns
    -------
    list of n boxes (:func:`mask_box`), None for an instance hidden everywhere or off the image
    """
    return [mask_box(labels == i) for i in range(n)]


def box_iou(a, b) -> float:
    """Intersection over union of two inclusive pixel boxes ``(x0, y0, x1, y1)``; 0 when either is None."""
    if a is None or b is None:
        return 0.0
    ax0, ay0, ax1, ay1 = (float(v) for v in a)
    bx0, by0, bx1, by1 = (float(v) for v in b)
    iw = min(ax1, bx1) - max(ax0, bx0) + 1.0
    ih = min(ay1, by1) - max(ay0, by0) + 1.0
    if iw <= 0 or ih <= 0:
        return 0.0
    inter = iw * ih
    area_a = (ax1 - ax0 + 1.0) * (ay1 - ay0 + 1.0)
    area_b = (bx1 - bx0 + 1.0) * (by1 - by0 + 1.0)
    return float(inter / (area_a + area_b - inter))


def match_boxes(estimated: list[tuple[int, tuple | None]], labelled: list[tuple[int, tuple]]) -> list[dict]:
    """Each estimated instance and each labelled object, paired by ``obj_id`` and IoU.

    Within an ``obj_id``, pairs are taken greedily, highest IoU first (one estimate per labelled
    box). A labelled object left without an estimate, and an estimate left without a labelled
    box, get IoU 0.

    Parameters
    ----------
    estimated : list of (obj_id, silhouette box or None)
        In the estimates' order.
    labelled : list of (obj_id, box)

    Returns
    -------
    list of dicts ``obj_id``, ``estimate`` (index into ``estimated`` or None), ``box_xyxy`` (the
    silhouette box or None), ``labelled_xyxy`` (or None), ``iou``: the estimates in order, then
    the labelled objects no estimate was paired with
    """
    pairs = sorted(
        (
            (box_iou(eb, lb), ei, li)
            for ei, (eo, eb) in enumerate(estimated)
            for li, (lo, lb) in enumerate(labelled)
            if int(eo) == int(lo)
        ),
        key=lambda p: (-p[0], p[1], p[2]),
    )
    of_estimate: dict[int, tuple[float, int]] = {}
    taken: set[int] = set()
    for iou, ei, li in pairs:
        if ei not in of_estimate and li not in taken:
            of_estimate[ei] = (iou, li)
            taken.add(li)
    rows = []
    for ei, (obj_id, box) in enumerate(estimated):
        iou, li = of_estimate.get(ei, (0.0, None))
        lab = None if li is None else _plain(labelled[li][1])
        rows.append({"obj_id": int(obj_id), "estimate": ei, "box_xyxy": _plain(box), "labelled_xyxy": lab, "iou": iou})
    for li, (obj_id, box) in enumerate(labelled):
        if li not in taken:
            rows.append(
                {"obj_id": int(obj_id), "estimate": None, "box_xyxy": None, "labelled_xyxy": _plain(box), "iou": 0.0}
            )
    return rows


def on_box_summary(rows: list[dict], threshold: float = ON_BOX_IOU) -> dict:
    """Of :func:`match_boxes` rows: ``labelled_boxes`` (labelled objects), ``on_box`` (of them, paired
    with an estimate at IoU >= ``threshold``) and ``box_iou_min`` (the lowest IoU of a labelled
    object, 0 when one has no estimate; None without labelled objects)."""
    ious = [r["iou"] for r in rows if r["labelled_xyxy"] is not None]
    return {
        "labelled_boxes": len(ious),
        "on_box": int(sum(v >= threshold for v in ious)),
        "box_iou_min": float(min(ious)) if ious else None,
    }


def _plain(box) -> list[int] | None:
    return None if box is None else [int(v) for v in box]
