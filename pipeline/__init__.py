"""Numerical core of plausible: pure functions over numpy arrays.

Nothing in this package imports ray, pybullet, pyrender or pyarrow. Units are SI
(metres, radians, seconds) unless a name says otherwise (``_mm``, ``_deg``).

Quaternion convention, stated once for the whole project: **(w, x, y, z), scalar
first**. pybullet (xyzw) and rerun (xyzw) are converted at their edges, in
``workers/physics.py`` and ``jobs/recording.py``.

A *pose7* is ``(x, y, z, qw, qx, qy, qz)`` of an object in the world frame; a
*particle* is one scene hypothesis ``(m, 7)``, a particle set ``(n, m, 7)``.
"""
