"""The dataset: LeRobotDataset v3.0 layout on disk, writer, reader, training cache, splits, sync, importer.

    DIR/meta/info.json                      lerobot's fields only: fps, robot_type, features, totals, paths
    DIR/meta/dirigent.json                  the dataset's own: camera, image key and storage, participants,
                                            the record (sha256) of the robot's copy
    DIR/meta/robot/                         the robot's copy: robot.yaml, URDF, meshes (dataset_robot(DIR))
    DIR/meta/stats.json                     min/max/mean/std/count per feature, the camera's per channel
    DIR/meta/tasks.parquet                  task_index, task (pandas index: task, as lerobot reads it)
    DIR/meta/episodes/chunk-000/file-000.parquet   one row per episode (the commit point of each episode)
    DIR/data/chunk-CCC/file-FFF.parquet     frame rows of episode C*1000+F, each with its JPEG/PNG bytes
    DIR/cache/images_<S>px_<fingerprint>.npy   decoded uint8 frames at training resolution (DiriDataset)

Frames are embedded as lerobot embeds `dtype: "image"` features, so `LeRobotDataset(..., root=DIR)` loads
a dataset from any working directory (benchmarks/lerobot_interop.py proves it with lerobot 0.4.4);
datasets written with frames as files under images/ are converted by `dirigent data upgrade DIR`.

    with DatasetWriter(DIR, "nicol", fps=30) as w:          # one writer per dataset (file lock)
        if not w.has_episode("p01_run1"):
            import_recording(w, frames, frame_times, joint_times, joint_values, joint_names,
                             "p01", "p01_run1", "diri", tolerance=0.05)
    meta = load_meta(DIR); train, test = make_split(meta, "fold=9")
    ds = DiriDataset(DIR, train, image_size=64, past_frames=0)

Names are imported lazily so that recorders do not pay for torch and CLIs stay fast.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "DatasetError": "dirigent.data.errors",
    "DatasetWriter": "dirigent.data.writer",
    "DatasetMeta": "dirigent.data.meta",
    "load_meta": "dirigent.data.meta",
    "dataset_robot": "dirigent.data.meta",
    "DiriDataset": "dirigent.data.reader",
    "make_split": "dirigent.data.splits",
    "all_folds": "dirigent.data.splits",
    "SyncResult": "dirigent.data.sync",
    "synchronize": "dirigent.data.sync",
    "ImportReport": "dirigent.data.importer",
    "import_recording": "dirigent.data.importer",
    "check_dataset": "dirigent.data.check",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'dirigent.data' has no attribute {name!r}")
