"""Policy checkpoint folders: model.safetensors, config.json and robot/, written atomically, read without
pickles.

config.json holds ``format`` (which policy class), ``format_version``, ``dirigent_version``, ``model`` (the
config dataclass), ``robot`` (name + action names, and the record of the robot's copy: ``bundle`` "robot",
``sha256``, ``files``), ``normalization`` (the limits used), optionally ``scheduler``, and ``weights`` (file
name, size in bytes, sha256), so a truncated or corrupt weights file is refused with an error naming it.
`load_pretrained` picks the policy class from ``format``.

robot/ is the copy of the robot the policy was made for (a `dirigent.robots.bundle` folder: spec, URDF,
meshes), so a checkpoint loads from its folder alone on any machine. Checkpoints written before it (the
shipped nicol-sim among them) have none and name a built-in robot, which they go on loading.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file
from torch import nn

from dirigent import __version__
from dirigent.utils.io import atomic_path, read_json, write_json_atomic

FORMAT_VERSION = 1
WEIGHTS_NAME = "model.safetensors"
CONFIG_NAME = "config.json"
ROBOT_DIR = "robot"
"""The copy of the robot next to config.json (a dirigent.robots.bundle folder)."""
TOP_LEVEL = {
    "format",
    "format_version",
    "dirigent_version",
    "model",
    "robot",
    "normalization",
    "scheduler",
    "weights",
}


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def save_checkpoint(
    directory: str | Path, module: nn.Module, meta: dict[str, Any], robot: Any = None
) -> Path:
    """Write `robot`'s copy to robot/ (when it is a `Robot`), `module`'s state dict to model.safetensors, then
    `meta` + the records of both to config.json (the commit: written last)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    meta = dict(meta)
    if getattr(robot, "spec", None) is not None:  # a stand-in robot with names only gets no copy
        from dirigent.robots.bundle import bundle_record, write_bundle

        write_bundle(robot, directory / ROBOT_DIR)
        meta["robot"] = {**meta["robot"], **bundle_record(directory / ROBOT_DIR, directory)}
    state = {k: v.detach().to("cpu").contiguous() for k, v in module.state_dict().items()}
    with atomic_path(directory / WEIGHTS_NAME) as tmp:
        save_file(state, str(tmp), metadata={"format": "pt", "dirigent": str(meta.get("format"))})
        digest, size = sha256(tmp), tmp.stat().st_size
    config = {
        "format_version": FORMAT_VERSION,
        "dirigent_version": __version__,
        **meta,
        "weights": {"file": WEIGHTS_NAME, "bytes": size, "sha256": digest},
    }
    write_json_atomic(directory / CONFIG_NAME, config)
    return directory


def read_meta(directory: str | Path, formats: tuple[str, ...] | None = None) -> tuple[Path, dict[str, Any]]:
    """(config.json path, its contents), checked: a policy format (one of `formats`), a known version, no
    unknown top-level fields."""
    config_path = Path(directory) / CONFIG_NAME
    if not config_path.is_file():
        raise FileNotFoundError(f"{config_path}: not found (expected a save_pretrained folder)")
    meta = read_json(config_path)
    if not isinstance(meta, dict):
        raise ValueError(f"{config_path}: not a JSON object")
    if formats is not None and meta.get("format") not in formats:
        raise ValueError(f"{config_path}: format {meta.get('format')!r} is not one of {list(formats)}")
    if int(meta.get("format_version", 0)) > FORMAT_VERSION:
        raise ValueError(
            f"{config_path}: format_version {meta['format_version']} is newer than this "
            f"dirigent supports ({FORMAT_VERSION})"
        )
    unknown = sorted(set(meta) - TOP_LEVEL)
    if unknown:
        raise ValueError(f"{config_path}: unknown top-level field(s) {unknown}")
    for key in ("model", "robot", "normalization"):
        if not isinstance(meta.get(key), dict):
            raise ValueError(f"{config_path}: missing or invalid {key!r}")
    return config_path, meta


def check_robot(config_path: Path, saved: dict[str, Any], robot: Any = None) -> Any:
    """The robot to use: `robot`, or the checkpoint's own: its copy in robot/ next to config.json (checked
    against the recorded sha256), else the built-in robot it names (`dirigent.robots.bundle.recorded_robot`);
    refuses a robot of another name or other action names, and a `robot` given whose bundle is not the
    checkpoint's copy (another sha256: other kinematics, limits or meshes under the same names)."""
    given = robot is not None
    if robot is None:
        from dirigent.robots.bundle import recorded_robot

        robot = recorded_robot(saved["name"], saved, Path(config_path).parent, str(config_path))
    names = list(saved.get("action_names", []))
    if robot.name != saved.get("name") or list(robot.action_names) != names:
        diff = ""
        for i, (a, b) in enumerate(zip(names, robot.action_names, strict=False)):
            if a != b:
                diff = f"; action {i} is {a!r} in the checkpoint, {b!r} in the robot"
                break
        raise ValueError(
            f"{config_path}: checkpoint is for robot {saved.get('name')!r} ({len(names)} actions), not for "
            f"robot {robot.name!r} ({len(robot.action_names)} actions{diff})"
        )
    # A stand-in robot with names only has nothing to compare; a checkpoint without a copy names a built-in.
    if given and saved.get("sha256") and getattr(robot, "spec", None) is not None:
        from dirigent.robots.bundle import check_same_copy

        check_same_copy(
            robot, saved, Path(config_path).parent / saved.get("bundle", ROBOT_DIR), str(config_path)
        )
    return robot


def checkpoint_robot(directory: str | Path) -> Any:
    """The robot of a checkpoint folder (or of an export folder, which keeps the checkpoint's config.json and
    robot/): what `from_pretrained` loads when given no robot."""
    config_path, meta = read_meta(directory)
    return check_robot(config_path, meta["robot"])


def load_weights(directory: str | Path, meta: dict[str, Any], module: nn.Module) -> None:
    """Verify model.safetensors (size, sha256, safetensors header, keys, shapes) and load it into `module`."""
    path = Path(directory) / WEIGHTS_NAME
    if not path.is_file():
        raise FileNotFoundError(f"{path}: not found")
    info = meta.get("weights") or {}
    size = path.stat().st_size
    if "bytes" in info and size != info["bytes"]:
        raise ValueError(
            f"{path}: truncated or corrupt weights file ({size} bytes, config.json says {info['bytes']})"
        )
    if "sha256" in info and sha256(path) != info["sha256"]:
        raise ValueError(f"{path}: corrupt weights file (sha256 differs from config.json)")
    try:
        state = load_file(str(path), device="cpu")
    except (SafetensorError, OSError, ValueError) as e:
        raise ValueError(f"{path}: cannot read safetensors file (truncated or corrupt?): {e}") from None
    expected = module.state_dict()
    missing, extra = sorted(set(expected) - set(state)), sorted(set(state) - set(expected))
    bad = [k for k in expected if k in state and state[k].shape != expected[k].shape]
    if missing or extra or bad:
        raise ValueError(
            f"{path}: weights do not match the config (missing {missing[:5]}, unexpected "
            f"{extra[:5]}, wrong shape {bad[:5]})"
        )
    module.load_state_dict(state)


# format name -> policy class. Each policy module registers its class when imported (`dirigent.models`
# imports both), so this module imports no policy: no import circle between them.
_FORMATS: dict[str, Any] = {}


def register_format(name: str, cls: Any) -> Any:
    """Make `load_pretrained` load checkpoints whose config.json says ``format: name`` with
    ``cls.from_pretrained``; returns `cls`. A name is registered once (another class for it is refused)."""
    if _FORMATS.get(name, cls) is not cls:
        raise ValueError(f"checkpoint format {name!r} is already registered for {_FORMATS[name].__name__}")
    _FORMATS[name] = cls
    return cls


def registered_formats() -> tuple[str, ...]:
    return tuple(sorted(_FORMATS))


def load_pretrained(
    directory: str | Path,
    robot: Any = None,
    device: torch.device | str | None = None,
    precision: str | None = None,
) -> Any:
    """Load any policy checkpoint (DIRIGENt or the baseline), by the ``format`` in its config.json."""
    _, meta = read_meta(directory, registered_formats())
    cls = _FORMATS[meta["format"]]
    return cls.from_pretrained(directory, robot=robot, device=device, precision=precision)
