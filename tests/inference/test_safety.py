"""SafeCommand: outputs always inside the limits and rate limited, whatever comes in."""

from __future__ import annotations

import numpy as np
import pytest

from dirigent.inference import SafeCommand

LOW = np.array([-1.0, 0.0, -np.pi, 2.5])
HIGH = np.array([1.0, 2.5, np.pi, 2.5 + 1e-9])


def _adversarial(rng: np.random.Generator, n: int) -> np.ndarray:
    x = rng.normal(0, 5, n)
    kind = rng.integers(0, 6)
    if kind == 0:
        x[rng.integers(0, n)] = np.nan
    elif kind == 1:
        x[rng.integers(0, n)] = rng.choice([np.inf, -np.inf])
    elif kind == 2:
        x *= 1e30
    return x


@pytest.mark.parametrize("smoothing", ["none", "ema", "one_euro"])
def test_always_inside_limits_and_rate_limited(smoothing):
    rng = np.random.default_rng(0)
    f = SafeCommand(
        LOW,
        HIGH,
        max_velocity=[1.0, 2.0, 3.0, 1.0],
        dt=0.1,
        smoothing=smoothing,
        beta=0.5,
        initial=[0.0, 1.0, 0.0, 2.5],
    )
    prev = f.last.astype(np.float64)
    step = np.array([0.1, 0.2, 0.3, 0.1])
    for _ in range(2000):
        raw = _adversarial(rng, 4)
        out = f(raw)
        assert out.dtype == np.float32 and out.shape == (4,)
        assert np.isfinite(out).all()
        assert (out >= LOW).all() and (out <= HIGH).all()
        assert (np.abs(out.astype(np.float64) - prev) <= step + 1e-6).all()
        if not np.isfinite(raw).all():
            assert np.array_equal(out, prev.astype(np.float32))  # held
        prev = out.astype(np.float64)
    assert f.rejected > 0


def test_reaches_a_target_at_the_velocity_limit():
    f = SafeCommand([-1, -1], [1, 1], max_velocity=0.5, dt=0.2, initial=[0, 0])
    outs = [f([1.0, -0.05]) for _ in range(12)]
    assert np.allclose(outs[0], [0.1, -0.05]) and np.allclose(outs[-1], [1.0, -0.05])
    assert np.allclose(f([5.0, -5.0]), [1.0, -0.15])  # clamped target, rate limited approach
    f.reset(initial=[-1.0, 1.0])
    assert np.allclose(f([1.0, 1.0]), [-0.9, 1.0]) and f.rejected == 0


def test_smoothing_filters_jitter():
    rng = np.random.default_rng(1)
    noisy = 0.3 + rng.normal(0, 0.05, (300, 1))
    for smoothing in ("ema", "one_euro"):
        f = SafeCommand(
            [-1],
            [1],
            max_velocity=100.0,
            dt=0.02,
            smoothing=smoothing,
            ema_alpha=0.2,
            min_cutoff=1.0,
            initial=[0.3],
        )
        out = np.array([f(x) for x in noisy])
        assert out[50:].std() < 0.5 * noisy[50:].std()
        assert abs(out[50:].mean() - 0.3) < 0.02


def test_nan_first_command_without_initial_is_refused_and_bad_arguments():
    f = SafeCommand([-1], [1], max_velocity=1.0, dt=0.1)
    with pytest.raises(ValueError, match="no safe command"):
        f([np.nan])
    assert np.allclose(f([3.0]), [1.0])  # the first valid command is clamped and becomes the start
    with pytest.raises(ValueError, match="2 values"):
        SafeCommand([0, 0], [1, 1], 1.0, 0.1)([0.5])
    with pytest.raises(ValueError, match="max_velocity"):
        SafeCommand([0], [1], 0.0, 0.1)
    with pytest.raises(ValueError, match="low > high"):
        SafeCommand([1], [0], 1.0, 0.1)
    with pytest.raises(ValueError, match="dt"):
        SafeCommand([0], [1], 1.0, float("nan"))


def test_for_robot_uses_the_robot_limits(nicol):
    f = SafeCommand.for_robot(nicol, max_velocity=1.0, dt=0.05)
    low, high = (x.numpy() for x in nicol.limits)
    out = f(np.full(26, 100.0))
    assert np.array_equal(out, high.astype(np.float32))  # the first command is clamped, no initial state
