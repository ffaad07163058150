"""The realistic scene profile's pure parts, shared by the cuboid and the sequence generators.

What the ``realistic`` profile draws beside the objects (:class:`RealisticConfig`): the table,
floor, legs and wall (:mod:`~plausible.pipeline.synth.surroundings`), the camera 0.7-1.5 m away
at 35-70 deg and its imprecise extrinsics, unlisted distractors and listed cans
(:mod:`~plausible.pipeline.synth.distractors`), the room's light (:func:`room_light`) and the
sensor's artefacts (:mod:`~plausible.pipeline.synth.depth_noise`); the camera's intrinsics at
640x480 (:data:`K_DEFAULT`). Rendering and settling them are the generators'
(:mod:`plausible.jobs.generate.realistic_scene`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from plausible.pipeline.geometry.transforms import make_transform, quat_to_matrix, rotvec_to_quat
from plausible.pipeline.synth.depth_noise import SensorNoise
from plausible.pipeline.synth.distractors import DistractorConfig
from plausible.pipeline.synth.surroundings import CameraConfig, ExtrinsicsError, SurroundingsConfig

WIDTH, HEIGHT = 640, 480  # the images' size (px) that K_DEFAULT is for
K_DEFAULT = np.array([[572.4, 0.0, 319.5], [0.0, 573.6, 239.5], [0.0, 0.0, 1.0]])  # (3, 3) px


@dataclass(frozen=True)
class RealisticConfig:
    """The ``realistic`` profile's draws: surroundings, camera, extrinsics error, companions, sensor."""

    surroundings: SurroundingsConfig = field(default_factory=SurroundingsConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    extrinsics_error: ExtrinsicsError = field(default_factory=ExtrinsicsError)
    distractors: DistractorConfig = field(default_factory=DistractorConfig)
    sensor: SensorNoise = field(default_factory=SensorNoise)
    can_probability: float = 0.4  # touching, slant and clutter scenes get a listed can or tin
    can_categories: tuple = ("touching", "slant", "clutter")
    can_touching_probability: float = 0.6  # ... in contact with a box
    contact_m: float = 0.003  # a companion nearer than this to a listed object touches it
    border_margin_px: int = 4  # listed objects stay this far inside the image
    min_floor_fraction: float = 0.04  # camera draws showing less floor than this are retried (a few times)
    rgb_noise: float = 3.0  # sigma of the colour image's noise (of 255)


def room_light(rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """A room's light from above, tilted at random: ``(T_world_light (4, 4), intensity)`` (it
    shines down its -z)."""
    tilt = rng.normal(size=3) * np.array([0.35, 0.35, 0.0])
    T_light = make_transform(quat_to_matrix(rotvec_to_quat(tilt)), np.zeros(3))
    return T_light, float(rng.uniform(1.0, 1.8))
