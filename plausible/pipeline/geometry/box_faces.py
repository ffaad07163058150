"""A box's six faces and the rotations that rest it on each of them.

A face is named by its outward normal in the model frame: ``"+x"``, ``"-x"``, ``"+y"``, ``"-y"``,
``"+z"``, ``"-z"`` (:data:`FACES`). :func:`face_down` is the rotation ``R_world_obj`` that puts a
face down on a horizontal plane (world z up), the smallest turn that does it; its entries are
exactly 0 and +-1 (:data:`FACE_DOWN_RP` gives it as roll and pitch angles, for a generator that
composes it with a yaw as it always has). Every face-down rotation of a box is one of these six
followed by a turn about the vertical. Callers that draw a face at random keep their own order of the six, by name.
:func:`axis_rotations` are the 24 rotations that map a box's axes onto its axes (any face down,
its sides along the same lines).
"""

from __future__ import annotations

import itertools

import numpy as np

from plausible.pipeline.geometry.transforms import rpy_to_matrix

FACES = ("+x", "-x", "+y", "-y", "+z", "-z")  # the faces by their outward normals (model frame)
UPRIGHT = ("-z", "+z")  # the faces a box stands on upright (model z vertical, either way up)
# (roll, pitch) rad of the model frame (rpy_to_matrix's, before any yaw) that put each face down
FACE_DOWN_RP = {
    "+x": (0.0, np.pi / 2),
    "-x": (0.0, -np.pi / 2),
    "+y": (-np.pi / 2, 0.0),
    "-y": (np.pi / 2, 0.0),
    "+z": (np.pi, 0.0),
    "-z": (0.0, 0.0),
}


def face_normal(face: str) -> np.ndarray:
    """(3,) the outward unit normal of ``face`` (one of :data:`FACES`) in the model frame."""
    if face not in FACES:
        raise ValueError(f"a box's face is one of {FACES}, not {face!r}")
    n = np.zeros(3)
    n["xyz".index(face[1])] = 1.0 if face[0] == "+" else -1.0
    return n


def face_down(face: str) -> np.ndarray:
    """(3, 3) ``R_world_obj``: the smallest rotation that puts ``face`` down (its normal to world -z),
    exactly (entries 0 and +-1: :data:`FACE_DOWN_RP`'s rotation with its rounding removed)."""
    face_normal(face)  # a known face
    roll, pitch = FACE_DOWN_RP[face]
    return np.round(rpy_to_matrix(np.array([roll, pitch, 0.0]))) + 0.0  # + 0.0: no negative zeros


def face_down_rotations(faces: tuple = FACES) -> np.ndarray:
    """(len(faces), 3, 3) :func:`face_down` of each of ``faces``, in their order."""
    return np.array([face_down(f) for f in faces])


def axis_rotations() -> np.ndarray:
    """(24, 3, 3) the proper rotations that map a box's axes onto its axes (signed permutations,
    exact), in a fixed order: by permutation, then by signs."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            P = np.zeros((3, 3))
            P[list(perm), range(3)] = signs
            if np.linalg.det(P) > 0:
                out.append(P)
    return np.array(out)
