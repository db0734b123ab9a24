"""Robot models: spec files + the project's own URDFs, differentiable FK, limits, normalisation."""

from .robot import BUILTIN, FKResult, Robot, build_chain, canonical_quaternion, load_robot, quiet_urdf_parser
from .spec import ArmSpec, HandMotor, RobotSpec, load_spec

__all__ = [
    "BUILTIN",
    "ArmSpec",
    "FKResult",
    "HandMotor",
    "Robot",
    "RobotSpec",
    "build_chain",
    "canonical_quaternion",
    "load_robot",
    "load_spec",
    "quiet_urdf_parser",
]
