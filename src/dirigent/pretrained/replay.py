"""Replay bodies: some of a pretrained model's own simulated people, kept beside its weights, so a fine-tune
can rehearse what it learned (`dirigent train --replay`) instead of forgetting it.

A model folder may hold `replay/`: `replay.json` (the `dirigent sim record` flags of the pretraining
protocol and each body's sha256) and `bodies/*.npz`. `dirigent pretrain` writes it; `dirigent demo` records
those bodies anew with that protocol (seconds: bodies are 184 kB each, a recording is regenerated, not
shipped) and mixes the frames into its fine-tune. Measured on a 2-core Zen 3 (benchmarks/finetune.py,
docs/pretrained.md): rehearsal plus WiSE-FT keeps new people's accuracy that a plain fine-tune loses.
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path
from typing import Any

from dirigent.utils.io import read_json, write_json_atomic

REPLAY_DIR = "replay"
REPLAY_FILE = "replay.json"
REPLAY_BODIES = 20
"""Bodies a packaged model keeps for replay (20 x 184 kB; 20 x 20 s gives about 5,900 frames)."""


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def write_replay(model_dir: Path, bodies: list[Path], record_flags: list[str]) -> Path:
    """Copy `bodies` into MODEL/replay/bodies and write replay.json with the `sim record` flags (without
    --out, --participants-dir and --participants) that recorded them for pretraining."""
    bodies = sorted(bodies)
    banned = {"--out", "--participants-dir", "--participants"} & set(record_flags)
    if banned:
        raise ValueError(f"record_flags must not set {sorted(banned)}: write_replay sets them")
    dest = Path(model_dir) / REPLAY_DIR
    shutil.rmtree(dest, ignore_errors=True)
    (dest / "bodies").mkdir(parents=True)
    for body in bodies:
        shutil.copy2(body, dest / "bodies" / body.name)
    write_json_atomic(dest / REPLAY_FILE, {
        "record_flags": list(record_flags),
        "bodies": {b.name: _sha256(b) for b in bodies},
    })  # fmt: skip
    return dest


def replay_source(model_dir: str | Path) -> dict[str, Any] | None:
    """{bodies: folder, names, record_flags} of a model folder's replay bodies, checked against their
    sha256; None when it has none."""
    root = Path(model_dir) / REPLAY_DIR
    if not (root / REPLAY_FILE).is_file():
        return None
    meta = read_json(root / REPLAY_FILE)
    for name, digest in meta["bodies"].items():
        path = root / "bodies" / name
        if not path.is_file():
            raise FileNotFoundError(f"{root / REPLAY_FILE} lists {name}, which is missing from {path.parent}")
        if _sha256(path) != digest:
            raise ValueError(f"{path}: sha256 differs from {root / REPLAY_FILE}'s (a damaged copy)")
    return {"bodies": root / "bodies", "names": sorted(meta["bodies"]), "record_flags": meta["record_flags"]}


def replay_record_argv(source: dict[str, Any], out: Path, robot: str | None = None) -> list[str]:
    """The `dirigent sim record` line that records the replay bodies into `out`; `robot` (the fine-tune's
    own robot, which must be the model's byte for byte) replaces the pretraining's --robot, a path that
    need not exist where the model is used."""
    flags = list(source["record_flags"])
    if robot is not None:
        kept: list[str] = []
        for i, a in enumerate(flags):  # drop `--robot X` and `--robot=X`
            if not (a == "--robot" or a.startswith("--robot=") or (i and flags[i - 1] == "--robot")):
                kept.append(a)
        flags = kept + (["--robot", str(robot)] if str(robot) != "nicol" else [])
    return ["sim", "record", "--out", str(out), "--participants", str(len(source["names"])),
            *flags, "--participants-dir", str(source["bodies"])]  # fmt: skip
