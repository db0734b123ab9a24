"""`Robot`: a spec + URDF with differentiable forward kinematics (pytorch-kinematics), limits and
normalisation of the action vector."""

from __future__ import annotations

import contextlib
import copy
import io
import logging
from dataclasses import dataclass
from pathlib import Path

import pytorch_kinematics as pk
import torch

from .spec import RobotSpec, load_spec

ASSETS = Path(__file__).resolve().parent / "assets"
BUILTIN = ("nicol", "nico")
BUNDLE_SPEC = "robot.yaml"
"""The spec file of a robot bundle folder (`dirigent.robots.bundle`)."""


@contextlib.contextmanager
def quiet_urdf_parser():
    """Hide the URDF parser's 'Unknown tag' chatter (it writes to stderr and to a logger)."""
    log = logging.getLogger("pytorch_kinematics")
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        with contextlib.redirect_stderr(io.StringIO()):
            yield
    finally:
        log.setLevel(level)


def build_chain(urdf_text: str) -> pk.Chain:
    """A pytorch-kinematics Chain (float32, CPU) from URDF text, without parser noise."""
    with quiet_urdf_parser():
        return pk.build_chain_from_urdf(urdf_text)


@dataclass
class FKResult:
    """End-effector poses and arm keypoints in the robot's base frame."""

    position: torch.Tensor  # [..., n_arms, 3] metres
    quaternion: torch.Tensor  # [..., n_arms, 4] (w, x, y, z), w >= 0
    keypoints: torch.Tensor  # [..., n_arms, K, 3] metres


def canonical_quaternion(q: torch.Tensor) -> torch.Tensor:
    """Flip quaternions (w, x, y, z) to w >= 0."""
    return torch.where(q[..., :1] < 0, -q, q)


class Robot:
    """A robot model: action vector <-> URDF joints, limits, FK. See docs/architecture.md."""

    def __init__(self, spec: RobotSpec):
        self.spec = spec
        self.urdf_path: Path = spec.urdf_path
        self._urdf_text = spec.urdf_path.read_text()
        try:
            self._chain = build_chain(self._urdf_text)
        except Exception as e:  # the parser raises assorted exception types
            raise ValueError(f"{spec.urdf_path}: pytorch-kinematics cannot parse the URDF: {e}") from e
        self.urdf_joint_names: list[str] = list(self._chain.get_joint_parameter_names())
        self.link_names: list[str] = list(self._chain.get_frame_names(exclude_fixed=False))
        self._frame = {name: int(i) for name, i in self._chain.frame_to_idx.items()}  # rows of the FK tensor
        self.base_link = spec.base_link
        self.camera_link = spec.camera_link
        self._device = torch.device("cpu")
        self._dtype = torch.float32
        self._chains: dict[tuple[torch.device, torch.dtype], pk.Chain] = {}
        self._consts: dict[tuple[torch.device, torch.dtype], dict[str, torch.Tensor]] = {}

        # urdf_dof = q @ A + b: arm joints copy their action, hand motors expand by gain/offset,
        # every other DOF (e.g. the head) stays 0.
        n, d = self.n_actions, len(self.urdf_joint_names)
        col = {j: i for i, j in enumerate(self.urdf_joint_names)}
        A = torch.zeros(n, d, dtype=torch.float64)
        b = torch.zeros(d, dtype=torch.float64)
        for i, a in enumerate(spec.actions):
            m = spec.hand_motors.get(a)
            if m is None:
                A[i, col[a]] = 1.0
            else:
                for jn, g, o in zip(m.joints, m.gains, m.offsets, strict=True):
                    A[i, col[jn]] = g
                    b[col[jn]] = o
        self._A, self._b = A, b
        low = torch.tensor([spec.limits[a][0] for a in spec.actions], dtype=torch.float64)
        high = torch.tensor([spec.limits[a][1] for a in spec.actions], dtype=torch.float64)
        self._low, self._high = low, high
        # float32 limits rounded inwards, so a value clamped to them is inside the URDF's (float64) limits.
        self._low32, self._high32 = _inward_float32(low, up=True), _inward_float32(high, up=False)

        ee = [a.end_effector for a in spec.arms]
        kp = [k for a in spec.arms for k in a.keypoints]
        self._ee_idx = [self._frame[x] for x in ee]
        self._kp_idx = [self._frame[x] for x in kp]
        self._base_idx = self._frame[self.base_link]
        self._root_is_base = self._base_idx == 0

    # ------------------------------------------------------------------ description
    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def action_names(self) -> list[str]:
        return list(self.spec.actions)

    @property
    def n_actions(self) -> int:
        return len(self.spec.actions)

    @property
    def arms(self) -> list[str]:
        return [a.name for a in self.spec.arms]

    @property
    def end_effectors(self) -> list[str]:
        return [a.end_effector for a in self.spec.arms]

    @property
    def n_keypoints(self) -> int:
        return len(self.spec.arms[0].keypoints)

    @property
    def limits(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(low, high), float32 tensors [n_actions] in action order, on the robot's device.

        Rounded inwards from the spec's float64 limits: anything inside them is inside the URDF's limits.
        """
        return (self._low32.to(self._device), self._high32.to(self._device))

    def _arm(self, arm: str):
        for a in self.spec.arms:
            if a.name == arm:
                return a
        raise ValueError(f"{self.spec.path}: robot {self.name!r} has no arm {arm!r}; arms: {self.arms}")

    def arm_joint_indices(self, arm: str) -> list[int]:
        """Action indices of `arm`'s chain joints (base -> end effector order)."""
        return [self.spec.actions.index(j) for j in self._arm(arm).joints]

    def hand_motor_indices(self, arm: str) -> list[int]:
        """Action indices of `arm`'s hand motors."""
        return [self.spec.actions.index(m) for m in self._arm(arm).hand_motors]

    def arm_chain(self, arm: str) -> pk.SerialChain:
        """A fresh float32 CPU SerialChain base -> end effector of `arm` (call `.to()` on it afterwards)."""
        a = self._arm(arm)
        return pk.SerialChain(copy.deepcopy(self._chain), a.end_effector, self.base_link)

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, {self.n_actions} actions, arms={self.arms}, urdf={self.urdf_path.name})"

    # ------------------------------------------------------------------ devices
    def to(self, device: torch.device | str | None = None, dtype: torch.dtype | None = None) -> Robot:
        """Set the default device/dtype (limits, camera_pose without q) and prepare the chain there."""
        if device is not None:
            self._device = torch.device(device)
        if dtype is not None:
            self._dtype = dtype
        self._on(self._device, self._dtype)
        return self

    def _on(self, device: torch.device, dtype: torch.dtype) -> tuple[pk.Chain, dict[str, torch.Tensor]]:
        """The chain and constants on (device, dtype), built lazily and cached."""
        device = torch.device(device)
        if device.type == "cuda" and device.index is None:
            device = torch.device("cuda", torch.cuda.current_device())
        key = (device, dtype)
        if key not in self._chains:
            self._chains[key] = copy.deepcopy(self._chain).to(dtype=dtype, device=device)
            self._consts[key] = {
                "A": self._A.to(device, dtype),
                "b": self._b.to(device, dtype),
                "low": self._low.to(device, dtype),
                "high": self._high.to(device, dtype),
                "ee": torch.tensor(self._ee_idx, device=device),
                "kp": torch.tensor(self._kp_idx, device=device),
            }
        return self._chains[key], self._consts[key]

    @staticmethod
    def _fk_dtype(q: torch.Tensor) -> torch.dtype:
        return torch.float64 if q.dtype == torch.float64 else torch.float32

    def _check(self, q: torch.Tensor) -> torch.Tensor:
        if not torch.is_tensor(q):
            q = torch.as_tensor(q, dtype=self._dtype, device=self._device)
        if q.shape[-1] != self.n_actions:
            raise ValueError(
                f"{self.name}: expected q[..., {self.n_actions}] ({', '.join(self.action_names[:3])}, "
                f"...), got shape {tuple(q.shape)}"
            )
        return q

    # ------------------------------------------------------------------ joint values
    def urdf_joint_values(self, q: torch.Tensor) -> torch.Tensor:
        """Full URDF DOF vector [..., n_dof] (order `urdf_joint_names`) from actions q [..., n_actions]."""
        q = self._check(q)
        dtype = self._fk_dtype(q)
        _, c = self._on(q.device, dtype)
        return q.to(dtype) @ c["A"] + c["b"]

    def _transforms(self, q: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor], tuple[int, ...]]:
        """Link transforms [F, N, 4, 4] in the base frame for flattened q, the constants, the batch shape."""
        q = self._check(q)
        batch = tuple(q.shape[:-1])
        dtype = self._fk_dtype(q)
        chain, c = self._on(q.device, dtype)
        # pytorch-kinematics fails under autocast (issue #68): run FK in full precision.
        with torch.autocast(device_type=q.device.type, enabled=False):
            th = q.reshape(-1, self.n_actions).to(dtype) @ c["A"] + c["b"]
            # The tensor form of Chain.forward_kinematics: one call for the whole tree, without the
            # per-frame .item() host syncs of the dict form.
            T = chain.forward_kinematics_tensor(th)  # [F, N, 4, 4], in the URDF root frame
            if not self._root_is_base:
                T = torch.linalg.inv(T[self._base_idx]).unsqueeze(0) @ T
        return T, c, batch

    def forward_kinematics(self, q: torch.Tensor) -> FKResult:
        """End-effector position/quaternion and keypoints for q [..., n_actions] (one full-chain FK call)."""
        T, c, batch = self._transforms(q)
        with torch.autocast(device_type=T.device.type, enabled=False):
            ee = T.index_select(0, c["ee"]).transpose(0, 1)  # [N, arms, 4, 4]
            kp = T.index_select(0, c["kp"]).transpose(0, 1)[..., :3, 3]  # [N, arms*K, 3]
            quat = canonical_quaternion(pk.matrix_to_quaternion(ee[..., :3, :3]))
        n_arms = len(self.spec.arms)
        return FKResult(
            position=ee[..., :3, 3].reshape(*batch, n_arms, 3),
            quaternion=quat.reshape(*batch, n_arms, 4),
            keypoints=kp.reshape(*batch, n_arms, self.n_keypoints, 3),
        )

    def link_poses(self, q: torch.Tensor, links: list[str] | None = None) -> dict[str, torch.Tensor]:
        """{link: [..., 4, 4]} in the base frame for every link (or the ones named)."""
        names = self.link_names if links is None else list(links)
        unknown = [x for x in names if x not in self.link_names]
        if unknown:
            raise ValueError(f"{self.urdf_path}: unknown links {unknown}")
        T, _, batch = self._transforms(q)
        return {x: T[self._frame[x]].reshape(*batch, 4, 4) for x in names}

    def camera_pose(self, q: torch.Tensor | None = None) -> torch.Tensor:
        """Eye-camera link pose in the base frame: [4, 4] (q None: mid-limit pose), or [..., 4, 4] for q."""
        if self.camera_link is None:
            raise ValueError(f"{self.spec.path}: robot {self.name!r} defines no camera_link")
        single = q is None
        if single:
            q = self.mid_configuration().to(self._device, self._dtype)
        pose = self.link_poses(q, [self.camera_link])[self.camera_link]
        return pose[0] if single else pose

    def mid_configuration(self) -> torch.Tensor:
        """[1, n_actions] the middle of every joint range."""
        return ((self._low + self._high) / 2).to(torch.float32).unsqueeze(0)

    # ------------------------------------------------------------------ limits
    def _lh(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self._low.to(x.device, x.dtype), self._high.to(x.device, x.dtype)

    def normalize(self, q: torch.Tensor) -> torch.Tensor:
        """Map q from [low, high] to [-1, 1], per action."""
        q = self._check(q)
        low, high = self._lh(q)
        return 2 * (q - low) / (high - low) - 1

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        """Map x from [-1, 1] back to [low, high]."""
        x = self._check(x)
        low, high = self._lh(x)
        return low + (x + 1) * (high - low) / 2

    def clamp(self, q: torch.Tensor) -> torch.Tensor:
        """q clipped into the joint limits (float32 and lower: the inward-rounded float32 limits)."""
        q = self._check(q)
        if q.dtype == torch.float64:
            low, high = self._lh(q)
            return torch.clamp(q, low, high)
        out = torch.clamp(q.float(), self._low32.to(q.device), self._high32.to(q.device))
        return out.to(q.dtype)

    def sample(
        self, n: int, generator: torch.Generator | None = None, dtype: torch.dtype = torch.float32
    ) -> torch.Tensor:
        """n uniform random in-limit configurations [n, n_actions] (CPU)."""
        u = torch.rand(n, self.n_actions, generator=generator, dtype=torch.float64)
        return self.clamp((self._low + u * (self._high - self._low)).to(dtype))


def _inward_float32(x: torch.Tensor, up: bool) -> torch.Tensor:
    """x (float64) as float32, moved one step inwards where rounding went outside (>= x if `up`, else <=)."""
    f = x.to(torch.float32)
    if up:
        return torch.where(f.double() < x, torch.nextafter(f, torch.tensor(float("inf"))), f)
    return torch.where(f.double() > x, torch.nextafter(f, torch.tensor(float("-inf"))), f)


def load_robot(name_or_path: str | Path) -> Robot:
    """A built-in robot ("nicol", "nico"), one from a spec file (.yaml/.yml/.json), or one from a robot
    bundle folder (a folder holding `robot.yaml`, see `dirigent.robots.bundle`; not hash-checked here:
    `load_bundle` checks a copy against its record)."""
    s = str(name_or_path)
    if s in BUILTIN:
        path = ASSETS / f"{s}.yaml"
    else:
        path = Path(s)
        if path.is_dir():
            if not (path / BUNDLE_SPEC).is_file():
                raise ValueError(f"{path}: a folder, but not a robot bundle ({BUNDLE_SPEC} not found in it)")
            path = path / BUNDLE_SPEC
        elif path.suffix.lower() not in (".yaml", ".yml", ".json"):
            raise ValueError(
                f"unknown robot {s!r}: use a built-in name {list(BUILTIN)}, a spec .yaml/.json path or a "
                f"robot bundle folder (holding {BUNDLE_SPEC})"
            )
        if not path.exists():
            raise ValueError(f"{path}: robot spec file not found")
    return Robot(load_spec(path))
