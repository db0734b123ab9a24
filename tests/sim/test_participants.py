import dataclasses

import numpy as np
import pytest

from dirigent.sim.participants import (
    MATERIALS,
    default_participant_paths,
    load_participant,
    load_participants,
    save_participant,
)


def test_ten_small_default_participants():
    paths = default_participant_paths()
    assert len(paths) == 10
    sizes = [p.stat().st_size for p in paths]
    assert max(sizes) < 400_000
    assert sum(sizes) < 5_000_000


def test_participants_differ_in_body_colours_and_stance():
    people = load_participants()
    heights = [p.height for p in people]
    assert min(heights) > 1.45 and max(heights) < 2.0
    assert max(heights) - min(heights) > 0.12
    skin = np.array([p.colors[MATERIALS.index("skin")] for p in people])
    shirt = np.array([p.colors[MATERIALS.index("shirt")] for p in people])
    assert skin.mean(1).max() - skin.mean(1).min() > 0.3
    assert len({tuple(np.round(s, 2)) for s in shirt}) == 10
    assert len({p.body["sleeve"] for p in people}) >= 3
    assert len({p.body["hair_style"] for p in people}) >= 3
    assert len({(round(p.stance["distance"], 3), round(p.stance["lateral"], 3)) for p in people}) == 10
    lags = [p.traits.lag for p in people]
    assert max(lags) - min(lags) > 0.1


def test_roundtrip_and_errors(tmp_path, people):
    p = people[0]
    path = save_participant(p, tmp_path / "a.npz")
    q = load_participant(path)
    np.testing.assert_allclose(q.vertices, p.vertices, atol=2e-3)
    np.testing.assert_array_equal(q.faces, p.faces)
    assert q.traits == p.traits and q.stance == p.stance
    bad = dataclasses.replace(p, joints=p.joints[:1])
    save_participant(bad, tmp_path / "bad.npz")
    with pytest.raises(ValueError, match="bad.npz.*joints"):
        load_participant(tmp_path / "bad.npz")
    with pytest.raises(FileNotFoundError, match="missing.npz"):
        load_participant(tmp_path / "missing.npz")


def test_more_participants_than_files_get_new_names_and_stances():
    people = load_participants(None, 12)
    assert len({p.name for p in people}) == 12
    assert people[10].stance != people[0].stance


def test_participants_with_v1_traits_are_refused(tmp_path, people):
    from dirigent.sim.participants import check_traits, load_participant, save_participant

    path = save_participant(dataclasses.replace(people[0], traits_version=1), tmp_path / "old.npz")
    old = load_participant(path)
    assert old.traits_version == 1
    with pytest.raises(ValueError, match="simulator v1"):
        check_traits([people[1], old])
    check_traits(people)  # the shipped ones are current
