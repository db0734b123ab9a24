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
