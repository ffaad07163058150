"""What the estimator's likelihood sees of one image, built the same way for the estimate job and
for the evaluation's search gap (:mod:`plausible.jobs.evaluate.search_gap`): the image in the
world frame the estimator works in, the observed points above the support plane, and the
:class:`plausible.workers.evaluator.SceneContext` a worker scores scene hypotheses with.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from plausible.datasets.bop_io import DatasetError
from plausible.datasets.dataset import Dataset, load_dataset_rgb
from plausible.jobs.common.world_frame import framed_image
from plausible.pipeline import table_region
from plausible.pipeline.geometry import camera
from plausible.pipeline.geometry.transforms import transform_points
from plausible.pipeline.pose import surface_segments
from plausible.pipeline.pose.config import EstimatorConfig, FinalCheckConfig
from plausible.pipeline.pose.methods import METHODS
from plausible.pipeline.types import ImageKey, ImageRecord, ObjectModel
from plausible.workers.evaluator import SceneContext


@dataclass(frozen=True)
class ImageEvidence:
    """One image as the estimator sees it.

    ``models`` (one :class:`ObjectModel` per listed instance, in particle order: the targets' order,
    each repeated by its count), ``valid`` (h, w) bool the pixels with a reading, ``points_world``
    (k, 3) their points (world frame, m) in that order and ``above`` (k,) bool the ones above the
    support plane."""

    record: ImageRecord
    models: list
    context: SceneContext
    valid: np.ndarray
    points_world: np.ndarray
    above: np.ndarray


@dataclass(frozen=True)
class ComparedWindow:
    """The observed depth the likelihood compares: the objects' window of the image, block-median
    downsampled by ``factor``; ``crop`` = (u0, v0, w, h) of the full image it covers."""

    depth_m: np.ndarray  # (h', w') float32
    intrinsics: camera.Intrinsics  # of the window
    crop: tuple
    factor: int

    def rgb(self, image_rgb: np.ndarray | None) -> np.ndarray | None:
        """The window's colours (h', w', 3) in 0-1 from the image's (H, W, 3) uint8, or None."""
        return surface_segments.window_rgb(image_rgb, *self.crop, self.factor)


def compared_window(record: ImageRecord, points_cam: np.ndarray, cfg) -> ComparedWindow:
    """The window around ``points_cam`` (the observed points above the table, camera frame) padded
    by ``cfg.roi_margin_px`` and downsampled until at most ``cfg.max_pixels`` remain."""
    intr = record.intrinsics
    uv = camera.project(points_cam, intr)
    u0, v0, w, h = camera.region_of_interest(uv, intr.width, intr.height, cfg.roi_margin_px)
    factor = 1
    while (w // factor) * (h // factor) > cfg.max_pixels:
        factor += 1
    crop = record.depth_m[v0 : v0 + h, u0 : u0 + w]
    depth = camera.downsample_depth(crop, factor)
    return ComparedWindow(depth, intr.cropped(u0, v0, w, h).downsampled(factor), (u0, v0, w, h), factor)


def window_segments(dataset: Dataset, record: ImageRecord, window: ComparedWindow, config: EstimatorConfig):
    """The window's smooth surface segments (h', w') int32 (-1: none), colour edges from the image's
    RGB where the dataset has one; None when the likelihood has no segment accounting."""
    if config.likelihood.partial_clip_m <= 0:
        return None
    rgb = load_dataset_rgb(dataset.root, dataset.split, record.key, record.depth_m.shape)
    return surface_segments.segment_labels(
        window.depth_m,
        window.intrinsics,
        record.T_world_cam,
        config.likelihood.segmentation,
        config.proposals.above_plane_m,
        window.rgb(rgb),
    )


def final_check_config(config: EstimatorConfig) -> FinalCheckConfig:
    """The final check of the run's estimates: ``config.final``, re-settling a moving estimate
    only for the methods that project their hypotheses (``Method.projects`` in
    :data:`plausible.pipeline.pose.methods.METHODS`: pf and icp are the ablation and the baseline
    without physics, their estimates are only tested)."""
    if METHODS[config.method].projects:
        return config.final
    return replace(config.final, resettle_rounds=0)


def image_evidence(
    dataset: Dataset, key: ImageKey, config: EstimatorConfig, model_of: Callable[[int], ObjectModel]
) -> ImageEvidence:
    """Load image ``key`` in the estimator's world frame and build its scoring context.

    ``model_of(obj_id)`` gives a model in its shape's frame
    (:meth:`plausible.datasets.dataset.Dataset.load_shape_model`, cached by the caller).
    Raises DatasetError naming the scene when the image lists no object or shows nothing above
    the support plane."""
    record = framed_image(dataset, key, config.seed, config.refine_given_plane)
    models = [model_of(obj_id) for obj_id, count in record.targets for _ in range(int(count))]
    if not models:
        raise DatasetError(f"{dataset.scene_dir(key.scene_id)}: image {key.im_id} lists no objects")
    cloud_cam = camera.organized_cloud(record.depth_m, record.intrinsics)
    valid = np.isfinite(cloud_cam[..., 2])
    points_cam = cloud_cam[valid]
    points_world = transform_points(record.T_world_cam, points_cam)
    above = table_region.on_table(points_world, config.proposals.above_plane_m)
    if np.count_nonzero(above) < 20:
        raise DatasetError(
            f"{dataset.scene_dir(key.scene_id)}: image {key.im_id} shows nothing above the support plane"
        )
    window = compared_window(record, points_cam[above], config.likelihood)
    ctx = SceneContext(
        key=f"{key.name}-{config.seed}",
        models=tuple(models),
        observed_depth_m=window.depth_m,
        intrinsics=window.intrinsics,
        T_world_cam=record.T_world_cam,
        likelihood=config.likelihood,
        physics=config.physics,
        final=final_check_config(config),
        segments=window_segments(dataset, record, window, config),
    )
    return ImageEvidence(record, models, ctx, valid, points_world, above)
