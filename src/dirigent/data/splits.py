"""Train/test splits over global frame indices.

Spec strings:
  random            seeded 90:10 over frames (the paper's "random 90:10")
  random:0.8        seeded, train fraction 0.8
  person=<id>       leave that participant out (test = all their frames)
  fold=<k>          leave-one-participant-out fold k (0-based) of the participants in natural order
                    ("p2" before "p10"); `all_folds(meta)` lists them
  task=<name>[,..]  hold the named task(s) out
  train-task=<name>[,..]  train on the named task(s) only; test = every other task's frames (the paper's
                    EMIL cross-task test: train on one task, test on each of the others)
  A+B               combine: test = the union of both test sets, e.g. `person=p7+random` holds out an
                    unseen participant and 10% of the other participants' frames
"""

from __future__ import annotations

import numpy as np

from dirigent.data.errors import DatasetError
from dirigent.data.meta import DatasetMeta

DEFAULT_TRAIN_FRACTION = 0.9
SPEC_HELP = (
    "use random, random:<train fraction>, person=<id>, fold=<k>, task=<name>[,<name>...] or"
    " train-task=<name>[,<name>...], or several joined with '+'"
)


def all_folds(meta: DatasetMeta) -> list[str]:
    """The leave-one-participant-out fold specs: ["fold=0", ..., "fold=P-1"]."""
    return [f"fold={k}" for k in range(len(meta.participants))]


def fold_participant(meta: DatasetMeta, k: int) -> str:
    people = meta.participants
    if not 0 <= k < len(people):
        raise DatasetError(
            f"fold={k}: the dataset has {len(people)} participants, folds are 0..{len(people) - 1}"
        )
    return people[k]


def make_split(meta: DatasetMeta, spec: str, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(train_indices, test_indices): sorted int64 global frame indices, disjoint, covering the dataset."""
    spec = spec.strip()
    if "+" in spec:
        train = np.ones(meta.n_frames, dtype=bool)
        for part in spec.split("+"):
            part_train, _ = make_split(meta, part, seed=seed)
            keep = np.zeros(meta.n_frames, dtype=bool)
            keep[part_train] = True
            train &= keep
        if not train.any():
            raise DatasetError(f"split {spec!r}: leaves no training frames")
        return np.flatnonzero(train).astype(np.int64), np.flatnonzero(~train).astype(np.int64)
    n = meta.n_frames
    kind, sep, arg = spec.partition("=") if "=" in spec else spec.partition(":")
    kind = kind.strip()
    arg = arg.strip()
    if kind == "random":
        frac = DEFAULT_TRAIN_FRACTION
        if sep:
            try:
                frac = float(arg)
            except ValueError:
                raise DatasetError(f"split {spec!r}: train fraction {arg!r} is not a number") from None
        if not 0.0 < frac < 1.0:
            raise DatasetError(f"split {spec!r}: train fraction must be between 0 and 1, got {frac}")
        if n < 2:
            raise DatasetError(f"split {spec!r}: need at least 2 frames, the dataset has {n}")
        perm = np.random.default_rng(seed).permutation(n)
        n_train = min(max(int(round(frac * n)), 1), n - 1)
        return np.sort(perm[:n_train]).astype(np.int64), np.sort(perm[n_train:]).astype(np.int64)
    if sep != "=" or not arg:
        raise DatasetError(f"unknown split {spec!r}: {SPEC_HELP}")
    if kind == "person":
        people = meta.participants
        if arg not in people:
            raise DatasetError(f"split {spec!r}: unknown participant {arg!r}; participants are {people}")
        test = meta.frame_participant == arg
    elif kind == "fold":
        try:
            k = int(arg)
        except ValueError:
            raise DatasetError(f"split {spec!r}: fold must be an integer, got {arg!r}") from None
        test = meta.frame_participant == fold_participant(meta, k)
    elif kind in ("task", "train-task"):
        names = [t.strip() for t in arg.split(",") if t.strip()]
        known = sorted(set(meta.frame_task.tolist()))
        unknown = [t for t in names if t not in known]
        if unknown:
            raise DatasetError(f"split {spec!r}: unknown task(s) {unknown}; tasks are {known}")
        test = np.isin(meta.frame_task, names)
        if kind == "train-task":
            test = ~test
            if not test.any():
                raise DatasetError(f"split {spec!r}: no other task to test on (tasks are {known})")
    else:
        raise DatasetError(f"unknown split {spec!r}: {SPEC_HELP}")
    train_idx = np.flatnonzero(~test).astype(np.int64)
    test_idx = np.flatnonzero(test).astype(np.int64)
    if len(train_idx) == 0:
        raise DatasetError(f"split {spec!r}: leaves no training frames (it holds out the whole dataset)")
    return train_idx, test_idx
