"""Physical projection in pybullet: drop a scene hypothesis under gravity until it is at rest.

- :mod:`~plausible.workers.physics.world`: :class:`PhysicsWorld`, the one owner of a worker's
  pybullet client (the table, the bodies, their states);
- :mod:`~plausible.workers.physics.collision_shapes`: what a body is built from (:class:`BodySpec`;
  boxes, hulls, V-HACD parts of concave meshes, :class:`CollisionShapes`);
- :mod:`~plausible.workers.physics.projection`: the projection's start, held objects and the
  simulation until at rest;
- :mod:`~plausible.workers.physics.contacts`: penetrations, near pairs, support gaps, supports;
- :mod:`~plausible.workers.physics.bullet`: pybullet imported quietly, quaternion conversions.
"""

from plausible.workers.physics.collision_shapes import BodySpec, CollisionShapes
from plausible.workers.physics.world import PhysicsWorld

__all__ = ["BodySpec", "CollisionShapes", "PhysicsWorld"]
