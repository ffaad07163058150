"""Camera placement for generated views."""

from __future__ import annotations

import numpy as np

from plausible.pipeline.geometry.transforms import make_transform


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``T_world_cam`` (4, 4) of an OpenCV camera at ``eye`` looking at ``target``, world z up."""
    f = target - eye
    f /= np.linalg.norm(f)
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    d = np.cross(f, r)
    return make_transform(np.stack([r, d, f], axis=1), eye)


def touches_border(mask: np.ndarray, margin: int = 3) -> bool:
    """Whether a (h, w) bool mask reaches within ``margin`` pixels of the image border."""
    return bool(mask[:margin].any() or mask[-margin:].any() or mask[:, :margin].any() or mask[:, -margin:].any())
