"""What is on the table: a wall beyond it and a floor below it are not objects."""

import numpy as np

from plausible.pipeline import table_region


def _capture(rng):
    table = np.column_stack([rng.uniform(-0.4, 0.4, 4000), rng.uniform(-0.3, 0.3, 4000), rng.normal(0, 0.002, 4000)])
    floor = np.column_stack([rng.uniform(-1.5, 1.5, 3000), rng.uniform(0.35, 1.5, 3000), np.full(3000, -0.75)])
    wall = np.column_stack([rng.uniform(-1.0, 1.0, 2000), np.full(2000, 0.9), rng.uniform(-0.75, 1.0, 2000)])
    box = np.column_stack([rng.uniform(0.3, 0.42, 500), rng.uniform(-0.05, 0.05, 500), np.full(500, 0.08)])
    return table, floor, wall, box


def test_objects_over_the_table_are_kept_the_wall_is_not():
    rng = np.random.default_rng(1)
    table, floor, wall, box = _capture(rng)
    pts = np.vstack([table, floor, wall, box])
    keep = table_region.on_table(pts, 0.01)
    n_t, n_f, n_w = len(table), len(floor), len(wall)
    assert keep[-len(box) :].all()  # overhanging the edge by 2 cm still counts
    assert not keep[n_t + n_f : n_t + n_f + n_w].any()
    assert not keep[n_t : n_t + n_f].any()


def test_without_table_points_everything_above_counts():
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(-1, 1, 300), rng.uniform(-1, 1, 300), rng.uniform(0.05, 0.9, 300)])
    assert table_region.on_table(pts, 0.01).all()


def test_a_wall_flush_with_the_table_edge_is_dropped_the_box_against_it_kept():
    rng = np.random.default_rng(5)
    table, floor, _, _ = _capture(rng)
    wall = np.column_stack([rng.uniform(-0.4, 0.4, 6000), np.full(6000, 0.3), rng.uniform(0.0, 0.55, 6000)])
    wall[:, 1] += rng.normal(0, 0.003, len(wall))
    box = np.column_stack([rng.uniform(-0.05, 0.05, 800), rng.uniform(0.2, 0.27, 800), rng.uniform(0.0, 0.1, 800)])
    pts = np.vstack([table, floor, wall, box])
    keep = table_region.on_table(pts, 0.01)
    n_w = len(wall)
    wall_kept = keep[len(table) + len(floor) : len(table) + len(floor) + n_w]
    assert wall_kept.mean() < 0.02
    assert keep[-len(box) :].mean() > 0.85  # its points more than 2 cm from the wall stay
