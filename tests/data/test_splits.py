"""Splits: no frame, participant or task leaks; seeded; clear errors."""

from __future__ import annotations

import numpy as np
import pytest

from dirigent.data import DatasetError, all_folds, load_meta, make_split


@pytest.fixture
def meta(dataset):
    return load_meta(dataset[0])


def _partition(meta, train, test):
    assert train.dtype == np.int64 and test.dtype == np.int64
    assert len(np.intersect1d(train, test)) == 0
    np.testing.assert_array_equal(np.sort(np.concatenate([train, test])), np.arange(meta.n_frames))


def test_random(meta):
    train, test = make_split(meta, "random")
    _partition(meta, train, test)
    assert len(test) == 2 and len(train) == 17  # round(0.9 * 19)
    again = make_split(meta, "random", seed=0)
    np.testing.assert_array_equal(again[0], train)
    other = make_split(meta, "random", seed=1)
    assert not np.array_equal(other[1], test)
    train8, test8 = make_split(meta, "random:0.8")
    _partition(meta, train8, test8)
    assert len(train8) == 15


def test_person_and_folds(meta):
    train, test = make_split(meta, "person=p2")
    _partition(meta, train, test)
    assert set(meta.frame_participant[test]) == {"p2"}
    assert "p2" not in set(meta.frame_participant[train])
    assert all_folds(meta) == ["fold=0", "fold=1", "fold=2"]
    seen = []
    for spec in all_folds(meta):
        train, test = make_split(meta, spec)
        _partition(meta, train, test)
        held = set(meta.frame_participant[test])
        assert len(held) == 1 and not held & set(meta.frame_participant[train])
        seen += held
    assert seen == ["p1", "p2", "p10"]  # natural order: fold 2 is the last participant


def test_task(meta):
    train, test = make_split(meta, "task=wave")
    _partition(meta, train, test)
    assert set(meta.frame_task[test]) == {"wave"} and set(meta.frame_task[train]) == {"diri"}
    with pytest.raises(DatasetError, match="leaves no training frames"):
        make_split(meta, "task=diri,wave")


@pytest.mark.parametrize(
    "spec, match",
    [
        ("person=p7", r"unknown participant 'p7'; participants are \['p1', 'p2', 'p10'\]"),
        ("fold=3", r"3 participants, folds are 0..2"),
        ("fold=x", "fold must be an integer"),
        ("task=jump", r"unknown task\(s\) \['jump'\]; tasks are \['diri', 'wave'\]"),
        ("random:1.5", "between 0 and 1"),
        ("random:abc", "not a number"),
        ("shuffle", "unknown split 'shuffle'"),
        ("person=", "unknown split"),
    ],
)
def test_bad_specs(meta, spec, match):
    with pytest.raises(DatasetError, match=match):
        make_split(meta, spec)


def test_combined_person_and_random(meta):
    train, test = make_split(meta, "person=p2+random:0.5", seed=3)
    _partition(meta, train, test)
    assert "p2" not in set(meta.frame_participant[train])
    p2 = np.flatnonzero(meta.frame_participant == "p2")
    assert set(p2) <= set(test.tolist())
    others_test = np.setdiff1d(test, p2)
    assert len(others_test) > 0  # held-out frames of seen participants too
    _, random_test = make_split(meta, "random:0.5", seed=3)
    np.testing.assert_array_equal(others_test, np.setdiff1d(random_test, p2))
