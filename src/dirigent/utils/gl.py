"""Offscreen OpenGL for MuJoCo: EGL, or OSMesa where EGL is missing, unless the user set `MUJOCO_GL`.

It must run before `mujoco` is first imported (pytorch-kinematics imports it): dirigent/__init__.py calls it.
"""

from __future__ import annotations

import ctypes.util
import os


def choose_gl_backend() -> str:
    """Set MUJOCO_GL (egl, else osmesa) if unset; returns the backend in use."""
    if not os.environ.get("MUJOCO_GL"):
        if ctypes.util.find_library("EGL"):
            os.environ["MUJOCO_GL"] = "egl"
        elif ctypes.util.find_library("OSMesa"):
            os.environ["MUJOCO_GL"] = "osmesa"
        else:
            os.environ["MUJOCO_GL"] = "egl"  # mujoco's own error then names what is missing
    if os.environ["MUJOCO_GL"] == "osmesa":
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    return os.environ["MUJOCO_GL"]


def fix_offscreen_context() -> None:
    """If mujoco was imported before MUJOCO_GL was set (pytorch-kinematics imports it), it picked GLFW,
    which needs a display; switch its offscreen context class to the chosen headless backend."""
    from mujoco.rendering.classic import gl_context

    want = choose_gl_backend()
    if getattr(gl_context, "_MUJOCO_GL", want) == want:
        return
    if want == "egl":
        from mujoco.egl import GLContext
    elif want == "osmesa":
        from mujoco.osmesa import GLContext
    else:
        return
    gl_context.GLContext = GLContext
    gl_context._MUJOCO_GL = want
