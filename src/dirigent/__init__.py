"""DIRIGENt: end-to-end robotic imitation of human demonstrations with a conditional diffusion model.

Data flow: robot model (`dirigent.robots`) -> dataset (`dirigent.data`, `dirigent.sim`) -> model
(`dirigent.models`) -> train / eval (`dirigent.training`, `dirigent.evaluation`) -> report; and
camera -> model -> safe command (`dirigent.inference`).
"""

__version__ = "0.2.0"

from dirigent.utils.gl import choose_gl_backend as _choose_gl_backend

_choose_gl_backend()
