"""The fair retargeting's data and report pieces: BlazePose per episode, cached (the dataset is left as it
is), the arrays `dirigent.inference.retarget_fit` fits and scores, and the demo report's row with its
per-axis verdict (`dirigent demo`; `benchmarks/retarget_fair.py` uses the same detections)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dirigent.inference.retarget_fit import FIT_VERSION, fit_retarget, score_fair


def detect_episodes(
    meta: Any,
    episodes: list[int],
    cache: Path,
    detector: Any = None,
    size: int = 128,
    progress_bar: bool = True,
) -> dict[int, dict[str, np.ndarray]]:
    """BlazePose's keypoints and world landmarks of whole episodes, each cached in CACHE/episode_NNNNNN.npz
    (resumable: a cached episode is read back; the dataset is left as it is). `detector`: frames [N, H, W, 3]
    -> (keypoints, world) [N, 17, 3] each (default: `dirigent.data.detect_poses.blazepose()`, made on the
    first episode that needs it). Returns episode -> {keypoints, world, found}."""
    from dirigent.utils.io import atomic_path
    from dirigent.utils.progress import progress

    cache.mkdir(parents=True, exist_ok=True)
    lengths = {int(ep["episode_index"]): int(ep["length"]) for ep in meta.episodes}
    todo = [e for e in episodes if not (cache / f"episode_{e:06d}.npz").exists()]
    bar = progress(total=sum(lengths[e] for e in todo), unit="frame", desc="detect poses (retarget)",
                   **({} if progress_bar else {"disable": True}))  # fmt: skip
    out = {}
    for e in episodes:
        path = cache / f"episode_{e:06d}.npz"
        if not path.exists():
            if detector is None:
                from dirigent.data.detect_poses import blazepose

                detector = blazepose()
            start = int(meta.episodes[e]["dataset_from_index"])
            frames = np.stack([meta.image(start + i, size) for i in range(lengths[e])])
            kp, world = detector(frames)
            with atomic_path(path) as tmp, open(tmp, "wb") as f:
                np.savez(f, keypoints=kp.astype(np.float32), world=world.astype(np.float32), size=size)
            bar.update(lengths[e])
        with np.load(path) as z:
            kp, world = z["keypoints"], z["world"]
        if len(kp) != lengths[e]:
            raise ValueError(f"{path}: {len(kp)} frames cached, the episode has {lengths[e]}: delete {cache}")
        found = (kp[:, :, 2].max(axis=1) > 0) & np.any(world.reshape(len(world), -1) != 0, axis=1)
        out[e] = {"keypoints": kp, "world": world, "found": found}
    bar.close()
    return out


def episodes_data(meta: Any, episodes: list[int], poses: dict[int, dict[str, np.ndarray]]) -> dict[str, Any]:
    """The arrays `fit_retarget` / `score_fair` take, for whole episodes (their detections from `poses`)."""
    import torch

    from dirigent.data.meta import dataset_robot

    robot = dataset_robot(meta)
    frames = np.concatenate([np.flatnonzero(meta.frame_episode == e) for e in episodes])
    actions = meta.read_column("action").astype(np.float32)[frames]
    with torch.no_grad():
        ee = robot.forward_kinematics(torch.from_numpy(actions)).position.numpy().astype(np.float64)
    return {
        "robot": robot,
        "world": np.concatenate([poses[e]["world"] for e in episodes]),
        "found": np.concatenate([poses[e]["found"] for e in episodes]),
        "actions": actions,
        "ee": ee,
        "episode": meta.frame_episode[frames],
        "person": meta.frame_participant[frames],
        "frames": frames,
    }


def first_recordings(meta: Any, people: list[str], per_person: int | None = 1) -> list[int]:
    """The first `per_person` episodes of each of `people` (None: all of theirs), in episode order."""
    out: list[int] = []
    for p in people:
        eps = sorted({int(e) for e in meta.frame_episode[meta.frame_participant == p]})
        out += eps if per_person is None else eps[:per_person]
    return sorted(out)


DEMO_LABEL = "retarget (fair, fitted on the {} training people)"
_WORDS = ["zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten"]


def demo_groups(out: Path, data: Path, meta: Any, unseen: str, mode: str = "auto") -> dict[str, Any]:
    """The demo report's fair-retargeting row for the unseen person: fitted on the first recording of each
    training person (their robot poses known), scored on every frame of the unseen person, BlazePose at
    128 px (detections cached in OUT/retarget/poses/, the row in OUT/retarget/row.json). `mode` auto: only
    when the detector's environment exists (`dirigent data detect-poses --setup`); on: required; off: none."""
    import time

    from dirigent.data.detect_poses import DEFAULT_ENV, env_python
    from dirigent.utils.io import read_json, write_json_atomic

    if mode == "off" or (mode == "auto" and not env_python(DEFAULT_ENV).exists()):
        if mode == "auto":
            print(f"demo: no {DEFAULT_ENV} (`dirigent data detect-poses --setup`): no retargeting row")
        return {}
    train_people = [p for p in meta.participants if p != unseen]
    fit_eps = first_recordings(meta, train_people)
    test_eps = first_recordings(meta, [unseen], None)
    key = {
        "episodes": [fit_eps, test_eps],
        "n_frames": int(meta.n_frames),
        "size": 128,
        "version": FIT_VERSION,
    }
    row_path = out / "retarget" / "row.json"
    if row_path.exists() and read_json(row_path).get("key") == key:
        return read_json(row_path)["groups"]
    t0 = time.time()
    poses = detect_episodes(meta, fit_eps + test_eps, out / "retarget" / "poses")
    t_detect = time.time() - t0
    tr = episodes_data(meta, fit_eps, poses)
    fit = fit_retarget(tr["robot"], tr["world"], tr["found"], tr["ee"], tr["episode"], tr["person"], meta.fps)
    fit.save(out / "retarget" / "fit.json")
    te = episodes_data(meta, test_eps, poses)
    m = score_fair(te["robot"], fit, te["world"], te["found"], te["actions"], te["episode"], te["person"],
                   meta.fps)  # fmt: skip
    group = {k: m[k] for k in ("n_frames", "joint_mse", "cartesian_mse", "axis_error_m")}
    n = len(train_people)
    groups = {f"{DEMO_LABEL.format(_WORDS[n] if n < len(_WORDS) else n)}: unseen person ({unseen})": group}
    write_json_atomic(row_path, {"key": key, "groups": groups, "detect_seconds": round(t_detect, 1),
                                 "fit": fit.to_dict()})  # fmt: skip
    return groups


def per_axis_verdict(groups: dict[str, Any], a: tuple[str, str], b: tuple[str, str]) -> str:
    """'A vs B, unseen person: x (depth) 58 vs 73 mm: A; ...' for two rows of the demo's table, each given as
    (key prefix, short name); empty when either is missing."""
    ga = next((v for k, v in groups.items() if k.startswith(a[0]) and v), None)
    gb = next((v for k, v in groups.items() if k.startswith(b[0]) and v), None)
    if ga is None or gb is None:
        return ""
    parts = []
    for axis, name in (("x", "x (depth)"), ("y", "y (lateral)"), ("z", "z (height)")):
        va, vb = 1000 * ga["axis_error_m"][axis], 1000 * gb["axis_error_m"][axis]
        parts.append(f"{name} {va:.0f} vs {vb:.0f} mm: {a[1] if va < vb else b[1]} better")
    return f"{a[1]} vs {b[1]}: " + "; ".join(parts) + "."


def demo_verdicts(groups: dict[str, Any], unseen: str) -> list[str]:
    """Per axis, the demo's model (fine-tuned, and as shipped) against the fair retargeting on the unseen
    person: the sentences the report prints."""
    fair = ("retarget (fair, fitted on", "fair retargeting")
    return [
        v
        for v in (
            per_axis_verdict(groups, ("ours: unseen person", "ours"), fair),
            per_axis_verdict(groups, ("pretrained, zero-shot: unseen person", "pretrained zero-shot"), fair),
        )
        if v
    ]
