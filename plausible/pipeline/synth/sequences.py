"""Manipulation sequences of boxes on a table: what a robot does between two frames, where it
puts a box, how the camera moves, and the events that two frames' poses show.

Pure sampling and geometry in the world frame of FORMATS.md (z up, the table top is the plane
z = 0, metres); every box is a :class:`~plausible.pipeline.synth.distractors.Shape` posed by a
``T_world_obj`` (4, 4). The generator (:mod:`plausible.jobs.generate.sequences`) settles each
proposal with pybullet, renders it and keeps it when it passes :func:`result_ok`.

Between two frames nothing changes (:attr:`SequenceConfig.still_probability`) or one box is
acted on (:func:`choose_action`):

- ``pick``: the box leaves the scene (absent from the following frames until placed back);
- ``place``: the box (picked before, or present: picked and put down in one go) is put down at
  a free spot of the table, upright or on its side (:func:`free_spot`);
- ``push``: a box on the table slides 3-15 cm and/or turns 15-60 deg about the vertical
  (:func:`push_pose`), or, with :attr:`SequenceConfig.contact_push_probability`, slides until it
  touches another box on the table (:func:`contact_push_pose`);
- ``stack``: the box is put onto another one (:func:`stack_pose`).

:func:`frame_events` derives the ``moved``/``added``/``removed`` events from two frames (the
vocabulary and the ``moved`` rule of :mod:`plausible.pipeline.events`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from plausible.pipeline.events import MovedRule, is_moved
from plausible.pipeline.geometry import box_faces
from plausible.pipeline.geometry.camera import Intrinsics
from plausible.pipeline.geometry.transforms import geodesic_angle, invert_transform, make_transform, rpy_to_matrix
from plausible.pipeline.synth import surroundings
from plausible.pipeline.synth.distractors import Shape, min_distance, support, surface_points, symmetries
from plausible.pipeline.synth.surroundings import CameraConfig, Table
from plausible.pipeline.synth.views import look_at

ACTIONS = ("pick", "place", "push", "stack")
UP = np.array([0.0, 0.0, 1.0])
# A box's faces down, the order of the draws: the first two upright (the model's z vertical), the
# other four on a side (its y or its x vertical); as (roll, pitch), composed with the yaw as drawn.
FACES_DOWN_RP = tuple(box_faces.FACE_DOWN_RP[f] for f in box_faces.UPRIGHT + ("-y", "+y", "+x", "-x"))


@dataclass(frozen=True)
class SequenceConfig:
    """Odds and ranges of a sequence's frames and actions (probabilities, m, deg)."""

    frames: tuple = (10, 30)  # inclusive range of frames per scene
    still_probability: float = 0.3  # nothing changes between two frames
    action_odds: tuple = (0.2, 0.3, 0.3, 0.2)  # pick, place, push, stack (among the feasible ones)
    return_probability: float = 0.7  # a place or stack takes a picked box back rather than a present one
    max_absent: int = 2  # boxes picked and not yet placed back, at most
    min_present: int = 1  # a pick leaves at least this many boxes
    side_probability: float = 0.3  # a placed box lies on a side rather than upright
    stack_side_probability: float = 0.1  # ... a stacked one
    push_distance_m: tuple = (0.03, 0.15)
    push_turn_deg: tuple = (15.0, 60.0)
    push_mode_odds: tuple = (0.5, 0.2, 0.3)  # slide, turn, both
    push_clearance_m: float = 0.002  # the pushed box's path keeps this far from the others
    contact_push_probability: float = 0.3  # a push slides the box until it touches another one
    contact_gap_m: tuple = (0.0005, 0.003)  # ... ending this far from it (drawn per try)
    clearance_m: tuple = (0.005, 0.04)  # a placed box's least distance to the others, drawn per try
    start_radius_m: float = 0.14  # the first frame's boxes have their centres in this disc (x area_scale)
    start_stack_probability: float = 0.3  # a first-frame box is put onto an earlier one
    workspace_radius_m: float = 0.22  # later places keep a box's centre this near the first frame's (x area_scale)
    table_margin_m: float = 0.03  # ... and its footprint this far inside the table's edges
    stack_offset_m: float = 0.02  # a stacked box's centre within this of its support's (horizontally)
    on_table_m: float = 0.003  # a box whose lowest point is below this rests on the table
    moved: MovedRule = field(default_factory=MovedRule)  # a present box acted on moves past this (``moved``)
    rest_tol_m: float = 0.002  # a box not acted on moves at most this while the scene settles ...
    rest_tol_deg: float = 1.0  # ... and turns at most this
    tries: int = 40  # draws of a pose before a proposal gives up


@dataclass(frozen=True)
class OrbitConfig:
    """A moving camera's motion per frame (deg, m)."""

    azimuth_step_deg: tuple = (1.0, 3.0)  # the orbit's step about the vertical through the look-at point
    max_azimuth_deg: float = 60.0  # the whole orbit at most (a wall behind the table stays behind it)
    distance_step_m: float = 0.01  # std of the random walk of the distance to the look-at point
    elevation_step_deg: float = 0.5  # std of the random walk of the elevation


@dataclass(frozen=True)
class Action:
    """One box acted on: ``kind`` (one of :data:`ACTIONS`), the box's ``index`` in the scene and,
    for a ``stack``, the ``target`` box's index."""

    kind: str
    index: int
    target: int | None = None


@dataclass(frozen=True)
class Workspace:
    """Where a box may be put: its centre within ``radius_m`` of ``centre_xy_m`` (2,), its footprint
    ``table_margin_m`` inside ``table`` (when given), and it in view of every camera of
    ``cameras`` (c, 4, 4) ``T_world_cam`` with ``intr``, ``margin_px`` inside the image (when given)."""

    centre_xy_m: np.ndarray
    radius_m: float
    table: Table | None = None
    table_margin_m: float = 0.03
    cameras: np.ndarray | None = None
    intr: Intrinsics | None = None
    margin_px: float = 4.0

    def holds(self, shape: Shape, T_world_obj: np.ndarray) -> bool:
        """Whether ``shape`` at ``T_world_obj`` (4, 4) is in the workspace."""
        if np.linalg.norm(T_world_obj[:2, 3] - self.centre_xy_m) > self.radius_m:
            return False
        pts = surface_points(shape, T_world_obj, 0.02)
        if self.table is not None and not self.table.contains(pts[:, :2], self.table_margin_m).all():
            return False
        cams = () if self.cameras is None else self.cameras
        return all(surroundings.points_in_view(T, self.intr, pts, self.margin_px) for T in cams)

    def seen_by(self, cameras: np.ndarray) -> Workspace:
        """The same workspace, for boxes that ``cameras`` (c, 4, 4) must see."""
        return replace(self, cameras=np.asarray(cameras, np.float64))


# --------------------------------------------------------------------------- geometry
def area_scale(n_boxes: int) -> float:
    """How the start disc and the workspace grow with a scene's boxes: ``sqrt(n / 4)``, at least 1."""
    return float(np.sqrt(max(n_boxes, 4) / 4))


def yaw_matrix(yaw_rad: float) -> np.ndarray:
    """(3, 3) rotation about world z."""
    return rpy_to_matrix(np.array([0.0, 0.0, yaw_rad]))


def lowest_z(shape: Shape, T_world_obj: np.ndarray) -> float:
    """Height (m) of the lowest point of ``shape`` at ``T_world_obj`` (4, 4)."""
    return float(T_world_obj[2, 3] - support(shape, T_world_obj[:3, :3], -UP))


def top_z(shape: Shape, T_world_obj: np.ndarray) -> float:
    """Height (m) of the highest point of ``shape`` at ``T_world_obj`` (4, 4)."""
    return float(T_world_obj[2, 3] + support(shape, T_world_obj[:3, :3], UP))


def on_table(shapes: list[Shape], T_world_obj: np.ndarray, tol_m: float = 0.003) -> np.ndarray:
    """(k,) bool: each shape's lowest point (at ``T_world_obj`` (k, 4, 4)) is within ``tol_m`` of the table."""
    return np.array([lowest_z(s, T) < tol_m for s, T in zip(shapes, T_world_obj)], bool)


def box_rotation(rng: np.random.Generator, side_probability: float) -> np.ndarray:
    """``R_world_obj`` (3, 3) of a box put down upright (model z vertical, either way up) or, with
    ``side_probability``, on a side (its x or y vertical), at a uniform yaw."""
    faces = FACES_DOWN_RP[2:] if rng.random() < side_probability else FACES_DOWN_RP[:2]
    roll, pitch = faces[int(rng.integers(len(faces)))]
    return yaw_matrix(rng.uniform(0.0, 2 * np.pi)) @ rpy_to_matrix(np.array([roll, pitch, 0.0]))


def standing_pose(shape: Shape, R_world_obj: np.ndarray, xy_m: np.ndarray, floor_z_m: float = 0.0) -> np.ndarray:
    """``T_world_obj`` (4, 4) of ``shape`` turned by ``R_world_obj`` (3, 3), its centre over ``xy_m``
    (2,) and its lowest point 1 mm above the height ``floor_z_m`` (the table, a box's top)."""
    z = floor_z_m + support(shape, R_world_obj, -UP) + 0.001
    return make_transform(R_world_obj, np.array([xy_m[0], xy_m[1], z]))


def pose_change(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """(translation m, rotation deg) between two poses (4, 4) of one object."""
    return float(np.linalg.norm(T_b[:3, 3] - T_a[:3, 3])), float(np.degrees(geodesic_angle(T_a[:3, :3], T_b[:3, :3])))


def _disc_point(rng: np.random.Generator, centre_xy: np.ndarray, radius_m: float) -> np.ndarray:
    r, a = radius_m * np.sqrt(rng.random()), rng.uniform(0.0, 2 * np.pi)
    return np.asarray(centre_xy, np.float64) + r * np.array([np.cos(a), np.sin(a)])


# --------------------------------------------------------------------------- proposals
def free_spot(
    rng: np.random.Generator,
    shape: Shape,
    others: list[tuple[Shape, np.ndarray]],
    ws: Workspace,
    cfg: SequenceConfig = SequenceConfig(),
) -> np.ndarray | None:
    """``T_world_obj`` (4, 4) of ``shape`` put down on the table (1 mm above it, :func:`box_rotation`)
    at a spot of ``ws`` at least a drawn :attr:`~SequenceConfig.clearance_m` from every one of
    ``others`` ((shape, T_world_obj) pairs); None when no try of ``cfg.tries`` fits."""
    for _ in range(cfg.tries):
        T = standing_pose(shape, box_rotation(rng, cfg.side_probability), _disc_point(rng, ws.centre_xy_m, ws.radius_m))
        gap = rng.uniform(*cfg.clearance_m)
        if ws.holds(shape, T) and min_distance(shape, T, others) >= gap:
            return T
    return None


def _pushed(rng: np.random.Generator, cfg: SequenceConfig) -> tuple[np.ndarray, float]:
    """A push's horizontal displacement (3,) m and turn (rad) about the vertical."""
    mode = int(rng.choice(3, p=np.asarray(cfg.push_mode_odds) / np.sum(cfg.push_mode_odds)))
    a = rng.uniform(0.0, 2 * np.pi)
    d = rng.uniform(*cfg.push_distance_m) * np.array([np.cos(a), np.sin(a), 0.0]) if mode != 1 else np.zeros(3)
    turn = np.deg2rad(rng.uniform(*cfg.push_turn_deg)) * rng.choice([-1.0, 1.0]) if mode != 0 else 0.0
    return d, float(turn)


def _push_step(T: np.ndarray, d: np.ndarray, turn: float, s: float) -> np.ndarray:
    """The pose (4, 4) a fraction ``s`` along a push of ``d`` (3,) and ``turn`` (rad) from ``T``."""
    return make_transform(yaw_matrix(turn * s) @ T[:3, :3], T[:3, 3] + d * s)


def push_pose(
    rng: np.random.Generator,
    shape: Shape,
    T_world_obj: np.ndarray,
    others: list[tuple[Shape, np.ndarray]],
    ws: Workspace,
    cfg: SequenceConfig = SequenceConfig(),
) -> np.ndarray | None:
    """``T_world_obj`` (4, 4) of ``shape`` (on the table at ``T_world_obj``) slid along the table
    and/or turned about the vertical through its centre (:attr:`~SequenceConfig.push_mode_odds`),
    its path (five poses along it) ``push_clearance_m`` clear of ``others``, its end in ``ws``;
    None when no try fits."""
    for _ in range(cfg.tries):
        d, turn = _pushed(rng, cfg)
        T_end = _push_step(T_world_obj, d, turn, 1.0)
        if not ws.holds(shape, T_end):
            continue
        if _path_clear(shape, T_world_obj, d, turn, others, cfg.push_clearance_m):
            return T_end
    return None


def _path_clear(shape: Shape, T: np.ndarray, d: np.ndarray, turn: float, others: list, clearance_m: float) -> bool:
    """Whether ``shape`` pushed from ``T`` by ``d`` and ``turn`` keeps ``clearance_m`` from ``others`` at
    four poses along the push (its end included)."""
    path = [_push_step(T, d, turn, s) for s in (0.25, 0.5, 0.75, 1.0)]
    return all(min_distance(shape, P, others) > clearance_m for P in path)


def contact_push_pose(
    rng: np.random.Generator,
    shape: Shape,
    T_world_obj: np.ndarray,
    others: list[tuple[Shape, np.ndarray]],
    ws: Workspace,
    cfg: SequenceConfig = SequenceConfig(),
) -> np.ndarray | None:
    """``T_world_obj`` (4, 4) of ``shape`` (on the table at ``T_world_obj``) slid along the table towards
    one of ``others`` that stands on the table (drawn, its centre's direction turned by up to 20 deg) until
    it is a drawn :attr:`~SequenceConfig.contact_gap_m` from it: pushed into contact. The slide is at least the
    smallest :attr:`~SequenceConfig.push_distance_m`, its path clear of the rest and its end in ``ws``;
    None when no try fits (no other box, all too near)."""
    on_table = [k for k, (s, T) in enumerate(others) if lowest_z(s, T) < cfg.on_table_m]
    if not on_table:
        return None
    for _ in range(cfg.tries):
        k = on_table[int(rng.integers(len(on_table)))]
        target, rest = [others[k]], others[:k] + others[k + 1 :]
        rel = target[0][1][:2, 3] - T_world_obj[:2, 3]
        a = np.arctan2(rel[1], rel[0]) + np.deg2rad(rng.uniform(-20.0, 20.0))
        d = np.array([np.cos(a), np.sin(a), 0.0])
        gap = rng.uniform(*cfg.contact_gap_m)
        reach = float(np.linalg.norm(rel)) + 0.05
        if min_distance(shape, _push_step(T_world_obj, d * reach, 0.0, 1.0), target) > gap:
            continue  # the slide passes beside the target
        lo, hi = 0.0, reach  # bisection: ``lo`` clear of the target by more than ``gap``, ``hi`` not
        for _ in range(16):
            mid = (lo + hi) / 2
            clear = min_distance(shape, _push_step(T_world_obj, d * mid, 0.0, 1.0), target) > gap
            lo, hi = (mid, hi) if clear else (lo, mid)
        if lo < cfg.push_distance_m[0]:
            continue
        T_end = _push_step(T_world_obj, d * lo, 0.0, 1.0)
        if ws.holds(shape, T_end) and _path_clear(shape, T_world_obj, d * lo, 0.0, rest, cfg.push_clearance_m):
            return T_end
    return None


def stack_pose(
    rng: np.random.Generator,
    shape: Shape,
    target: tuple[Shape, np.ndarray],
    others: list[tuple[Shape, np.ndarray]],
    ws: Workspace,
    cfg: SequenceConfig = SequenceConfig(),
) -> np.ndarray | None:
    """``T_world_obj`` (4, 4) of ``shape`` put onto ``target`` ((shape, T_world_obj)): 1 mm above its
    top, the centre within :attr:`~SequenceConfig.stack_offset_m` of the target's, mostly upright;
    clear of ``others`` (the target not among them) and in ``ws``; None when no try fits (something
    already on the target, say)."""
    target_shape, T_target = target
    top = top_z(target_shape, T_target)
    for _ in range(cfg.tries):
        R = box_rotation(rng, cfg.stack_side_probability)
        T = standing_pose(shape, R, _disc_point(rng, T_target[:2, 3], cfg.stack_offset_m), top)
        if not ws.holds(shape, T) or min_distance(shape, T, [target]) < 0.0005:
            continue
        if min_distance(shape, T, others) >= cfg.clearance_m[0]:
            return T
    return None


def initial_layout(
    rng: np.random.Generator, shapes: list[Shape], cfg: SequenceConfig = SequenceConfig()
) -> np.ndarray | None:
    """The first frame's poses (k, 4, 4) before settling: each box put down in turn at a free spot
    of a disc of :attr:`~SequenceConfig.start_radius_m` (times :func:`area_scale`) about the
    origin (:func:`free_spot`) or, with :attr:`~SequenceConfig.start_stack_probability`, onto an
    earlier box; None when a box finds no room."""
    ws = Workspace(np.zeros(2), cfg.start_radius_m * area_scale(len(shapes)))
    placed: list[tuple[Shape, np.ndarray]] = []
    for shape in shapes:
        T = None
        if placed and rng.random() < cfg.start_stack_probability:
            k = int(rng.integers(len(placed)))
            T = stack_pose(rng, shape, placed[k], placed[:k] + placed[k + 1 :], ws, cfg)
        if T is None:
            T = free_spot(rng, shape, placed, ws, cfg)
        if T is None:
            return None
        placed.append((shape, T))
    return np.stack([T for _, T in placed])


# --------------------------------------------------------------------------- actions
def _box_to_move(rng: np.random.Generator, present_idx: np.ndarray, absent_idx: np.ndarray, cfg) -> int:
    """A box for a place or stack: a picked one (``absent_idx``) with ``return_probability``, else a present one."""
    if len(absent_idx) and (not len(present_idx) or rng.random() < cfg.return_probability):
        return int(rng.choice(absent_idx))
    return int(rng.choice(present_idx))


def feasible_actions(present: np.ndarray, resting: np.ndarray, cfg: SequenceConfig = SequenceConfig()) -> np.ndarray:
    """(4,) bool: which of :data:`ACTIONS` can act on boxes ``present`` (k,) bool, of which
    ``resting`` (k,) bool are on the table."""
    n_present, n_absent = int(present.sum()), int((~present).sum())
    return np.array(
        [
            n_present > cfg.min_present and n_absent < cfg.max_absent,  # pick
            len(present) > 0,  # place
            bool(np.any(present & resting)),  # push
            n_present >= 2 or (n_present >= 1 and n_absent >= 1),  # stack
        ]
    )


def choose_action(
    rng: np.random.Generator, present: np.ndarray, resting: np.ndarray, cfg: SequenceConfig = SequenceConfig()
) -> Action | None:
    """The next action on boxes ``present`` (k,) bool, of which ``resting`` (k,) bool stand on the
    table: a kind drawn by :attr:`~SequenceConfig.action_odds` among the feasible ones
    (:func:`feasible_actions`), then its box (and a stack's target); None when nothing is feasible."""
    present, resting = np.asarray(present, bool), np.asarray(resting, bool)
    odds = np.asarray(cfg.action_odds, np.float64) * feasible_actions(present, resting, cfg)
    if odds.sum() <= 0:
        return None
    kind = ACTIONS[int(rng.choice(len(ACTIONS), p=odds / odds.sum()))]
    p_idx, a_idx = np.flatnonzero(present), np.flatnonzero(~present)
    if kind == "pick":
        return Action(kind, int(rng.choice(p_idx)))
    if kind == "push":
        return Action(kind, int(rng.choice(np.flatnonzero(present & resting))))
    if kind == "place":
        return Action(kind, _box_to_move(rng, p_idx, a_idx, cfg))
    i = _box_to_move(rng, p_idx if len(p_idx) >= 2 else p_idx[:0], a_idx, cfg)
    return Action(kind, i, int(rng.choice(p_idx[p_idx != i])))


def propose(
    rng: np.random.Generator,
    action: Action,
    shapes: list[Shape],
    present: np.ndarray,
    T_world_obj: np.ndarray,
    ws: Workspace,
    cfg: SequenceConfig = SequenceConfig(),
) -> np.ndarray | None:
    """The acted box's new pose (4, 4) before settling (:func:`free_spot`, :func:`push_pose`,
    :func:`stack_pose`); for a ``pick`` its pose as it was. ``shapes`` and ``T_world_obj`` (k, 4, 4)
    cover every object of the scene (distractors too, never acted on), ``present`` (k,) bool which
    are in it. None when the action finds no pose."""
    i = action.index
    if action.kind == "pick":
        return T_world_obj[i]
    others = [(shapes[j], T_world_obj[j]) for j in np.flatnonzero(present) if j not in (i, action.target)]
    if action.kind == "place":
        return free_spot(rng, shapes[i], others, ws, cfg)
    if action.kind == "push":
        if rng.random() < cfg.contact_push_probability:
            T = contact_push_pose(rng, shapes[i], T_world_obj[i], others, ws, cfg)
            if T is not None:
                return T
        return push_pose(rng, shapes[i], T_world_obj[i], others, ws, cfg)
    target = (shapes[action.target], T_world_obj[action.target])
    return stack_pose(rng, shapes[i], target, others, ws, cfg)


def result_ok(
    action: Action,
    shapes: list[Shape],
    was_present: bool,
    T_before: np.ndarray,
    T_after: np.ndarray,
    ws: Workspace,
    cfg: SequenceConfig = SequenceConfig(),
) -> bool:
    """Whether the acted box ended where its action meant it to, once settled: in ``ws``, on the
    table (place, push) or on its target (stack), and, when it was present before
    (``was_present``), moved or turned past the ``moved`` thresholds. ``T_before``/``T_after``
    (k, 4, 4) are every object's poses before the action and after settling."""
    if action.kind == "pick":
        return True
    i, shape = action.index, shapes[action.index]
    low = lowest_z(shape, T_after[i])
    if low < -0.002 or not ws.holds(shape, T_after[i]):
        return False
    if action.kind == "stack":
        top = top_z(shapes[action.target], T_after[action.target])
        if low < cfg.on_table_m + 0.002 or abs(low - top) > 0.005:
            return False
    elif low > cfg.on_table_m:
        return False
    return not was_present or is_moved(T_before[i], T_after[i], symmetries(shape), cfg.moved)


def untouched_still(
    T_before: np.ndarray, T_after: np.ndarray, untouched: np.ndarray, cfg: SequenceConfig = SequenceConfig()
) -> bool:
    """Whether the objects ``untouched`` (k,) bool stayed within :attr:`~SequenceConfig.rest_tol_m`
    and :attr:`~SequenceConfig.rest_tol_deg` of ``T_before`` at ``T_after`` (k, 4, 4)."""
    for i in np.flatnonzero(untouched):
        d, a = pose_change(T_before[i], T_after[i])
        if d > cfg.rest_tol_m or a > cfg.rest_tol_deg:
            return False
    return True


def frame_events(
    obj_ids: list[int],
    shapes: list[Shape],
    present_before: np.ndarray,
    T_before: np.ndarray,
    present_after: np.ndarray,
    T_after: np.ndarray,
    action: str | None,
    cfg: SequenceConfig = SequenceConfig(),
) -> list[dict]:
    """The events between two frames: ``removed`` (present before, not after), ``added`` (the
    reverse), ``moved`` (present in both, :func:`plausible.pipeline.events.is_moved` up to the
    shape's symmetries), each
    ``{"obj_id", "event", "action"}`` with the frame's ``action`` kind; ``[]`` when nothing changed.

    Parameters
    ----------
    obj_ids : list of k int
    shapes : list of k Shape
    present_before, present_after : (k,) bool
    T_before, T_after : (k, 4, 4) float64
        World poses (m); an absent object's row is ignored.
    action : str or None
        The kind of the action between the frames (None: none).
    """
    out = []
    for i, obj_id in enumerate(obj_ids):
        if present_before[i] and not present_after[i]:
            event = "removed"
        elif present_after[i] and not present_before[i]:
            event = "added"
        elif present_after[i] and is_moved(T_before[i], T_after[i], symmetries(shapes[i]), cfg.moved):
            event = "moved"
        else:
            continue
        out.append({"obj_id": int(obj_id), "event": event, "action": action})
    return out


# --------------------------------------------------------------------------- camera
def _spherical(eye: np.ndarray, target: np.ndarray) -> tuple[float, float, float]:
    """(azimuth rad, elevation rad, distance m) of ``eye`` seen from ``target``."""
    rel = eye - target
    dist = float(np.linalg.norm(rel))
    return float(np.arctan2(rel[1], rel[0])), float(np.arcsin(rel[2] / dist)), dist


def _eye(target: np.ndarray, az: float, el: float, dist: float) -> np.ndarray:
    return target + dist * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


def orbit(
    rng: np.random.Generator,
    T_world_cam0: np.ndarray,
    centre_m: np.ndarray,
    n_frames: int,
    cfg: OrbitConfig = OrbitConfig(),
    camera: CameraConfig = CameraConfig(),
) -> np.ndarray:
    """(n, 4, 4) ``T_world_cam`` of a camera orbiting slowly from ``T_world_cam0`` (frame 0, kept as
    is): each frame a step of :attr:`~OrbitConfig.azimuth_step_deg` one way about the vertical
    through its look-at point (the point of its optical axis nearest ``centre_m`` (3,)), the
    distance and elevation a random walk kept in ``camera``'s ranges, the roll unchanged."""
    eye0 = T_world_cam0[:3, 3]
    axis = T_world_cam0[:3, 2]
    target = eye0 + axis * float((np.asarray(centre_m) - eye0) @ axis)
    R_roll = look_at(eye0, target)[:3, :3].T @ T_world_cam0[:3, :3]  # about the optical axis
    az, el, dist = _spherical(eye0, target)
    step = np.deg2rad(min(rng.uniform(*cfg.azimuth_step_deg), cfg.max_azimuth_deg / max(n_frames - 1, 1)))
    step *= rng.choice([-1.0, 1.0])
    el_lo, el_hi = np.deg2rad(camera.elevation_deg)
    out = [np.array(T_world_cam0, np.float64)]
    for _ in range(1, n_frames):
        az += step
        el = float(np.clip(el + np.deg2rad(rng.normal(0.0, cfg.elevation_step_deg)), el_lo, el_hi))
        dist = float(np.clip(dist + rng.normal(0.0, cfg.distance_step_m), *camera.distance_m))
        T = look_at(_eye(target, az, el, dist), target)
        T[:3, :3] = T[:3, :3] @ R_roll
        out.append(T)
    return np.stack(out)


def cameras_in_view(cameras: np.ndarray, intr: Intrinsics, points_world: np.ndarray, margin_px: float) -> bool:
    """Whether every camera of ``cameras`` (n, 4, 4) sees all ``points_world`` (k, 3) inside its image."""
    return all(surroundings.points_in_view(T, intr, points_world, margin_px) for T in cameras)


def written_cameras(cameras: np.ndarray, T_world_cam0_written: np.ndarray) -> np.ndarray:
    """(n, 4, 4) the extrinsics to write for each frame of ``cameras`` (n, 4, 4): the one world-frame
    error ``D`` that frame 0's written pose ``T_world_cam0_written`` has (``D @ cameras[0]``,
    :func:`~plausible.pipeline.synth.surroundings.perturb_extrinsics`) applied to every frame, as a
    calibration done once would."""
    D = np.asarray(T_world_cam0_written, np.float64) @ invert_transform(cameras[0])
    return np.einsum("ij,njk->nik", D, cameras)
