"""What a real capture shows besides the objects: a finite table, the floor beyond it, a wall in
some scenes, and a camera placed (and its extrinsics reported) as a person would.

Pure sampling, in the world frame of FORMATS.md (z up, the table top is the plane z = 0, metres).
The generators build meshes of the :class:`Slab` boxes and render them; this module never
renders. The cuboid generator (:mod:`plausible.jobs.generate.cuboids`) uses it, and so can any
other generator that needs a realistic camera and surroundings:

    table = sample_table(rng, footprint_xy)
    T_world_cam = sample_view(rng, centre, object_points, intr, table)   # or sample_camera(rng, centre)
    slabs = surroundings_slabs(rng, table, T_world_cam)
    T_world_cam_given, err = perturb_extrinsics(rng, T_world_cam)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plausible.pipeline.geometry import camera
from plausible.pipeline.geometry.camera import Intrinsics
from plausible.pipeline.geometry.transforms import invert_transform, make_transform, quat_to_matrix, rotvec_to_quat
from plausible.pipeline.synth.views import look_at


@dataclass(frozen=True)
class SurroundingsConfig:
    """Ranges of the surroundings' sizes and placements (m, probabilities)."""

    table_length_m: tuple = (0.6, 1.2)  # the table top's longer side
    table_width_m: tuple = (0.5, 0.9)  # its shorter side
    table_thickness_m: tuple = (0.02, 0.04)  # the top slab
    table_margin_m: float = 0.06  # the least distance from the objects' footprint to the table's edge
    floor_drop_m: tuple = (0.7, 0.8)  # the floor this far below the table top
    legs_probability: float = 0.7  # a scene's table has four legs
    leg_side_m: tuple = (0.035, 0.06)  # square legs
    wall_probability: float = 0.4  # a wall behind the table, facing the camera
    wall_gap_m: tuple = (0.05, 0.6)  # from the table's far edge to the wall
    wall_height_m: float = 2.4


@dataclass(frozen=True)
class CameraConfig:
    """Ranges of a hand-placed camera, seen from the objects (m, degrees)."""

    distance_m: tuple = (0.7, 1.5)  # eye to the objects' centre
    elevation_deg: tuple = (35.0, 70.0)  # of the line of sight above the table
    roll_deg: float = 4.0  # uniform in +-roll about the optical axis
    target_jitter_m: float = 0.04  # the look-at point, uniform in a cube of this half-size


@dataclass(frozen=True)
class ExtrinsicsError:
    """How far the written extrinsics are off the truth: ranges of the world frame's rotation
    (deg, about a random axis) and translation (m, in a random direction)."""

    rotation_deg: tuple = (1.0, 4.0)
    translation_m: tuple = (0.005, 0.015)


@dataclass(frozen=True)
class Table:
    """A table top: ``size_m`` (length, width, thickness) of the slab whose top face is z = 0,
    centred at ``centre_xy_m`` and turned by ``yaw_rad`` about world z."""

    size_m: np.ndarray  # (3,)
    centre_xy_m: np.ndarray  # (2,)
    yaw_rad: float

    def axes(self) -> np.ndarray:
        """(2, 2) the table's long and short horizontal axes as rows (world xy)."""
        c, s = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        return np.array([[c, s], [-s, c]])

    def local_xy(self, points_xy: np.ndarray) -> np.ndarray:
        """(k, 2) world xy points (k, 2) in the table's axes, from its centre."""
        return (np.asarray(points_xy, np.float64) - self.centre_xy_m) @ self.axes().T

    def contains(self, points_xy: np.ndarray, margin_m: float = 0.0) -> np.ndarray:
        """(k,) bool: the points (k, 2) are on the table top, ``margin_m`` inside its edges."""
        local = np.abs(self.local_xy(np.atleast_2d(points_xy)))
        return np.all(local <= self.size_m[:2] / 2 - margin_m, axis=1)


@dataclass(frozen=True)
class Slab:
    """A box of the surroundings: ``size_m`` (3,) posed by ``T_world`` (4, 4), its ``kind``
    (``table``, ``leg``, ``floor``, ``wall``) and an RGB ``color`` in [0, 1]."""

    kind: str
    size_m: np.ndarray
    T_world: np.ndarray
    color: tuple


def _yaw_transform(yaw: float, centre: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return make_transform(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), centre)


def sample_table(
    rng: np.random.Generator, footprint_xy: np.ndarray, config: SurroundingsConfig = SurroundingsConfig()
) -> Table:
    """A table whose top holds the objects' footprint ``footprint_xy`` (k, 2) world xy points (m),
    at least ``config.table_margin_m`` from its edges, at a random place under them.

    The objects sit anywhere on the table, near an edge or in the middle, so that the table's
    edges and the floor beyond them are often in view.
    """
    pts = np.atleast_2d(np.asarray(footprint_xy, np.float64))
    size = np.array(
        [
            rng.uniform(*config.table_length_m),
            rng.uniform(*config.table_width_m),
            rng.uniform(*config.table_thickness_m),
        ]
    )
    yaw = rng.uniform(0.0, np.pi)
    probe = Table(size, np.zeros(2), yaw)
    local = probe.local_xy(pts)
    lo, hi = local.min(axis=0), local.max(axis=0)
    half = size[:2] / 2 - config.table_margin_m
    # The table's centre, in its own axes from the world origin: within [hi - half, lo + half].
    low, high = hi - half, lo + half
    if np.any(low > high):  # footprint wider than the table allows: centre it, grow the table
        size[:2] = np.maximum(size[:2], (hi - lo) + 2 * config.table_margin_m)
        off = (lo + hi) / 2
    else:
        off = rng.uniform(low, high)
    return Table(size, off @ probe.axes(), yaw)


def sample_camera(rng: np.random.Generator, centre_m: np.ndarray, config: CameraConfig = CameraConfig()) -> np.ndarray:
    """``T_world_cam`` (4, 4) of an OpenCV camera looking at ``centre_m`` (3,) (the objects) from a
    random azimuth, ``config.distance_m`` away at ``config.elevation_deg``, slightly rolled."""
    az = rng.uniform(0.0, 2 * np.pi)
    el = np.deg2rad(rng.uniform(*config.elevation_deg))
    dist = rng.uniform(*config.distance_m)
    target = np.asarray(centre_m, np.float64) + rng.uniform(-1, 1, 3) * config.target_jitter_m
    eye = np.asarray(centre_m, np.float64) + dist * np.array(
        [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]
    )
    T = look_at(eye, target)
    roll = np.deg2rad(rng.uniform(-config.roll_deg, config.roll_deg))
    T[:3, :3] = T[:3, :3] @ quat_to_matrix(rotvec_to_quat(np.array([0.0, 0.0, roll])))
    return T


def floor_fraction(T_world_cam: np.ndarray, intr: Intrinsics, table: Table, step: int = 8) -> float:
    """Share of a coarse grid of pixels (every ``step``-th) whose ray misses the table top: what
    the floor, the legs or a wall fill (objects ignored)."""
    u, v = np.meshgrid(np.arange(0, intr.width, step), np.arange(0, intr.height, step))
    rays = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u, float)], -1).reshape(-1, 3)
    d = rays @ T_world_cam[:3, :3].T
    o = T_world_cam[:3, 3]
    down = d[:, 2] < 0
    s = -o[2] / np.where(down, d[:, 2], -1.0)
    on_table = down & table.contains(o[:2] + s[:, None] * d[:, :2])
    return float(np.mean(~on_table))


def points_in_view(T_world_cam: np.ndarray, intr: Intrinsics, points_world: np.ndarray, margin_px: float) -> bool:
    """Whether all ``points_world`` (k, 3) are in front of the camera and project inside the image,
    ``margin_px`` from its border."""
    T_cw = invert_transform(T_world_cam)
    pts = np.asarray(points_world, np.float64) @ T_cw[:3, :3].T + T_cw[:3, 3]
    if np.any(pts[:, 2] <= 0.05):
        return False
    uv = camera.project(pts, intr)
    hi = np.array([intr.width - 1, intr.height - 1]) - margin_px
    return bool(np.all(uv >= margin_px) and np.all(uv <= hi))


def sample_view(
    rng: np.random.Generator,
    centre_m: np.ndarray,
    points_world: np.ndarray,
    intr: Intrinsics,
    table: Table,
    config: CameraConfig = CameraConfig(),
    margin_px: float = 4.0,
    min_floor_fraction: float = 0.04,
    tries: int = 12,
) -> np.ndarray | None:
    """A camera (:func:`sample_camera`, aimed 3 cm above ``centre_m``'s xy) that keeps the objects'
    ``points_world`` (k, 3) in the image and, when one of ``tries`` draws does, shows at least
    ``min_floor_fraction`` of floor (:func:`floor_fraction`); the first in-view draw otherwise;
    None when no draw keeps the objects in view."""
    aim = np.array([centre_m[0], centre_m[1], 0.03])
    fallback = None
    for _ in range(tries):
        T = sample_camera(rng, aim, config)
        if not points_in_view(T, intr, points_world, margin_px):
            continue
        if floor_fraction(T, intr, table) >= min_floor_fraction:
            return T
        fallback = T if fallback is None else fallback
    return fallback


def _legs(rng: np.random.Generator, table: Table, floor_z: float, config: SurroundingsConfig) -> list[Slab]:
    side = rng.uniform(*config.leg_side_m)
    inset = side / 2 + rng.uniform(0.02, 0.06)
    height = -floor_z - table.size_m[2]
    out = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            local = np.array([sx * (table.size_m[0] / 2 - inset), sy * (table.size_m[1] / 2 - inset)])
            xy = table.centre_xy_m + local @ table.axes()
            T = _yaw_transform(table.yaw_rad, np.array([xy[0], xy[1], floor_z + height / 2]))
            out.append(Slab("leg", np.array([side, side, height]), T, (0.25, 0.22, 0.2)))
    return out


def _wall(rng: np.random.Generator, table: Table, T_world_cam: np.ndarray, floor_z: float, config) -> Slab:
    """A wall behind the table as the camera sees it, facing the camera's horizontal direction."""
    view = T_world_cam[:3, 2].copy()  # the optical axis, world
    view[2] = 0.0
    view /= np.linalg.norm(view)
    corners = table.centre_xy_m + (np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]]) * table.size_m[:2] / 2) @ table.axes()
    far = float(np.max(corners @ view[:2]))  # the table's farthest extent along the view
    dist = far + rng.uniform(*config.wall_gap_m) + 0.05  # the wall's near face past the table
    thickness, width = 0.1, 6.0
    centre = view * (dist + thickness / 2)
    centre[2] = floor_z + config.wall_height_m / 2
    yaw = np.arctan2(view[1], view[0])
    grey = rng.uniform(0.75, 0.95)
    return Slab(
        "wall",
        np.array([thickness, width, config.wall_height_m]),
        _yaw_transform(yaw, centre),
        (grey, grey, grey * 0.95),
    )


def surroundings_slabs(
    rng: np.random.Generator, table: Table, T_world_cam: np.ndarray, config: SurroundingsConfig = SurroundingsConfig()
) -> list[Slab]:
    """The boxes of the surroundings: the table top, its legs (in some scenes), the floor
    ``config.floor_drop_m`` below, and a wall behind the table (in some scenes)."""
    floor_z = -rng.uniform(*config.floor_drop_m)
    wood = rng.uniform([0.45, 0.3, 0.18], [0.75, 0.6, 0.45])
    slabs = [
        Slab(
            "table",
            table.size_m.copy(),
            _yaw_transform(table.yaw_rad, np.array([*table.centre_xy_m, -table.size_m[2] / 2])),
            tuple(wood),
        )
    ]
    if rng.random() < config.legs_probability:
        slabs += _legs(rng, table, floor_z, config)
    floor_grey = rng.uniform(0.35, 0.6)
    slabs.append(
        Slab(
            "floor",
            np.array([8.0, 8.0, 0.02]),
            make_transform(np.eye(3), np.array([table.centre_xy_m[0], table.centre_xy_m[1], floor_z - 0.01])),
            (floor_grey, floor_grey * 0.95, floor_grey * 0.9),
        )
    )
    if rng.random() < config.wall_probability:
        slabs.append(_wall(rng, table, T_world_cam, floor_z, config))
    return slabs


def perturb_extrinsics(
    rng: np.random.Generator, T_world_cam: np.ndarray, error: ExtrinsicsError = ExtrinsicsError()
) -> tuple[np.ndarray, dict]:
    """Imprecise extrinsics, as a calibration gives them: the world frame turned about its origin
    (the objects) by ``error.rotation_deg`` about a random axis and moved by ``error.translation_m``.

    Returns
    -------
    T_world_cam_given : (4, 4) float64
        The camera pose in the perturbed world frame: ``D @ T_world_cam`` where ``D`` maps true
        world coordinates to the perturbed ones.
    error : dict
        ``rotation_deg``, ``translation_mm`` of ``D``; ``table_tilt_deg`` (the angle between the
        true table normal and the perturbed frame's z) and ``table_offset_mm`` (the true table's
        height over the perturbed frame's z = 0 at the world origin).
    """
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = np.deg2rad(rng.uniform(*error.rotation_deg))
    R = quat_to_matrix(rotvec_to_quat(axis * angle))
    direction = rng.normal(size=3)
    t = direction / np.linalg.norm(direction) * rng.uniform(*error.translation_m)
    D = make_transform(R, t)
    normal = R[:, 2]  # the true table normal in the perturbed frame
    info = {
        "rotation_deg": float(np.rad2deg(angle)),
        "translation_mm": float(np.linalg.norm(t) * 1000),
        "table_tilt_deg": float(np.rad2deg(np.arccos(np.clip(normal[2], -1.0, 1.0)))),
        "table_offset_mm": float(t[2] * 1000),
    }
    return D @ np.asarray(T_world_cam, np.float64), info
