"""plausible: physics-informed scene estimation and sketch-based object capture for robot manipulation.

Layers (each may import only those below it; ``make lint`` checks this):

- :mod:`plausible.jobs`: drivers, Ray session, recordings, report, generators, command-line mains;
- :mod:`plausible.workers`: owners of a simulator or renderer context (pybullet, pyrender);
- :mod:`plausible.datasets`: readers beside writers, mm on disk to metres in memory;
- :mod:`plausible.schemas`: the Arrow schemas of the output files;
- :mod:`plausible.pipeline`: the numerical core, numpy and scipy only.
"""

__version__ = "0.2.0"
