"""Models shipped inside the package, loaded by name: nothing is downloaded.

    Imitator.from_pretrained("nicol-sim")         # or any run folder; "g1-sim" for Unitree's G1
    dirigent imitate --run nicol-sim ...          # eval --run, demo --init-from, train --init-from too

A shipped model is a small run folder (``train_config.json``, ``checkpoints/last/pretrained_model/`` with
config.json + model.safetensors, ``confidence/`` for the hold, and a model card ``README.md`` whose front
matter names the weights' sha256). `resolve_run` turns a name into that folder after checking the sha256 of
the weights against both the model card and config.json, so a damaged install is refused, naming the file.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent
NAMES: dict[str, str] = {"nicol-sim": "nicol-sim", "g1-sim": "g1-sim"}
"""Shipped name -> folder under dirigent/pretrained/."""
CARD = "README.md"
POLICY = Path("checkpoints") / "last" / "pretrained_model"

_verified: set[Path] = set()


def card_metadata(card: Path) -> dict:
    """The YAML front matter of a model card (between the leading '---' lines)."""
    text = card.read_text()
    m = re.match(r"^---\r?\n(.*?)\r?\n---\r?\n", text, flags=re.S)
    if not m:
        raise ValueError(f"{card}: no YAML front matter (a model card starts with '---')")
    try:
        meta = yaml.safe_load(m.group(1))
    except yaml.YAMLError as e:
        raise ValueError(f"{card}: bad front matter: {e}") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{card}: front matter is not a mapping")
    return meta


def verify(folder: Path) -> Path:
    """Check a shipped model folder: weights present, sha256 as the model card and config.json say."""
    from dirigent.models.checkpoint import CONFIG_NAME, WEIGHTS_NAME, sha256
    from dirigent.utils.io import read_json

    folder = folder.resolve()
    if folder in _verified:
        return folder
    weights, config, card = folder / POLICY / WEIGHTS_NAME, folder / POLICY / CONFIG_NAME, folder / CARD
    for path in (weights, config, card):
        if not path.is_file():
            raise FileNotFoundError(f"{path}: missing from the shipped model (reinstall dirigent)")
    expected = card_metadata(card).get("weights_sha256")
    if not expected:
        raise ValueError(f"{card}: the front matter has no weights_sha256")
    actual = sha256(weights)
    if actual != expected:
        raise ValueError(f"{weights}: sha256 {actual[:12]}... differs from {card}'s {expected[:12]}...")
    saved = read_json(config).get("weights", {}).get("sha256")
    if saved != actual:
        raise ValueError(f"{weights}: sha256 differs from {config}'s record")
    _verified.add(folder)
    return folder


def weights_sha256(run: str | os.PathLike) -> str:
    """The sha256 of the weights `Imitator.from_pretrained(run)` loads (a run, checkpoint or shipped name):
    what caches of a model's scores are keyed on."""
    from dirigent.models.checkpoint import WEIGHTS_NAME, sha256

    folder = resolve_run(run)
    for candidate in (folder / POLICY, folder / "pretrained_model", folder):  # as Imitator looks
        if (candidate / WEIGHTS_NAME).is_file():
            return sha256(candidate / WEIGHTS_NAME)
    raise FileNotFoundError(f"{folder}: no {WEIGHTS_NAME} in it, in pretrained_model/ or in {POLICY}/")


def is_name(path: str | os.PathLike) -> bool:
    """A shipped model's name (and no file or folder of that name here)."""
    return str(path) in NAMES and not Path(path).exists()


def resolve_run(path: str | os.PathLike) -> Path:
    """A run folder for `path`: the path itself, or the verified folder of a shipped model's name."""
    if is_name(path):
        return verify(ROOT / NAMES[str(path)])
    return Path(path)


def name_of(path: str | os.PathLike) -> str | None:
    """The shipped name a resolved folder belongs to (None for user runs)."""
    resolved = Path(path).resolve()
    for name, sub in NAMES.items():
        if resolved == (ROOT / sub).resolve():
            return name
    return None


def _robot_record(run: str | os.PathLike) -> tuple[Path, dict]:
    """(the pretrained_model folder, its config.json's robot record) of a run, checkpoint or shipped model."""
    from dirigent.utils.io import read_json

    folder = resolve_run(run)
    for candidate in (folder / POLICY, folder / "pretrained_model", folder):
        if (candidate / "config.json").is_file():
            return candidate, read_json(candidate / "config.json")["robot"]
    raise FileNotFoundError(f"{folder}: no config.json in it, in pretrained_model/ or in {POLICY}/")


def robot_sha(run: str | os.PathLike) -> str:
    """The content hash of the robot a run, checkpoint or shipped model was trained for (its config.json's
    robot record; a built-in robot recorded by name is that robot as installed)."""
    from dirigent.robots import BUILTIN
    from dirigent.robots.bundle import builtin_sha

    where, record = _robot_record(run)
    if record.get("sha256"):
        return record["sha256"]
    if record.get("name") in BUILTIN:
        return builtin_sha(record["name"])
    raise ValueError(
        f"{where / 'config.json'}: its robot {record.get('name')!r} is neither built in nor copied"
    )


NUMBER = re.compile(rb"(?<![\w.])[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?(?![\w.])")
FLOAT_TOLERANCE = 1e-9
"""How far apart, relatively (1e-12 absolute near zero), two decimal numbers of a robot's text files may be
and the robots still count as one: a fresh `dirigent robots import` on another CPU kind may differ from the
shipped copy in the last digits. Integers, and numbers inside names or versions, must be equal as text."""


def _close(x: bytes, y: bytes) -> bool:
    if x == y:
        return True
    if not any(c in x + y for c in b".eE"):  # integers: counts, indices
        return False
    return math.isclose(float(x), float(y), rel_tol=FLOAT_TOLERANCE, abs_tol=1e-12)  # abs: computed zeros


def _same_file(path: str, a: bytes, b: bytes) -> bool:
    """Equal bytes, or (spec, URDF, collision model) equal text whose decimal numbers are `_close`."""
    if a == b:
        return True
    text = Path(path).suffix.lower() in (".yaml", ".yml", ".json", ".urdf")
    if not text or NUMBER.split(a) != NUMBER.split(b):
        return False
    pairs = zip(NUMBER.findall(a), NUMBER.findall(b), strict=True)  # as many: the rest of the text is equal
    return all(_close(x, y) for x, y in pairs)


def robot_copy(run: str | os.PathLike) -> Path | None:
    """The robot folder that travels with a run, checkpoint or shipped model (None for a built-in robot
    recorded by name)."""
    where, record = _robot_record(run)
    if not (record.get("bundle") and record.get("sha256")):
        return None
    return where / record["bundle"]


def _differing(files: dict[str, bytes], copy: Path) -> list[str]:
    """The files in which a robot's bundle (`files`) and the robot folder `copy` differ (`_same_file`)."""
    from dirigent.robots.bundle import folder_files

    theirs = folder_files(copy)
    return sorted(set(files) ^ set(theirs)) or [
        k for k in sorted(files) if not _same_file(k, files[k], theirs[k])
    ]


def _match(run: str | os.PathLike, files: dict[str, bytes]) -> str | None:
    from dirigent.robots.bundle import content_sha

    if robot_sha(run) == content_sha(files):
        return "same"
    copy = robot_copy(run)
    return "close" if copy is not None and not _differing(files, copy) else None


def robot_match(run: str | os.PathLike, robot: str | os.PathLike) -> str | None:
    """How the robot a run, checkpoint or shipped model was trained for compares with `robot` (a built-in
    name, spec file or robot folder): "same" (byte for byte), "close" (file for file, every number within
    FLOAT_TOLERANCE: a fresh `dirigent robots import` of the same URDF with the same choices on another
    CPU), else None. A checkpoint accepts only "same": record a "close" robot's data with its
    `robot_copy(run)`."""
    from dirigent.robots.bundle import bundle_files

    return _match(run, bundle_files(robot))


def for_robot(robot: str | os.PathLike) -> str | None:
    """The name of the shipped model pretrained for `robot` (`robot_match` "same" or "close"), None when no
    shipped model is."""
    from dirigent.robots.bundle import bundle_files

    files = bundle_files(robot)
    for name, sub in NAMES.items():  # unverified folders: resolve_run checks the weights on use
        if _match(ROOT / sub, files):
            return name
    return None


def why_not(robot: str | os.PathLike) -> str | None:
    """For a robot no shipped model matches: which shipped model has a robot of that name, and the first of
    its files that differs (None when none has that name)."""
    from dirigent.robots import load_robot
    from dirigent.robots.bundle import bundle_files

    name, files = load_robot(robot).name, bundle_files(robot)
    for model, sub in NAMES.items():
        copy = robot_copy(ROOT / sub)
        if copy is not None and load_robot(copy).name == name:
            return f"{model}'s robot {name!r} ({copy}) differs in {_differing(files, copy)[0]}"
    return None
