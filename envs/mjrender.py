"""Video frames of recorded MuJoCo states, offscreen through EGL (host side; MJX itself does not render).

    frames = mjrender.Renderer(mj_model, size=256, camera=mjrender.Camera(lookat=(0, 0, 0.9)))
    rgb_HxWx3 = frames(qpos)                      # uint8, set qpos, mj_forward, draw

EGL is used directly (``mujoco.egl``), whatever ``MUJOCO_GL`` said when ``mujoco`` was first imported, so
the arm tasks' videos need no display: on a GPU machine the vendor's EGL renders, on a machine without
one Mesa's software EGL does (``EGL_PLATFORM=surfaceless``, set here when unset). ``available()`` says
whether a context can be made; a caller without one skips the video and keeps the MCAP log.
"""

from __future__ import annotations

import atexit
import dataclasses
import functools
import os

import mujoco
import numpy as np


@dataclasses.dataclass(frozen=True)
class Camera:
  """A free camera: looks at ``lookat`` from ``distance`` (m), ``azimuth`` / ``elevation`` in degrees."""
  lookat: tuple[float, float, float] = (0.0, 0.0, 0.0)
  distance: float = 1.5
  azimuth: float = 90.0
  elevation: float = -30.0


@functools.cache
def _gl_context():
  """One EGL context per process (created on first use, freed before EGL terminates at exit)."""
  os.environ.setdefault("EGL_PLATFORM", "surfaceless")  # Mesa: no display needed
  from mujoco import egl
  ctx = egl.GLContext(1, 1)
  ctx.make_current()
  atexit.register(ctx.free)  # registered after egl's eglTerminate, so it runs first
  return ctx


@functools.cache
def available() -> bool:
  """Whether an offscreen EGL context can be made on this machine."""
  try:
    _gl_context()
    return True
  except Exception:  # noqa: BLE001 (ImportError, RuntimeError, EGLError: any means "no")
    return False


class Renderer:
  """``renderer(qpos) -> (size, size, 3) uint8`` of ``mj_model`` posed at ``qpos``, in the renderer's own
  MjData (the caller's stays untouched; the model's offscreen buffer is enlarged if ``size`` needs it)."""

  def __init__(self, mj_model: mujoco.MjModel, size: int = 256, camera: Camera = Camera()):
    self.model = mj_model
    self.size = int(size)
    self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, self.size)
    self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, self.size)
    self.data = mujoco.MjData(self.model)
    _gl_context().make_current()
    self._ctx = mujoco.MjrContext(self.model, mujoco.mjtFontScale.mjFONTSCALE_100)
    mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
    self._scene = mujoco.MjvScene(self.model, maxgeom=2000)
    self._opt = mujoco.MjvOption()
    self._cam = mujoco.MjvCamera()
    self._cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    self._cam.lookat[:] = camera.lookat
    self._cam.distance, self._cam.azimuth, self._cam.elevation = (camera.distance, camera.azimuth,
                                                                   camera.elevation)
    self._rect = mujoco.MjrRect(0, 0, self.size, self.size)

  def __call__(self, qpos) -> np.ndarray:
    self.data.qpos[:] = np.asarray(qpos, np.float64)[: self.model.nq]
    mujoco.mj_forward(self.model, self.data)
    _gl_context().make_current()
    mujoco.mjv_updateScene(self.model, self.data, self._opt, None, self._cam, mujoco.mjtCatBit.mjCAT_ALL,
                           self._scene)
    mujoco.mjr_render(self._rect, self._scene, self._ctx)
    rgb = np.empty((self.size, self.size, 3), np.uint8)
    mujoco.mjr_readPixels(rgb, None, self._rect, self._ctx)
    return np.flipud(rgb).copy()  # OpenGL's rows run bottom-up
