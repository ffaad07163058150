"""pybullet itself: imported once without its banner, C output silenced, quaternions converted.

Nothing here holds a client: :class:`plausible.workers.physics.world.PhysicsWorld` owns the one
client of a worker and passes its id to every call.
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib
import os
import sys

import numpy as np


@contextlib.contextmanager
def quiet(fds: tuple[int, ...] = (2,)):
    """Send what C code writes to these file descriptors to /dev/null meanwhile (pybullet's
    banner, V-HACD's progress); nothing is hidden with PLAUSIBLE_VERBOSE=1 (``--verbose``)."""
    if os.environ.get("PLAUSIBLE_VERBOSE") == "1":
        yield
        return
    sys.stdout.flush()
    sys.stderr.flush()
    saved, devnull = [os.dup(fd) for fd in fds], os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in fds:
            os.dup2(devnull, fd)
        yield
        ctypes.CDLL(None).fflush(None)  # what C buffered goes to /dev/null, not after the restore
    finally:
        for fd, s in zip(fds, saved):
            os.dup2(s, fd)
            os.close(s)
        os.close(devnull)


def _import_pybullet():
    """pybullet, imported without the build banner it prints on standard error."""
    with quiet():
        return importlib.import_module("pybullet")


pb = _import_pybullet()


def to_xyzw(q_wxyz: np.ndarray) -> list:
    """pybullet's quaternion (x, y, z, w) of the project's (4,) (w, x, y, z)."""
    return [float(q_wxyz[1]), float(q_wxyz[2]), float(q_wxyz[3]), float(q_wxyz[0])]


def to_wxyz(q_xyzw) -> np.ndarray:
    """(4,) the project's quaternion (w, x, y, z) of pybullet's (x, y, z, w)."""
    return np.array([q_xyzw[3], q_xyzw[0], q_xyzw[1], q_xyzw[2]], dtype=np.float64)
