"""Contacts of bodies posed in a pybullet client: penetrations, near pairs, support gaps, supports.

Every function reads the contacts or closest points of the bodies where they are now (after a
collision pass or a simulation step) in the client ``client`` it is given; posing the bodies is
the world's (:class:`plausible.workers.physics.world.PhysicsWorld`). Distances in metres; a
contact normal ``contactNormalOnB`` points from the second body to the first.
"""

from __future__ import annotations

import numpy as np

from plausible.workers.physics.bullet import pb


def contact_depths(client: int, bodies: list[int]) -> np.ndarray:
    """(m,) the deepest penetration (m, >= 0) of each of ``bodies`` among the contacts ``client``
    holds now."""
    depth = np.zeros(len(bodies))
    index = {b: i for i, b in enumerate(bodies)}
    for cp in pb.getContactPoints(physicsClientId=client):
        d = -cp[8]  # contactDistance, negative when penetrating
        for b in (cp[1], cp[2]):
            if b in index:
                depth[index[b]] = max(depth[index[b]], d)
    return depth


def near_pairs(client: int, bodies: list[int], within_m: float) -> np.ndarray:
    """(m, m) bool, symmetric: which of ``bodies`` come within ``within_m`` of each other."""
    m = len(bodies)
    near = np.zeros((m, m), bool)
    for i in range(m):
        for j in range(i + 1, m):
            near[i, j] = near[j, i] = bool(pb.getClosestPoints(bodies[i], bodies[j], within_m, physicsClientId=client))
    return near


def support_gaps(client: int, bodies: list[int], search_m: float) -> np.ndarray:
    """(m,) distance (m) from each of ``bodies`` down to whatever could hold it up: any body of the
    client beneath it (the table too; a closest-point pair whose normal is mostly vertical);
    ``search_m`` when nothing is that close."""
    gaps = np.full(len(bodies), search_m)
    for i, body in enumerate(bodies):
        for other in range(pb.getNumBodies(physicsClientId=client)):
            if other == body:
                continue
            for cp in pb.getClosestPoints(body, other, search_m, physicsClientId=client):
                if cp[7][2] > 0.5:  # contactNormalOnB points from the other body up to this one
                    gaps[i] = min(gaps[i], max(cp[8], 0.0))
    return gaps


def resting_contacts(
    client: int, bodies: list[int], table: int, within_m: float, min_normal_z: float
) -> tuple[list[set], list[tuple[int, int]]]:
    """What pushes each of ``bodies`` up, and which touch side-on.

    Body ``i`` rests on the table (-1) or on body ``j`` when they come within ``within_m`` and the
    contact normal from the other to ``i`` points up by at least ``min_normal_z``; a pair (i, j)
    whose normals are between is side-on (whether ``i`` leans on ``j`` takes a simulation).

    Returns
    -------
    on : list of m sets of int
    side : list of (i, j)
    """
    on_all, side = [], []
    for i, body in enumerate(bodies):
        on = set()
        for j, other in [(-1, table)] + list(enumerate(bodies)):
            if other == body:
                continue
            normals = [cp[7][2] for cp in pb.getClosestPoints(body, other, within_m, physicsClientId=client)]
            if normals and max(normals) >= min_normal_z:  # contactNormalOnB: from the other towards i
                on.add(j)
            elif normals and j >= 0 and max(normals) > -min_normal_z:
                side.append((i, j))
        on_all.append(on)
    return on_all, side
