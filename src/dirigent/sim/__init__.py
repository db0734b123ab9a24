"""The simulated DIRI recording protocol: robot demonstration (IK), simulated people, imitation, rendering.

Importing this package picks an offscreen OpenGL backend for MuJoCo (EGL, or OSMesa where EGL is missing)
unless the user set `MUJOCO_GL`; it must happen before `mujoco` is first imported.
"""

from __future__ import annotations

from dirigent.utils.gl import choose_gl_backend

choose_gl_backend()
