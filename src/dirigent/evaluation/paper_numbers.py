"""The paper's Table 1 (DIRIGENt, IJCAI 2025) as data, and which rows a run is compared with.

Units as printed in the paper: joint loss and Cartesian loss are MSEs (the paper does not state the joint
normalisation or the Cartesian unit), the axis columns are mean absolute end-effector distances in metres.

Axes: the rows keep the paper's x / y / z as printed. For DIRI the paper's x is up-down, y the lateral reach
and z the depth lost in 2D images (section 5: "the x-axis is the easiest ... the up-down movement range", "the
z-axis is the hardest, presumably because much of the depth dimension is lost"; the pose ablation blames z on
"distance-dependent hand sizes"). Ours are NICOL's base frame (x forward = depth, y lateral, z up), so
`PaperRow.base_frame` swaps the DIRI rows' x and z before they are shown beside ours. The paper states no axis
meaning for EMIL: those rows are used as printed.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PaperRow:
    """One row of Table 1."""

    experiment: str
    configuration: str
    joint_loss: float
    cartesian_loss: float
    x: float
    y: float
    z: float

    @property
    def base_frame(self) -> tuple[float, float, float]:
        """(x, y, z) in the robot's base frame (x depth, y lateral, z up): a DIRI row's x and z swapped."""
        if self.configuration.startswith("DIRI"):
            return (self.z, self.y, self.x)
        return (self.x, self.y, self.z)

    @property
    def name(self) -> str:
        """Row name as used for look-ups: the configuration, prefixed for rows outside DIRIGENt proper."""
        return (
            self.configuration
            if self.experiment.startswith(("DIRIGENt", "Ablation"))
            else (f"{self.experiment} {self.configuration}")
        )


TABLE1: tuple[PaperRow, ...] = (
    PaperRow("HoRoPose", "DIRI fold 10", 0.023, 0.125, 0.226, 0.136, 0.100),
    PaperRow("DIRIGENt for EMIL", "EMIL Random 90:10", 0.0007, 0.005, 0.003, 0.004, 0.004),
    PaperRow("DIRIGENt for EMIL", "EMIL Average from all tasks", 0.047, 0.149, 0.024, 0.046, 0.028),
    PaperRow("Ablation: Pose Estimation", "DIRI fold 10 Pose 2D", 0.014, 0.113, 0.068, 0.064, 0.057),
    PaperRow("Ablation: Pose Estimation", "DIRI fold 10 Pose 3D", 0.021, 0.091, 0.088, 0.075, 0.068),
    PaperRow(
        "Ablation: Cartesian vs Joint", "DIRI fold 10 - Cartesian loss", 0.010, 0.160, 0.048, 0.071, 0.043
    ),
    PaperRow("Ablation: Cartesian vs Joint", "DIRI fold 10 - Joint loss", 0.134, 0.130, 0.052, 0.053, 0.038),
    PaperRow(
        "Ablation: Cartesian vs Joint",
        "DIRI fold 10 + Cartesian consistency",
        0.022,
        0.255,
        0.120,
        0.220,
        0.066,
    ),
    PaperRow(
        "Ablation: Cartesian vs Joint",
        "DIRI fold 10 + Direct Cartesian generation",
        0.017,
        0.146,
        0.064,
        0.078,
        0.047,
    ),
    PaperRow(
        "Ablation: Diffusion", "DIRI fold 10 - noisy input for training", 0.033, 0.250, 0.079, 0.137, 0.089
    ),
    PaperRow(
        "Ablation: Diffusion",
        "DIRI fold 10 + 50 iterative denoising steps",
        0.009,
        0.103,
        0.040,
        0.056,
        0.039,
    ),
    PaperRow("Ablation: Time", "DIRI fold 10 + overlayed past frame", 0.009, 0.100, 0.041, 0.052, 0.044),
    PaperRow("DIRIGENt (ours)", "DIRI fold 10 + 80 epochs", 0.009, 0.104, 0.039, 0.054, 0.038),
    PaperRow("DIRIGENt (ours)", "DIRI random 90:10", 0.0001, 0.0232, 0.002, 0.003, 0.002),
    PaperRow("DIRIGENt (ours)", "DIRI fold 10", 0.010, 0.111, 0.043, 0.060, 0.041),
    PaperRow("DIRIGENt (ours)", "DIRI average from all folds", 0.010, 0.106, 0.048, 0.061, 0.043),
)

ROWS: dict[str, PaperRow] = {row.name: row for row in TABLE1}


def split_kind(spec: str) -> str:
    """`random`, `person`, `task` or `fold` from a split spec such as `person=3` or `fold=2`."""
    return spec.split("=", 1)[0].strip().lower()


# Model-config switches (DirigentConfig fields) -> the ablation row they reproduce.
_ABLATION_ROWS: tuple[tuple[str, object, str], ...] = (
    ("condition", "pose2d", "DIRI fold 10 Pose 2D"),
    ("condition", "pose3d", "DIRI fold 10 Pose 3D"),
    ("w_cartesian", 0.0, "DIRI fold 10 - Cartesian loss"),
    ("w_joint", 0.0, "DIRI fold 10 - Joint loss"),
    ("cartesian_consistency", True, "DIRI fold 10 + Cartesian consistency"),
    ("noisy_input", False, "DIRI fold 10 - noisy input for training"),
)


def rows_for(
    spec: str, steps: int = 1, model: dict | None = None, robot: str | None = None
) -> list[PaperRow]:
    """The Table 1 rows a run with this split (and denoising steps, model config, robot) is comparable with.

    EMIL (robot "nico"): random -> "EMIL Random 90:10"; train-task=<t> (trained on one task, tested on the
    others, the paper's cross-task test) -> "EMIL Average from all tasks". A held-out task (task=<t>) has no
    Table 1 row: the paper never trains on three tasks and tests on the fourth."""
    kind = split_kind(spec)
    if "+" in spec:
        kind = split_kind(spec.split("+")[0])
    if robot == "nico":
        if kind == "random":
            return [ROWS["EMIL Random 90:10"]]
        if kind == "train-task":
            return [ROWS["EMIL Average from all tasks"]]
        return []
    if kind == "random":
        return [ROWS["DIRI random 90:10"]]
    if kind == "train-task":
        return [ROWS["EMIL Average from all tasks"]]
    if kind == "task":
        return []
    names = ["DIRI fold 10", "DIRI average from all folds", "HoRoPose DIRI fold 10"]
    model = model or {}
    extra: list[str] = []
    for field, value, row in _ABLATION_ROWS:
        if field in model and model[field] == value:
            extra.append(row)
    if model.get("cartesian_in_diffusion") and not model.get("cartesian_consistency"):
        extra.append("DIRI fold 10 + Direct Cartesian generation")
    if int(model.get("past_frames") or 0) > 0:
        extra.append("DIRI fold 10 + overlayed past frame")
    if steps > 1:
        extra.append("DIRI fold 10 + 50 iterative denoising steps")
    return [ROWS[n] for n in extra + names]
