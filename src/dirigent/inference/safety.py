"""`SafeCommand`: the last filter between a model's output and a real robot's joint controller.

Each call takes a raw command (e.g. an `Imitator` output) and returns one that is

1. finite: a command with any NaN/inf is replaced by the last safe command (held), and counted in `rejected`;
2. inside the joint limits (clamped);
3. optionally smoothed (exponential moving average, or the One-Euro filter of Casiez et al. 2012);
4. rate limited: no joint moves more than max_velocity * dt from the previous output;
5. clamped into the limits again (so float rounding can never leave them);
6. free of self-collision, given a `collision` checker (`SelfCollision`): a command whose arms would come too
   close to each other, the torso or the head is replaced by the farthest free point on the path from the
   last command towards it (the arms stop short instead of going through).

`command(x, hold="reason")` sends the last safe command again instead of x (nobody in view, an unfamiliar
scene): the robot holds still, and following resumes smoothly through the rate limit. `last_event` says what
happened to the latest command (None: followed as given).

Pass `initial` = the robot's measured joint positions so that the very first step is rate limited too;
without it the first valid command (clamped) becomes the start.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np

Smoothing = Literal["none", "ema", "one_euro"]


def _inward_float32(x: np.ndarray, up: bool) -> np.ndarray:
    """Nearest float32 values on the inside (>= x when `up`, else <= x)."""
    f = x.astype(np.float32)
    if up:
        f = np.where(f.astype(np.float64) < x, np.nextafter(f, np.float32(np.inf)), f)
    else:
        f = np.where(f.astype(np.float64) > x, np.nextafter(f, np.float32(-np.inf)), f)
    return f.astype(np.float64)


class SafeCommand:
    """Clamp, smooth and rate-limit joint commands; see the module docstring."""

    def __init__(
        self,
        low: np.ndarray | list[float],
        high: np.ndarray | list[float],
        max_velocity: float | np.ndarray | list[float],
        dt: float,
        smoothing: Smoothing = "none",
        ema_alpha: float = 0.5,
        min_cutoff: float = 1.0,
        beta: float = 0.0,
        d_cutoff: float = 1.0,
        initial: np.ndarray | list[float] | None = None,
        collision: Any = None,
    ):
        # Limits rounded inwards to float32, so the float32 outputs never lie outside the given limits.
        self.low = _inward_float32(np.asarray(low, dtype=np.float64).reshape(-1), up=True)
        self.high = _inward_float32(np.asarray(high, dtype=np.float64).reshape(-1), up=False)
        n = self.low.size
        if self.high.size != n or not (np.isfinite(self.low).all() and np.isfinite(self.high).all()):
            raise ValueError("low and high must be finite and of the same length")
        if (self.low > self.high).any():
            raise ValueError(f"low > high for joints {np.flatnonzero(self.low > self.high).tolist()}")
        vel = np.broadcast_to(np.asarray(max_velocity, dtype=np.float64), (n,)).copy()
        if not (np.isfinite(vel).all() and (vel > 0).all()):
            raise ValueError("max_velocity must be finite and > 0 (rad/s)")
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be > 0 seconds, got {dt}")
        if smoothing not in ("none", "ema", "one_euro"):
            raise ValueError(f"smoothing must be none, ema or one_euro, got {smoothing!r}")
        if not 0.0 < ema_alpha <= 1.0:
            raise ValueError(f"ema_alpha must be in (0, 1], got {ema_alpha}")
        if min(min_cutoff, d_cutoff) <= 0 or beta < 0:
            raise ValueError("min_cutoff and d_cutoff must be > 0 Hz and beta >= 0")
        self.max_step = vel * dt
        self.dt = float(dt)
        self.smoothing = smoothing
        self.ema_alpha = ema_alpha
        self.min_cutoff, self.beta, self.d_cutoff = min_cutoff, beta, d_cutoff
        self.collision = collision
        self._last: np.ndarray | None = None
        self._filtered: np.ndarray | None = None
        self.reset(initial)

    @property
    def last(self) -> np.ndarray | None:
        """The last safe command sent (float32), or None before the first."""
        return None if self._last is None else self._last.astype(np.float32)

    def reset(self, initial: np.ndarray | list[float] | None = None) -> None:
        """Forget the history (a new session); `initial` as in the constructor."""
        self._last = self._filtered = None
        self._dx = np.zeros(self.low.size)
        self.rejected = 0
        self.held = 0
        self.collisions = 0
        self.last_event: str | None = None
        if initial is not None:
            init = np.asarray(initial, dtype=np.float64).reshape(-1)
            if init.size != self.low.size or not np.isfinite(init).all():
                raise ValueError(f"initial must hold {self.low.size} finite values")
            self._last = np.clip(init, self.low, self.high)
            self._filtered = self._last.copy()
            if self.collision is not None and not self.collision.check(self._last).free[0]:
                raise ValueError("initial joint positions are in self-collision by the capsule model")

    def _alpha(self, cutoff: np.ndarray | float) -> np.ndarray | float:
        tau = 1.0 / (2.0 * math.pi * np.asarray(cutoff))
        return 1.0 / (1.0 + tau / self.dt)

    def _smooth(self, x: np.ndarray) -> np.ndarray:
        prev = self._filtered
        if prev is None or self.smoothing == "none":
            return x
        if self.smoothing == "ema":
            return self.ema_alpha * x + (1.0 - self.ema_alpha) * prev
        dx = (x - prev) / self.dt
        a_d = self._alpha(self.d_cutoff)
        self._dx = a_d * dx + (1.0 - a_d) * self._dx
        a = self._alpha(self.min_cutoff + self.beta * np.abs(self._dx))
        return a * x + (1.0 - a) * prev

    def __call__(self, command: np.ndarray | list[float], hold: str | None = None) -> np.ndarray:
        """A raw command [n] -> a safe command, float32 [n]; with `hold`, the last safe command again."""
        x = np.asarray(command, dtype=np.float64).reshape(-1)
        if x.size != self.low.size:
            raise ValueError(f"expected a command of {self.low.size} values, got {x.size}")
        self.last_event = None
        if hold is not None:
            self.held += 1
            self.last_event = f"held: {hold}"
            if self._last is None:
                raise ValueError(f"holding ({hold}) and no safe command to hold yet (pass `initial`)")
            return self._last.astype(np.float32)
        if not np.isfinite(x).all():
            self.rejected += 1
            self.last_event = "held: non-finite command"
            if self._last is None:
                raise ValueError("non-finite command and no safe command to hold yet (pass `initial`)")
            return self._last.astype(np.float32)
        x = np.clip(x, self.low, self.high)
        if self._last is None:
            out = self._collision_free(self.collision.home if self.collision is not None else x, x)
            self._last = out
            self._filtered = x.copy()
            return out.astype(np.float32)
        x = np.clip(self._smooth(x), self.low, self.high)
        self._filtered = x
        out = self._last + np.clip(x - self._last, -self.max_step, self.max_step)
        out = self._collision_free(self._last, np.clip(out, self.low, self.high))
        self._last = out
        return out.astype(np.float32)

    def _collision_free(self, start: np.ndarray, target: np.ndarray) -> np.ndarray:
        """`target`, or the farthest free point towards it from the free `start` (inside the limits)."""
        if self.collision is None:
            return target
        report = self.collision.check(target)
        if report.free[0]:
            return target
        self.collisions += 1
        point, fraction = self.collision.first_free(np.asarray(start, dtype=np.float64), target)
        point = np.clip(point.astype(np.float64), self.low, self.high)
        if not self.collision.check(point).free[0]:  # float32 rounding at a boundary: stay where we are
            point, fraction = np.asarray(start, dtype=np.float64), 0.0
        self.last_event = f"self-collision ({report.closest[0]}): stopped at {fraction:.2f} of the step"
        return point

    @classmethod
    def for_robot(cls, robot, max_velocity: float | np.ndarray, dt: float, **kw) -> SafeCommand:
        """A filter with the robot's float64 spec limits (rounded inwards to float32 by the filter); pass
        `collision=SelfCollision(robot)` for the self-collision check."""
        low = np.array([robot.spec.limits[a][0] for a in robot.action_names], dtype=np.float64)
        high = np.array([robot.spec.limits[a][1] for a in robot.action_names], dtype=np.float64)
        return cls(low, high, max_velocity, dt, **kw)
