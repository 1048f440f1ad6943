"""Off-screen rendering: choosing a GL backend and a fast MuJoCo camera per env.

`MUJOCO_GL` is read once, when `mujoco` is first imported, so `select_gl_backend` runs when
`pixel_fans.envs` is imported, before any suite imports MuJoCo. It only sets the variable where the
user left it unset. Each env owns its `mujoco.Renderer` (its own GL context, made current before
every render), so several live envs render their own scenes and closing one does not blank the
others (Meta-World issue #448 comes from envs sharing gymnasium's renderer).
"""

from __future__ import annotations

import atexit
import ctypes
import ctypes.util
import gc
import os
import sys
import traceback
import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import mujoco

# Backend -> (shared library to look for, Debian package that provides it).
GL_BACKENDS: dict[str, tuple[str, str]] = {
    "egl": ("EGL", "libegl1 (with libgl1-mesa-dri for software rendering)"),
    "osmesa": ("OSMesa", "libosmesa6"),
}


# Cameras still open at interpreter exit are closed by `_close_all` while EGL is still up; left
# to garbage collection they print an EGLError during teardown.
_LIVE_CAMERAS: weakref.WeakSet[MujocoCamera] = weakref.WeakSet()


@dataclass(frozen=True)
class MujocoScene:
    """What one env step costs in bare MuJoCo: `frame_skip` mj_steps and one camera render."""

    model: mujoco.MjModel
    """The env's own model (with its render settings)."""
    frame_skip: int
    """Physics steps per env step."""
    camera: str | int
    """The env's default camera."""


class RenderingUnavailable(RuntimeError):
    """No off-screen GL backend works on this machine."""


def _library_loads(name: str) -> bool:
    path = ctypes.util.find_library(name)
    if path is None:
        return False
    try:
        ctypes.CDLL(path)
    except OSError:
        return False
    return True


def select_gl_backend() -> str | None:
    """Set `MUJOCO_GL` (and PyOpenGL's platform) to egl, else osmesa, unless the user set it.

    Returns the backend in force, or None when no backend library is present (rendering then
    fails with `RenderingUnavailable`; symbolic tasks still run).
    """
    chosen = os.environ.get("MUJOCO_GL")
    if chosen:
        return chosen.lower()
    if "mujoco" in sys.modules:
        return None  # too late to choose: MuJoCo already read the variable
    for backend, (library, _package) in GL_BACKENDS.items():
        if _library_loads(library):
            os.environ["MUJOCO_GL"] = backend
            os.environ.setdefault("PYOPENGL_PLATFORM", backend)
            return backend
    return None


MUJOCO_GL_VALUES = ("egl", "osmesa", "glfw", "glx", "", "enable", "enabled", "on", "true", "1",
                    "disable", "disabled", "off", "false", "0")
"""The MUJOCO_GL values MuJoCo 3 accepts on Linux (`mujoco/gl_context.py`)."""


def check_gl_environment() -> None:
    """`RenderingUnavailable` for a MUJOCO_GL that MuJoCo refuses at import, or a
    PYOPENGL_PLATFORM that disagrees with it (MuJoCo's EGL and OSMesa contexts need them to
    match): said before any env is built."""
    backend = os.environ.get("MUJOCO_GL", "").lower().strip()
    if backend not in MUJOCO_GL_VALUES:
        raise RenderingUnavailable(
            f"MUJOCO_GL={backend} is not a MuJoCo GL backend; set it to egl or osmesa (or unset "
            "it to let pixel_fans choose)")
    platform = os.environ.get("PYOPENGL_PLATFORM", "").lower().strip()
    if backend in GL_BACKENDS and platform and platform != backend:
        raise RenderingUnavailable(
            f"MUJOCO_GL={backend} but PYOPENGL_PLATFORM={platform}: MuJoCo's {backend} context "
            f"needs them to match; set PYOPENGL_PLATFORM={backend} or unset it")


def _unavailable_message(error: Exception) -> str:
    """One line: the backend tried, why it failed, the Debian package of each backend."""
    backend = os.environ.get("MUJOCO_GL")
    tried = f"MUJOCO_GL={backend}" if backend else "MUJOCO_GL unset (no EGL or OSMesa library)"
    reason = " ".join(str(error).split())
    hints = [f"MUJOCO_GL={name} needs the Debian package {package}"
             for name, (_library, package) in GL_BACKENDS.items()]
    return (
        f"off-screen rendering failed with {tried} ({reason}); "
        f"{'; '.join(hints)} (apt-get install -y libegl1 libgl1-mesa-dri libosmesa6); "
        "set MUJOCO_GL to a backend that works, or train with --symbolic"
    )


def _release_quietly(error: BaseException) -> None:
    """Free what a failed `mujoco.Renderer(...)` left half-built in `error`'s traceback.

    MuJoCo's `Renderer.__del__` and `GLContext.__del__` read attributes their failed `__init__`
    never set, so collecting them prints "Exception ignored ... AttributeError" tracebacks under
    the one-line error. Clearing the frames collects them now, with those reports dropped.
    """
    previous = sys.unraisablehook

    def hook(unraisable: sys.UnraisableHookArgs) -> None:
        if not isinstance(unraisable.exc_value, AttributeError):
            previous(unraisable)

    sys.unraisablehook = hook
    try:
        traceback.clear_frames(error.__traceback__)
        error.__traceback__ = None
        gc.collect()
    finally:
        sys.unraisablehook = previous


def probe_offscreen() -> None:
    """Render one 8 px frame of an empty MuJoCo scene; `RenderingUnavailable` if it fails.

    Run before training writes anything, so a machine without a working GL backend stops with
    the one-line message instead of at the first pixel observation.
    """
    import mujoco

    model = mujoco.MjModel.from_xml_string("<mujoco/>")
    camera = MujocoCamera(model, 8, -1)
    try:
        camera.render(mujoco.MjData(model))
    finally:
        camera.close()


def check_camera(model: mujoco.MjModel, camera: str | int) -> None:
    """A `ValueError` naming the scene's cameras where `camera` (a name) is not one of them:
    told when the env is built, not at its first pixel observation."""
    import mujoco

    if isinstance(camera, str) and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA,
                                                     camera) < 0:
        names = [model.camera(index).name for index in range(model.ncam)]
        raise ValueError(f"camera {camera!r} is not in the scene; its cameras: "
                         f"{', '.join(names) or 'none'} (or leave --camera out)")


class MujocoCamera:
    """One env's off-screen camera on a MuJoCo model: uint8 (H, W, 3) frames.

    `fast` turns off shadows, reflections and multisampling, which dominate the cost of software
    GL (on the 2-core development machine: 10-12 → 110-150 renders/s on Meta-World at 64 px);
    `fast=False` keeps the model's own look. `flip` rotates the picture by 180° for cameras
    mounted upside down (Meta-World's corner cameras). `scene_option` picks what is drawn
    (robosuite hides its collision geoms, group 0, this way).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        image_size: int,
        camera: str | int,
        *,
        fast: bool = True,
        flip: bool = False,
        scene_option: mujoco.MjvOption | None = None,
    ) -> None:
        import mujoco

        if image_size < 1:
            raise ValueError(f"image_size must be positive, got {image_size}")
        self.image_size = image_size
        self.camera = camera
        self.flip = flip
        self._scene_option = scene_option
        if fast:
            model.vis.quality.offsamples = 0
            model.vis.quality.shadowsize = 0
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, image_size)
        model.vis.global_.offheight = max(model.vis.global_.offheight, image_size)
        try:
            self._renderer = mujoco.Renderer(model, height=image_size, width=image_size)
        except Exception as error:  # the GL stack raises several unrelated types here
            message = _unavailable_message(error)
            _release_quietly(error)
            raise RenderingUnavailable(message) from None
        if fast:
            self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
            self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        if not _LIVE_CAMERAS:
            # Registered after MuJoCo's own EGL exit hook, so it runs before that one terminates
            # the display (atexit runs hooks last-in, first-out).
            atexit.unregister(_close_all)
            atexit.register(_close_all)
        _LIVE_CAMERAS.add(self)

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """The current scene as a uint8 (H, W, 3) array."""
        self._renderer.update_scene(data, camera=self.camera, scene_option=self._scene_option)
        frame = self._renderer.render()
        if self.flip:
            frame = frame[::-1, ::-1]
        return np.ascontiguousarray(frame, dtype=np.uint8)

    def close(self) -> None:
        """Free the GL context (idempotent); an unclosed one prints an EGLError at exit."""
        renderer = getattr(self, "_renderer", None)
        if renderer is not None:
            renderer.close()
            self._renderer = None


def _close_all() -> None:
    for camera in list(_LIVE_CAMERAS):
        camera.close()
