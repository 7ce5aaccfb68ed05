"""Fast offscreen camera over a robosuite/MuJoCo model: RGB and per-object segmentation masks.

Speed levers applied to the model once (no rebuild per episode): shadows off, reflections off,
anti-aliasing off, and a low-poly look for the arm (its collision meshes, ~200-300 faces per link,
are drawn in place of the ~180k-face visual meshes).
"""
from __future__ import annotations

import atexit
import os
import weakref

import mujoco
import numpy as np

RENDER_GROUP = 1  #: geom group drawn by the camera (robosuite's visual group)
HIDDEN_GROUP = 3  #: where the arm's high-poly visual meshes are parked
ARM_RGBA = {"robot": (0.92, 0.92, 0.92, 1.0), "gripper": (0.35, 0.35, 0.38, 1.0), "fixed_mount": (0.2, 0.2, 0.22, 1.0)}


def apply_fast_visuals(model: mujoco.MjModel, low_poly_arm: bool = True) -> None:
    """Edit ``model`` in place for cheap software rendering. Idempotent."""
    model.light_castshadow[:] = 0
    model.vis.quality.shadowsize = 0
    model.vis.quality.offsamples = 0
    model.mat_reflectance[:] = 0.0
    if not low_poly_arm:
        return
    for gid in range(model.ngeom):
        body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.geom_bodyid[gid]) or ""
        kind = next((k for k in ARM_RGBA if body.startswith(k)), None)
        if kind is None:
            continue
        if model.geom_group[gid] == RENDER_GROUP and model.geom_type[gid] == mujoco.mjtGeom.mjGEOM_MESH:
            model.geom_group[gid] = HIDDEN_GROUP
        elif model.geom_group[gid] == 0:
            model.geom_group[gid] = RENDER_GROUP
            model.geom_rgba[gid] = ARM_RGBA[kind]
            model.geom_matid[gid] = -1


_GL_PID: int | None = None
"""The process that created a GL context (a forked child must not create one)."""


class Camera:
    """One named camera rendering (H, W, 3) uint8 upright RGB and boolean masks of chosen geoms."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, camera: str, height: int, width: int):
        self.model, self.data, self.camera = model, data, camera
        self.height, self.width = height, width
        self._renderer = None  # the GL context is made on first use: an env that is only built (e.g.
        # gymnasium's vector envs build one in the parent to read its spaces) never touches EGL
        self.option = mujoco.MjvOption()
        self.option.geomgroup[:] = 0
        self.option.geomgroup[RENDER_GROUP] = 1
        self.option.sitegroup[:] = 0
        self.extra_geoms: list[dict] = []
        """Visual-only geoms drawn into every frame (``add_extra_geoms``); not in the model."""

    @property
    def renderer(self) -> mujoco.Renderer:
        global _GL_PID
        if self._renderer is None:
            if _GL_PID is not None and _GL_PID != os.getpid():
                raise RuntimeError(
                    "sfbench env rendering in a process forked after its parent rendered: MuJoCo's EGL "
                    "context deadlocks there. Use spawn, e.g. gymnasium.make_vec(..., vectorization_mode="
                    "'async', vector_kwargs={'context': 'spawn'})")
            self._renderer = mujoco.Renderer(self.model, self.height, self.width)
            _GL_PID = os.getpid()
            # Free the GL context before mujoco's own atexit hook terminates EGL (atexit runs LIFO).
            atexit.register(_close_quietly, weakref.ref(self))
        return self._renderer

    def render(self, mask_geoms: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        """RGB (H, W, 3) uint8 and, if ``mask_geoms`` (geom ids) is given, a (H, W) bool mask of them."""
        self.renderer.update_scene(self.data, camera=self.camera, scene_option=self.option)
        self.add_extra_geoms()
        rgb = self.renderer.render().copy()
        mask = None
        if mask_geoms is not None:
            self.renderer.enable_segmentation_rendering()
            try:
                seg = self.renderer.render()
            finally:
                self.renderer.disable_segmentation_rendering()
            is_geom = seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM
            mask = is_geom & np.isin(seg[..., 0], mask_geoms)
        return rgb, mask

    def add_extra_geoms(self) -> None:
        """Append ``extra_geoms`` to the scene just updated: each a dict of ``type`` (a
        ``mjtGeom`` value), ``size`` (3,) m, ``pos`` (3,) m world, ``rgba`` (4,) 0-1. They are drawn
        and lit like model geoms, are in no segmentation mask and have no physics."""
        scene = self.renderer.scene
        for geom in self.extra_geoms:
            if scene.ngeom >= scene.maxgeom:
                break
            mujoco.mjv_initGeom(scene.geoms[scene.ngeom], int(geom["type"]), np.asarray(geom["size"], np.float64),
                                np.asarray(geom["pos"], np.float64), np.eye(3).ravel(),
                                np.asarray(geom["rgba"], np.float32))
            scene.geoms[scene.ngeom].segid = -1  # (initGeom leaves it unset): no segmentation id
            scene.ngeom += 1

    def upload_texture(self, texid: int) -> None:
        """Push ``model.tex_data`` of texture ``texid`` to the GPU context (the renderer caches textures)."""
        self.renderer._gl_context.make_current()
        mujoco.mjr_uploadTexture(self.model, self.renderer._mjr_context, int(texid))

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _close_quietly(ref: "weakref.ref[Camera]") -> None:
    camera = ref()
    if camera is not None:
        camera.close()
