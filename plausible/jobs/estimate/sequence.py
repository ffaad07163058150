"""Sequences: the frames of a scene estimated in order, each from the last one's scene.

In a dataset marked ``"sequence": true`` (FORMATS.md, "Sequences"), or with
``TrackingConfig.mode = "on"``, every scene's images are frames of one capture in ``im_id``
order. :class:`FrameFeeder` hands the drivers the images in an order that respects that: the
first frame of every scene at once (scenes run in parallel), then each scene's next frame as
soon as its previous one is finished, with that frame's :class:`plausible.pipeline.pose.tracking.FramePrior`.
A frame whose estimate failed hands nothing on: the next one starts from scratch. On a rerun the
committed frames are skipped and the first frame left of each scene starts from the last
committed frame's rows (:func:`priors_from_rows`).
"""

from __future__ import annotations

import json
from collections import defaultdict

import numpy as np

from plausible.datasets.dataset import Dataset
from plausible.pipeline.geometry.sampling import sample_surface_with_faces
from plausible.pipeline.geometry.transforms import invert_transform, make_transform, matrix_to_pose7, quat_to_matrix
from plausible.pipeline.pose import parking, tracking
from plausible.pipeline.pose.config import EstimatorConfig
from plausible.pipeline.pose.methods import METHODS
from plausible.pipeline.types import ImageKey, ObjectModel
from plausible.schemas import estimates as S

WAIT = object()  # FrameFeeder.take: a frame is due once an earlier one of its scene is finished
SURFACE_SAMPLES = 600  # points per object of the seen-through test


def dataset_is_sequence(dataset: Dataset) -> bool:
    """Whether ``dataset_info.json`` marks the dataset's scenes as sequences (``"sequence": true``)."""
    path = dataset.root / "dataset_info.json"
    if not path.exists():
        return False
    try:
        return bool(json.loads(path.read_text()).get("sequence", False))
    except (ValueError, AttributeError):
        return False


def tracks(dataset: Dataset, config: EstimatorConfig) -> bool:
    """Whether the run estimates frame by frame (``config.sequence.mode``; ``auto``: as the dataset says),
    for the methods that track (:data:`plausible.pipeline.pose.methods.METHODS`: not ICP)."""
    if not METHODS[config.method].tracks:
        return False
    mode = config.sequence.mode
    return mode == "on" or (mode == "auto" and dataset_is_sequence(dataset))


def surface_samples(model: ObjectModel, rng: np.random.Generator, n: int = SURFACE_SAMPLES):
    """((n, 3), (n, 3)) float64: points on the model's surface (its shape frame, m) and their outward normals."""
    v, f = np.asarray(model.vertices, np.float64), np.asarray(model.faces, np.int64)
    pts, face = sample_surface_with_faces(v, f, n, rng)
    tri = v[f[face]]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    return pts, nrm


def as_feeder(keys_or_feeder):
    """A feeder as the drivers take it: the one given, or a :class:`ListFeeder` of the image keys given."""
    return keys_or_feeder if hasattr(keys_or_feeder, "take") else ListFeeder(keys_or_feeder)


class ListFeeder:
    """The images of a run that does not track: all at once, in order, none with a prior."""

    sequence = False

    def __init__(self, keys):
        self._keys = iter(keys)

    def take(self):
        """The next image, or None when there is none left."""
        return next(self._keys, None)

    def prior(self, key: ImageKey) -> None:
        """Never a prior."""
        return None

    def finished(self, result) -> None:
        """Nothing to hand on."""


class FrameFeeder:
    """The frames of every scene, each scene's in ``im_id`` order, one in flight per scene.

    Parameters
    ----------
    keys : list of ImageKey
        The frames to estimate.
    priors : dict, optional
        ``scene_id -> (im_id, FramePrior)``: the last committed frame of a scene being resumed.
    """

    sequence = True

    def __init__(self, keys, priors: dict | None = None):
        self._queue: dict[int, list[ImageKey]] = defaultdict(list)
        for k in sorted(keys, key=lambda k: (k.scene_id, k.im_id)):
            self._queue[k.scene_id].append(k)
        self.last = {s: q[-1].im_id for s, q in self._queue.items()}  # each scene's last frame to estimate
        self._busy: set[int] = set()
        self._priors: dict[int, tracking.FramePrior | None] = {s: p for s, (_, p) in (priors or {}).items()}
        self._order = sorted(self._queue)

    def take(self):
        """The next frame whose scene has none in flight; :data:`WAIT` when every scene left has one in
        flight; None when no frame is left."""
        if not any(self._queue.values()):
            return None
        for s in self._order:
            if self._queue[s] and s not in self._busy:
                self._busy.add(s)
                return self._queue[s].pop(0)
        return WAIT

    def prior(self, key: ImageKey) -> tracking.FramePrior | None:
        """The prior of a frame handed out by :meth:`take` (None for a scene's first frame)."""
        return self._priors.get(key.scene_id)

    def finished(self, result) -> None:
        """A frame's result: its scene's next frame may go, with this one's scene (none if it failed)."""
        s = result.key.scene_id
        self._busy.discard(s)
        self._priors[s] = getattr(result, "frame_prior", None) if result.status == S.STATUS_OK else None


def priors_from_rows(rows_by_key: dict, models) -> dict:
    """``scene_id -> (im_id, FramePrior)`` of each scene's last committed frame, from its estimates rows.

    The frame is not framed again: its scene is the rows' world poses (``x_m`` ... ``quat_wxyz_world``,
    the model frames' in the world frame the estimate used), its camera pose in that world that of a
    present instance's world pose and camera-frame pose (``T_world_model T_cam_model^-1``), and whether
    its world frame was given the rows' ``plane_estimated``.

    Parameters
    ----------
    rows_by_key : dict
        ``ImageKey -> list of row dicts`` of the committed frames (ok rows).
    models : callable
        ``key -> list of ObjectModel`` of a frame's instances, in particle order.
    """
    last: dict[int, ImageKey] = {}
    for key in rows_by_key:
        if key.scene_id not in last or key.im_id > last[key.scene_id].im_id:
            last[key.scene_id] = key
    return {s: (key.im_id, _prior_of_rows(rows_by_key[key], models(key))) for s, key in last.items()}


def _prior_of_rows(rows: list, insts: list) -> tracking.FramePrior:
    """The :class:`FramePrior` a frame's rows ``rows`` hand on (``insts`` its instances' models, in
    particle order); instances without a pose parked. A frame with none present is all parked: its
    camera pose and world frame change nothing (:func:`plausible.pipeline.pose.tracking.carry`)."""
    by_inst = {(r[S.OBJ_ID], r[S.INSTANCE]): r for r in rows}
    states, seen = [], {}
    T_world_cam, plane_estimated = np.eye(4), False
    half = np.array([m.half_extents for m in insts])
    for j, m in enumerate(insts):
        inst = seen.get(m.obj_id, 0)
        seen[m.obj_id] = inst + 1
        r = by_inst.get((m.obj_id, inst))
        if r is None or not r.get(S.PRESENT, True) or r.get(S.R_M2C) is None:
            states.append(parking.parked_pose(j, half[j]))
            continue
        T_world_model = make_transform(quat_to_matrix(np.asarray(r[S.QUAT_WXYZ])), [r[S.X_M], r[S.Y_M], r[S.Z_M]])
        T_cam_model = make_transform(np.reshape(r[S.R_M2C], (3, 3)), np.asarray(r[S.T_M2C_MM]) / 1000.0)
        T_world_cam, plane_estimated = T_world_model @ invert_transform(T_cam_model), bool(r[S.PLANE_ESTIMATED])
        states.append(matrix_to_pose7(m.T_model_to_shape(T_world_model)))
    return tracking.FramePrior(np.array(states), T_world_cam, not plane_estimated, None)
