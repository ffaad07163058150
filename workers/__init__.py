"""Thin owners of simulator and renderer contexts (pybullet, pyrender), used by Ray actors.

Each class makes its pybullet client or renderer once in ``__init__`` and passes the client
id explicitly; nothing here keeps module-level simulator state. The numerics live in
``pipeline/``.
"""
