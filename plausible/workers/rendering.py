"""Headless depth and colour rendering of posed meshes with pyrender (EGL), and the one depth
renderer of posed object models (:class:`ObjectDepth`: boxes and cylinders ray cast exactly, other
meshes ray cast with open3d, or everything rasterised by pyrender)."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from plausible.pipeline.geometry import raycast
from plausible.pipeline.geometry.camera import Intrinsics
from plausible.pipeline.geometry.raycast import TABLE_HALF_SIZE_M
from plausible.workers.mesh_raycast import MeshCaster, MeshShape

# OpenCV camera (x right, y down, z forward) -> OpenGL camera (x right, y up, z backward).
CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])
TABLE_THICKNESS_M = 0.02


def _import_pyrender():
    # Headless rendering through EGL (Mesa llvmpipe without a GPU). Set once, here, before
    # PyOpenGL is first imported in this process.
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    if not hasattr(np, "infty"):  # pyrender 0.1.45 still uses np.infty, removed in numpy 2
        np.infty = np.inf
    import pyrender

    return pyrender


def table_mesh():
    """A thin box whose top face is the world plane z = 0 (trimesh, metres)."""
    import trimesh

    box = trimesh.creation.box((2 * TABLE_HALF_SIZE_M, 2 * TABLE_HALF_SIZE_M, TABLE_THICKNESS_M))
    box.apply_translation((0.0, 0.0, -TABLE_THICKNESS_M / 2))
    return box


class RenderScene:
    """A pyrender scene: a camera, a table and one node per object instance."""

    def __init__(
        self,
        pyrender,
        meshes,
        intr: Intrinsics,
        T_world_cam: np.ndarray,
        with_table: bool = True,
        colors=None,
        znear: float = 0.05,
        zfar: float = 20.0,
        ambient: float = 0.35,
        light_intensity: float = 3.0,
        lights: tuple = (),
    ):
        self.scene = pyrender.Scene(bg_color=(0.0, 0.0, 0.0, 0.0), ambient_light=(ambient, ambient, ambient))
        # pyrender places pixel centres at half-integers; FORMATS.md puts them at integers.
        cam = pyrender.IntrinsicsCamera(intr.fx, intr.fy, intr.cx + 0.5, intr.cy + 0.5, znear=znear, zfar=zfar)
        self.camera_node = self.scene.add(cam, pose=np.asarray(T_world_cam) @ CV_TO_GL)
        light = pyrender.DirectionalLight(color=np.ones(3), intensity=light_intensity)
        self.scene.add(light, pose=np.asarray(T_world_cam) @ CV_TO_GL)
        for T_world_light, intensity in lights:  # more directional lights, shining along their -z
            self.scene.add(pyrender.DirectionalLight(color=np.ones(3), intensity=intensity), pose=T_world_light)
        if with_table:
            mat = pyrender.MetallicRoughnessMaterial(baseColorFactor=(0.55, 0.45, 0.35, 1.0), metallicFactor=0.0)
            self.scene.add(pyrender.Mesh.from_trimesh(table_mesh(), material=mat, smooth=False))
        self.size = (int(intr.width), int(intr.height))
        self.object_nodes = []
        for i, mesh in enumerate(meshes):
            kwargs = {}
            if colors is not None:
                kwargs["material"] = pyrender.MetallicRoughnessMaterial(
                    baseColorFactor=tuple(colors[i]) + (1.0,) if len(colors[i]) == 3 else tuple(colors[i]),
                    metallicFactor=0.0,
                    roughnessFactor=0.8,
                )
            pm = pyrender.Mesh.from_trimesh(mesh, smooth=False, **kwargs)
            self.object_nodes.append(self.scene.add(pm, pose=np.eye(4)))

    def set_poses(self, T_world_obj: np.ndarray) -> None:
        """Place the objects: ``T_world_obj`` (m, 4, 4)."""
        for node, T in zip(self.object_nodes, T_world_obj):
            self.scene.set_pose(node, pose=T)


class Renderer:
    """One offscreen EGL context; renders :class:`RenderScene` objects (of any image size)."""

    def __init__(self, width: int = 640, height: int = 480):
        self._pyrender = _import_pyrender()
        self.width, self.height = int(width), int(height)
        self._renderer = self._pyrender.OffscreenRenderer(self.width, self.height)

    def make_scene(
        self, meshes, intr: Intrinsics, T_world_cam: np.ndarray, with_table: bool = True, colors=None, **lighting
    ) -> RenderScene:
        """A scene of ``meshes`` (trimesh, metres, model frame) seen with ``intr`` from ``T_world_cam``.

        ``lighting``: :class:`RenderScene`'s ``ambient`` (0-1), ``light_intensity`` of the light
        at the camera, and ``lights``, more directional lights as ``(T_world_light (4, 4),
        intensity)`` pairs shining along their -z.
        """
        return RenderScene(self._pyrender, meshes, intr, T_world_cam, with_table, colors, **lighting)

    def _fit(self, scene: RenderScene) -> None:
        # One context serves scenes of any size: the framebuffer follows the scene's camera.
        w, h = scene.size
        if (self._renderer.viewport_width, self._renderer.viewport_height) != (w, h):
            self._renderer.viewport_width, self._renderer.viewport_height = w, h

    def render_depth(self, scene: RenderScene, T_world_obj: np.ndarray) -> np.ndarray:
        """Depth (h, w) float32 in metres (0 = nothing) of the objects at ``T_world_obj`` (m, 4, 4)."""
        self._fit(scene)
        scene.set_poses(T_world_obj)
        return self._renderer.render(scene.scene, flags=self._pyrender.RenderFlags.DEPTH_ONLY)

    def render_rgbd(
        self, scene: RenderScene, T_world_obj: np.ndarray, shadows: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """Colour (h, w, 3) uint8 and depth (h, w) float32 metres of the objects at ``T_world_obj``
        (``shadows``: the directional lights cast shadows)."""
        self._fit(scene)
        scene.set_poses(T_world_obj)
        flags = self._pyrender.RenderFlags.SHADOWS_DIRECTIONAL if shadows else self._pyrender.RenderFlags.NONE
        color, depth = self._renderer.render(scene.scene, flags=flags)
        return color[..., :3].copy(), depth

    def close(self) -> None:
        """Release the EGL context."""
        if self._renderer is not None:
            self._renderer.delete()
            self._renderer = None


@dataclass
class ObjectsView:
    """How one image's objects are drawn (:meth:`ObjectDepth.view`): by ray casting (``rays``, the
    table's depth ``background_m`` and per object its ``ObjectModel.ray_shape`` or, for another
    mesh, its :class:`MeshShape`) or in a pyrender ``scene`` (the table and the models' meshes)."""

    T_cam_world: np.ndarray  # (4, 4)
    rays: raycast.RayGrid | None = None
    background_m: np.ndarray | None = None  # (h, w) m, 0 where a ray misses the table
    shapes: list | None = None
    scene: RenderScene | None = None


class ObjectDepth:
    """Depth images of posed object models on the table, one way for every shape: ray casting
    (boxes and cylinders exactly, :mod:`plausible.pipeline.geometry.raycast`; any other mesh with
    open3d, :class:`MeshCaster`, its scene built once per model mesh and kept here), or pyrender's
    meshes (its EGL context made on first need and owned here). The particle evaluator scores with
    it and the report draws with it."""

    def __init__(self):
        self.renderer: Renderer | None = None
        self.meshes: MeshCaster | None = None

    def view(self, models, intr: Intrinsics, T_world_cam: np.ndarray, ray_cast: bool = True) -> ObjectsView:
        """What drawing ``models`` (``ObjectModel`` per object) seen with ``intr`` from
        ``T_world_cam`` (4, 4) needs: ray cast when ``ray_cast``, else rasterised."""
        T_cam_world = np.linalg.inv(T_world_cam)
        if ray_cast:
            rays = raycast.RayGrid.of(intr)
            background = raycast.table_depth(rays, T_cam_world, raycast.TABLE_HALF_SIZE_M)
            return ObjectsView(T_cam_world, rays, background, [self._ray_shape(m) for m in models])
        import trimesh

        if self.renderer is None:
            self.renderer = Renderer(intr.width, intr.height)
        meshes = [trimesh.Trimesh(m.vertices, m.faces, process=False) for m in models]
        return ObjectsView(T_cam_world, scene=self.renderer.make_scene(meshes, intr, T_world_cam))

    def _ray_shape(self, model) -> tuple | MeshShape:
        """``model``'s exact ray shape, else its mesh's open3d scene (made once per mesh)."""
        if model.ray_shape is not None:
            return model.ray_shape
        if self.meshes is None:
            self.meshes = MeshCaster()
        return self.meshes.shape(model.vertices, model.faces)

    def draw(self, view: ObjectsView, T_world_obj: np.ndarray) -> np.ndarray:
        """Depth (h, w) float32 m (0 = nothing) of the objects at ``T_world_obj`` (m, 4, 4)."""
        if view.rays is None:
            return self.renderer.render_depth(view.scene, T_world_obj)
        T_cam_obj = view.T_cam_world @ T_world_obj
        exact = [i for i, s in enumerate(view.shapes) if not isinstance(s, MeshShape)]
        if len(exact) == len(view.shapes):
            return raycast.shapes_depth(view.background_m, view.rays, T_cam_obj, view.shapes)
        depth = raycast.shapes_depth(view.background_m, view.rays, T_cam_obj[exact], [view.shapes[i] for i in exact])
        for T, shape in zip(T_cam_obj, view.shapes):
            if isinstance(shape, MeshShape):
                self.meshes.add(depth, view.rays, T, shape)
        return depth

    def close(self) -> None:
        """Release the EGL context, when one was made, and the ray casting scenes."""
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None
        self.meshes = None
