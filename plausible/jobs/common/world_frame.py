"""The world frame an image is estimated in: the same for the estimate job and the evaluation, so
an estimate's plausibility is tested on the table the estimator used."""

from __future__ import annotations

import dataclasses

import numpy as np

from plausible.datasets.dataset import Dataset
from plausible.pipeline import seeding, support_plane
from plausible.pipeline.seeding import Stream
from plausible.pipeline.types import ImageKey, ImageRecord


def framed_image(dataset: Dataset, key: ImageKey, run_seed: int, refine: bool = True) -> ImageRecord:
    """An image with the world frame the estimator works in: the support plane estimated from the
    depth when the dataset gives none, else the dataset's (moved onto the observed table where it is
    off, with ``refine``). The same for every caller with the same run seed: the evaluation tests
    an estimate's plausibility on the table the estimator used."""
    seed = seeding.image_seed(run_seed, key.scene_id, key.im_id)
    record = support_plane.resolve_world_frame(dataset.load_image(key), seeding.stream(seed, Stream.PLANE))
    if refine and not record.plane_estimated:
        record = refined_world_frame(record, seeding.stream(seed, Stream.PLANE_REFINE))
    return record


def refined_world_frame(record: ImageRecord, rng: np.random.Generator) -> ImageRecord:
    """``record`` with its given world frame moved onto the observed table where they disagree
    (:func:`plausible.pipeline.support_plane.refine_world_frame`), noting by how much."""
    refined = support_plane.refine_world_frame(record.depth_m, record.intrinsics, record.T_world_cam, rng)
    if refined is None:
        return record
    T_world_cam, angle_deg, offset_m = refined
    return dataclasses.replace(record, T_world_cam=T_world_cam, plane_refined=(angle_deg, offset_m))
