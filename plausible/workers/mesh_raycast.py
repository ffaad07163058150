"""Depth of posed triangle meshes by ray casting (open3d's Embree ``RaycastingScene``).

A model's mesh is put into one ray casting scene in its own frame, once, and kept; a posed
instance of it is drawn by casting, moved into the model's frame (origin ``-R^T t``, direction
``R^T (x, y, 1)``), only the pixel rays that enter its vertices' bounding box
(:func:`plausible.pipeline.geometry.raycast.box_slabs`) nearer than what the depth image already
holds there: no other ray can hit the mesh nearer. The rays' directions have
camera ``z = 1``, so a hit's ray parameter is its depth along the camera z, the convention of
:mod:`plausible.pipeline.geometry.raycast` (pixel centres of FORMATS.md, 0 = nothing).
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from plausible.pipeline.geometry import raycast


@dataclass(frozen=True)
class MeshShape:
    """A model mesh ready to ray cast: its ``scene`` (``open3d.t.geometry.RaycastingScene``, model
    frame) and its vertices' bounding box (m, model frame)."""

    scene: object
    centre_m: np.ndarray  # (3,) float64, the bounding box's centre, model frame
    half_extents_m: np.ndarray  # (3,) float64


class MeshCaster:
    """Owns one open3d ray casting scene per model mesh (built on first need, the last
    ``CACHE_MODELS`` kept) and draws posed meshes into depth images with them.

    Parameters
    ----------
    threads : int
        Threads of each cast (0: open3d's default, every core). 1: a worker process is one core's
        work, as the evaluator's Ray actors are.
    """

    CACHE_MODELS = 64

    def __init__(self, threads: int = 1):
        import open3d as o3d

        self._o3d = o3d
        self.threads = int(threads)
        self._shapes: OrderedDict[bytes, MeshShape] = OrderedDict()

    def shape(self, vertices: np.ndarray, faces: np.ndarray) -> MeshShape:
        """The ray casting shape of the mesh ``vertices`` (k, 3) m and ``faces`` (f, 3), built once."""
        vertices = np.ascontiguousarray(vertices, dtype=np.float32)
        faces = np.ascontiguousarray(faces, dtype=np.uint32)
        key = hashlib.blake2b(vertices.tobytes() + b"|" + faces.tobytes(), digest_size=16).digest()
        if key in self._shapes:
            self._shapes.move_to_end(key)
            return self._shapes[key]
        scene = self._o3d.t.geometry.RaycastingScene()
        scene.add_triangles(self._o3d.core.Tensor(vertices), self._o3d.core.Tensor(faces))
        lo, hi = vertices.min(axis=0).astype(np.float64), vertices.max(axis=0).astype(np.float64)
        shape = MeshShape(scene, 0.5 * (lo + hi), 0.5 * (hi - lo) + 1e-6)
        self._shapes[key] = shape
        while len(self._shapes) > self.CACHE_MODELS:
            self._shapes.popitem(last=False)
        return shape

    def add(self, depth_m: np.ndarray, rays: raycast.RayGrid, T_cam_obj: np.ndarray, shape: MeshShape) -> None:
        """Draw one posed mesh into ``depth_m`` (h, w) float, in place: each pixel keeps the nearer
        of its depth and the mesh's (0 = nothing yet).

        Parameters
        ----------
        depth_m : (h, w) float32 or float64, m
        rays : RayGrid
        T_cam_obj : (4, 4) float64
            Model-to-camera transform.
        shape : MeshShape
        """
        T_cam_box = np.array(T_cam_obj, dtype=np.float64, copy=True)
        T_cam_box[:3, 3] += T_cam_box[:3, :3] @ shape.centre_m
        slabs = raycast.box_slabs(rays, T_cam_box, shape.half_extents_m)
        if slabs is None:
            return
        (u0, v0, u1, v1), t_near, t_far = slabs
        window = depth_m[v0:v1, u0:u1]
        vv, uu = np.nonzero((t_far >= np.maximum(t_near, 0.0)) & ((window <= 0) | (window > t_near)))
        if len(vv) == 0:
            return
        R, t = T_cam_obj[:3, :3], T_cam_obj[:3, 3]
        cast = np.empty((len(vv), 6), np.float32)
        cast[:, :3] = -(R.T @ t)  # the camera centre in the model frame
        # R^T (x, y, 1) per ray: the rows of R weighted by x, y and 1
        cast[:, 3:] = rays.x[u0 + uu, None] * R[0] + rays.y[v0 + vv, None] * R[1] + R[2]
        t_hit = self._scene_cast(shape, self._o3d.core.Tensor(cast))
        old = window[vv, uu]
        nearer = np.isfinite(t_hit) & (t_hit > 0) & ((old <= 0) | (old > t_hit))
        window[vv[nearer], uu[nearer]] = t_hit[nearer]

    def _scene_cast(self, shape: MeshShape, rays) -> np.ndarray:
        """(n,) float32 ray parameter of each ray's first hit (inf: none)."""
        return shape.scene.cast_rays(rays, nthreads=self.threads)["t_hit"].numpy()
