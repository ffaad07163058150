"""Shape checks where arrays enter the core: a wrong shape raises a clear ``ValueError`` instead of
being reshaped silently.

Each check returns its input as a float64 array (no copy when it already is one) of the shape it
names, or raises ``ValueError("points_world: expected (n, 3) points, got shape (5, 2)")``. An empty
sequence (``[]``, shape ``(0,)``) is taken as none of them (``(0, 3)`` points, ``(0, 4, 4)``
poses), so callers may pass the empty list they collected into.
"""

from __future__ import annotations

import numpy as np


def array(name: str, a, shape: tuple, what: str = "array") -> np.ndarray:
    """``a`` as a float64 array of ``shape``.

    Parameters
    ----------
    name : str
        What the array is, for the message (an argument's name).
    a : array_like
    shape : tuple of int or None
        The expected shape; ``None`` is any size along that axis.
    what : str
        What the array holds, for the message ("points", "pose", ...).

    Returns
    -------
    numpy.ndarray of float64

    Raises
    ------
    ValueError
        When the shape differs (or ``a`` is no numeric array).
    """
    arr = np.asarray(a, dtype=np.float64)
    if arr.shape == (0,) and len(shape) > 1 and shape[0] is None and None not in shape[1:]:
        return arr.reshape((0, *shape[1:]))
    if arr.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, arr.shape)):
        spec = ", ".join("n" if s is None else str(s) for s in shape)
        raise ValueError(f"{name}: expected ({spec}) {what}, got shape {arr.shape}")
    return arr


def points(name: str, a) -> np.ndarray:
    """(n, 3) float64 points (m), or ValueError naming ``name``."""
    return array(name, a, (None, 3), "points")


def pixels(name: str, a) -> np.ndarray:
    """(n, 2) float64 pixel coordinates (u, v), or ValueError naming ``name``."""
    return array(name, a, (None, 2), "pixel coordinates")


def vector(name: str, a, size: int = 3) -> np.ndarray:
    """(size,) float64 vector (a normal, a translation, a camera centre), or ValueError."""
    return array(name, a, (size,), "vector")


def pose(name: str, T) -> np.ndarray:
    """(4, 4) float64 homogeneous transform, or ValueError naming ``name``."""
    return array(name, T, (4, 4), "pose")


def poses(name: str, T) -> np.ndarray:
    """(m, 4, 4) float64 homogeneous transforms, or ValueError naming ``name``."""
    return array(name, T, (None, 4, 4), "poses")


def organized_cloud(name: str, a) -> np.ndarray:
    """(h, w, 3) float64 organised cloud (NaN = no reading), or ValueError naming ``name``."""
    return array(name, a, (None, None, 3), "organised cloud")


def camera_matrix(name: str, K) -> np.ndarray:
    """(3, 3) float64 intrinsics matrix K, or ValueError naming ``name``."""
    return array(name, K, (3, 3), "camera matrix")
