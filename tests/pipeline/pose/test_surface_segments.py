"""Smooth surface segments of the observed depth (pipeline/pose/surface_segments.py)."""

import numpy as np

from plausible.pipeline.geometry import camera
from plausible.pipeline.pose import surface_segments
from plausible.pipeline.pose.config import SegmentationConfig

INTR = camera.Intrinsics(100.0, 100.0, 39.5, 29.5, 80, 60)
T_WORLD_CAM = np.array(
    [[1.0, 0, 0, 0], [0, -1.0, 0, 0], [0, 0, -1.0, 1.0], [0, 0, 0, 1.0]]
)  # looking straight down from 1 m


def _scene():
    """Depth of a table at 1 m with two blocks side by side touching: 10 cm and 5 cm tall."""
    depth = np.full((60, 80), 1.0, np.float32)
    depth[20:40, 15:40] = 0.90
    depth[20:40, 40:65] = 0.95
    return depth


def test_blocks_of_different_heights_are_separate_segments_and_the_table_none():
    labels = surface_segments.segment_labels(_scene(), INTR, T_WORLD_CAM, SegmentationConfig(), 0.01)
    assert labels.shape == (60, 80) and labels[5, 5] == -1  # the table
    a, b = labels[30, 25], labels[30, 55]
    assert a >= 0 and b >= 0 and a != b
    assert np.count_nonzero(labels == a) > 0.8 * 20 * 25  # the top, less its edge pixels


def test_a_colour_edge_splits_a_flat_surface_that_depth_does_not():
    depth = np.full((60, 80), 1.0, np.float32)
    depth[20:40, 15:65] = 0.90  # one flat top
    rgb = np.zeros((60, 80, 3))
    rgb[:, :40] = (0.9, 0.1, 0.1)
    rgb[:, 40:] = (0.1, 0.1, 0.9)
    without = surface_segments.segment_labels(depth, INTR, T_WORLD_CAM, SegmentationConfig(), 0.01)
    assert without[30, 25] == without[30, 55] >= 0
    split = surface_segments.segment_labels(depth, INTR, T_WORLD_CAM, SegmentationConfig(), 0.01, rgb)
    assert split[30, 25] >= 0 and split[30, 55] >= 0 and split[30, 25] != split[30, 55]
    # the colour edge's own pixels are given back to the nearest segment: little lost on the top
    assert np.count_nonzero(split >= 0) >= 0.97 * np.count_nonzero(without >= 0)


def test_window_rgb_crops_and_block_averages():
    rgb = np.zeros((8, 8, 3), np.uint8)
    rgb[2:4, 2:4] = 255
    out = surface_segments.window_rgb(rgb, 2, 2, 4, 4, 2)
    assert out.shape == (2, 2, 3) and np.allclose(out[0, 0], 1.0) and np.allclose(out[1, 1], 0.0)
    assert surface_segments.window_rgb(None, 0, 0, 4, 4, 2) is None


def test_colour_edges_find_a_soft_step_and_not_faint_noise():
    rgb = np.full((20, 20, 3), 0.5)
    rgb[:, 10:] = (0.5, 0.75, 0.5)  # a 0.25 step, the kind between two pale objects in shadow
    rgb[:, 9] = (0.5, 0.625, 0.5)  # spread over a pixel, as block averaging leaves it
    noise = np.random.default_rng(0).normal(0.0, 0.01, rgb.shape)
    edges = surface_segments.colour_edges(rgb + noise, 0.7, 0.12)
    assert edges[:, 9:11].all(axis=1).mean() > 0.9  # the step cut along its whole length
    assert not edges[:, :6].any() and not edges[:, 14:].any()  # the noise on each side cuts nothing
