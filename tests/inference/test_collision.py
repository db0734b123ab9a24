"""Self-collision: the capsule model, and that no command `SafeCommand` emits collides (random commands)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dirigent.inference.collision import SelfCollision, segment_distance
from dirigent.inference.safety import SafeCommand


@pytest.fixture(scope="module")
def checker(nicol):
    return SelfCollision(nicol)


def test_segment_distance_cases():
    t = lambda *v: torch.tensor(v, dtype=torch.float32)  # noqa: E731
    # parallel, offset 1; crossing at right angles 2 apart; collinear gap; a point against a segment
    cases = [
        (t(0, 0, 0), t(1, 0, 0), t(0, 1, 0), t(1, 1, 0), 1.0),
        (t(-1, 0, 0), t(1, 0, 0), t(0, -1, 2), t(0, 1, 2), 2.0),
        (t(0, 0, 0), t(1, 0, 0), t(3, 0, 0), t(4, 0, 0), 2.0),
        (t(0, 0, 0), t(0, 0, 0), t(-1, 1, 0), t(1, 1, 0), 1.0),
        (t(0, 0, 0), t(2, 2, 0), t(0, 2, 0), t(2, 0, 0), 0.0),
    ]
    for p1, q1, p2, q2, want in cases:
        assert float(segment_distance(p1, q1, p2, q2)) == pytest.approx(want, abs=1e-6)
    # against a dense sampling of both segments
    rng = np.random.default_rng(0)
    for _ in range(50):
        a, b, c, d = (torch.from_numpy(rng.normal(size=3).astype(np.float32)) for _ in range(4))
        s = torch.linspace(0, 1, 401)[:, None]
        dense = torch.cdist(a + s * (b - a), c + s * (d - c)).min()
        assert float(segment_distance(a, b, c, d)) <= float(dense) + 1e-6
        assert float(segment_distance(a, b, c, d)) == pytest.approx(float(dense), abs=5e-3)


def test_hands_together_collide(checker, nicol):
    """Of random commands, the one whose two hands come closest (by FK) collides, between the arms."""
    assert checker.free(checker.home)
    rng = np.random.default_rng(0)
    low, high = (t.numpy() for t in nicol.limits)
    q = rng.uniform(low, high, (4000, len(low))).astype(np.float32)
    poses = nicol.link_poses(torch.from_numpy(q), ["l_palm", "r_palm"])
    gap = (poses["l_palm"][:, :3, 3] - poses["r_palm"][:, :3, 3]).norm(dim=-1).numpy()
    k = int(np.argmin(gap))
    assert gap[k] < 0.05
    rep = checker.check(q[k])
    assert not rep.free[0] and rep.clearance[0] < 0
    a, b = rep.closest[0].split("|")
    assert {a[:2], b[:2]} == {"l_", "r_"}, rep.closest


def test_recorded_motion_is_free(checker, nicol, tmp_path, monkeypatch):
    """The simulator's robot demonstrations never touch themselves: the model flags none of their frames."""
    from dirigent.data import load_meta
    from dirigent.sim.recorder import RecordSettings, record

    monkeypatch.setenv("DIRIGENT_PROGRESS", "0")
    settings = RecordSettings(participants=2, recordings=1, seconds=4.0, seed=5, resolution=32)
    record(tmp_path / "sim", settings, robot=nicol, progress_bar=False)
    actions = load_meta(tmp_path / "sim").read_column("action")
    rep = checker.check(actions)
    assert rep.free.all() and rep.clearance.min() > 0.03, (rep.clearance.min(), rep.closest[0])


@pytest.mark.parametrize("seed", range(6))
def test_no_emitted_command_collides(checker, nicol, seed):
    rng = np.random.default_rng(seed)
    low, high = (t.numpy() for t in nicol.limits)
    safe = SafeCommand.for_robot(
        nicol,
        max_velocity=rng.uniform(0.5, 6.0),
        dt=1 / 15,
        collision=checker,
        smoothing=["none", "ema", "one_euro"][seed % 3],
    )
    emitted, stopped = [], 0
    target = rng.uniform(low, high)
    for k in range(150):
        if k % 10 == 0:
            target = rng.uniform(low, high)  # a new random prediction, often through the body
        raw = target + rng.normal(0, 0.05, target.shape)
        if k % 37 == 36:
            raw[3] = np.nan
        out = safe(raw)
        stopped += safe.last_event is not None and safe.last_event.startswith("self-collision")
        emitted.append(out)
    emitted = np.stack(emitted)
    assert checker.check(emitted).free.all()
    assert (emitted >= low).all() and (emitted <= high).all()
    steps = np.abs(np.diff(emitted.astype(np.float64), axis=0))
    assert (steps <= safe.max_step[None] + 1e-6).all()
    assert safe.collisions == stopped and safe.rejected == 4


def test_colliding_target_stops_short(checker, nicol):
    rng = np.random.default_rng(3)
    low, high = (t.numpy() for t in nicol.limits)
    q = next(x for x in rng.uniform(low, high, (200, len(low))) if not checker.free(x))
    safe = SafeCommand.for_robot(nicol, max_velocity=100.0, dt=1.0, collision=checker, initial=checker.home)
    out = safe(q)
    assert checker.free(out) and safe.collisions == 1 and "self-collision" in safe.last_event
    assert 0 < np.abs(out - checker.home).max() < np.abs(q - checker.home).max()  # moved, but stopped short
    held = safe(q, hold="nobody in view")
    np.testing.assert_array_equal(held, out)
    assert safe.held == 1 and safe.last_event == "held: nobody in view"


def test_hold_before_any_command_needs_initial(nicol):
    safe = SafeCommand.for_robot(nicol, max_velocity=1.0, dt=0.1)
    with pytest.raises(ValueError, match="no safe command to hold yet"):
        safe(np.zeros(26), hold="empty scene")


def test_unknown_robot():
    class Fake:
        name = "marvin"

    with pytest.raises(ValueError, match="no self-collision model for robot 'marvin'"):
        SelfCollision(Fake())
