"""Imitation from a stream of frames: a video file, a camera or a folder of images -> safe joint commands.

    from dirigent.inference import Imitator, SafeCommand
    from dirigent.inference.stream import open_source, imitate
    imitator = Imitator.from_pretrained("runs/r1")
    with open_source(video="demo.mp4") as source:
        safe = SafeCommand.for_robot(imitator.policy.robot, max_velocity=1.0, dt=1 / source.fps)
        for record in imitate(imitator, source, safe):
            send_to_robot(record.command)     # float32 [n], inside the joint limits

Sources yield RGB uint8 frames with their time stamps (seconds). A video file is read frame by frame (every
frame, on the video's clock); a camera is read live, and `imitate` takes the newest frame each time the model
is ready, so a model slower than the camera drops frames instead of falling behind. The rate limiter's `dt`
should be the command period: 1 / the video's frame rate, or the camera's (`--fps`).

Faults: an unreadable image of a folder is skipped and listed in `source.bad_frames` (`strict=True` makes it
an error); a camera that stops delivering yields gaps (`Frame.rgb` None) once a period while it retries for
`reconnect_s`, during which `imitate` holds the last command, and then ends (`source.lost`).
"""

from __future__ import annotations

import abc
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".webp")


class SourceError(ValueError):
    """A video, camera or frame folder that cannot be read; the message names it."""


@dataclass
class Frame:
    index: int
    """Position in the source (frames dropped by a live loop leave gaps)."""
    time_s: float
    """Time stamp: the video's clock for files and folders, seconds since the start for a camera."""
    rgb: np.ndarray | None
    """uint8 [H, W, 3]; None for a gap: a live source that delivered nothing this period."""
    note: str | None = None
    """Why a gap (the source's words)."""


class FrameSource(abc.ABC):
    """Base class: iterate for `Frame`s; `fps` is the nominal frame rate; `live` sources drop stale frames."""

    fps: float = 15.0
    live: bool = False
    name: str = ""
    frame_count: int = 0
    """Frames in a file or folder (0: unknown, e.g. a camera)."""
    bad_frames: list[dict[str, Any]]
    """Frames skipped because they could not be read: {"index", "name", "error"} each."""
    lost: bool = False
    """A live source that stopped delivering and did not come back within its retry time."""

    @abc.abstractmethod
    def __iter__(self) -> Iterator[Frame]: ...

    def close(self) -> None:  # noqa: B027 (nothing to release unless a source holds a device)
        return None

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class VideoSource(FrameSource):
    """A video file (anything OpenCV's FFmpeg backend decodes) or a camera (an index or a device path)."""

    def __init__(
        self,
        target: str | int,
        fps: float | None = None,
        live: bool | None = None,
        reconnect_s: float = 5.0,
    ):
        import cv2

        self._cv2 = cv2
        self._target = target
        self.bad_frames = []
        self.reconnect_s = float(reconnect_s)
        self.name = f"camera {target}" if isinstance(target, int) else str(target)
        if isinstance(target, str) and not target.startswith("/dev/") and not Path(target).is_file():
            raise SourceError(f"{target}: video file not found")
        is_camera = isinstance(target, int) or str(target).startswith("/dev/")
        self.cap = cv2.VideoCapture(target)
        if not self.cap.isOpened():
            kind = "camera" if is_camera else "video"
            raise SourceError(f"{self.name}: cannot open this {kind} (not a video OpenCV can decode?)")
        self.live = is_camera if live is None else live
        native = float(self.cap.get(cv2.CAP_PROP_FPS) or 0.0)
        self.fps = float(fps) if fps else (native if 0 < native < 1000 else 15.0)
        self.frame_count = int(self.cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0) if not self.live else 0

    def __iter__(self) -> Iterator[Frame]:
        start, index = time.monotonic(), 0
        lost_since: float | None = None
        reopened = 0.0
        while True:
            ok, bgr = self.cap.read()
            if ok and bgr is not None:
                lost_since = None
                rgb = self._cv2.cvtColor(bgr, self._cv2.COLOR_BGR2RGB)
                t = time.monotonic() - start if self.live else index / self.fps
                yield Frame(index, t, rgb)
                index += 1
                continue
            if not self.live:  # the end of the file
                if index == 0:
                    raise SourceError(f"{self.name}: no frame could be read")
                return
            # A camera that stopped delivering (unplugged, driver hiccup): a gap each period while retrying.
            now = time.monotonic()
            lost_since = now if lost_since is None else lost_since
            if now - lost_since > self.reconnect_s:
                self.lost = True
                return
            yield Frame(
                index,
                now - start,
                None,
                note=f"{self.name} delivered no frame for {now - lost_since:.1f} s "
                f"(retrying for {self.reconnect_s:g} s)",
            )
            time.sleep(1.0 / self.fps)
            if time.monotonic() - reopened >= 1.0:  # reopen at most once a second (it can be slow)
                reopened = time.monotonic()
                self.cap.release()
                self.cap = self._cv2.VideoCapture(self._target)

    def close(self) -> None:
        self.cap.release()


class FolderSource(FrameSource):
    """The images of a folder in name order, as frames at `fps`."""

    def __init__(self, folder: str | Path, fps: float = 15.0, strict: bool = False):
        self.folder = Path(folder)
        self.strict = strict
        self.bad_frames = []
        self.name = str(self.folder)
        if not self.folder.is_dir():
            raise SourceError(f"{self.folder}: frame folder not found")
        self.paths = sorted(p for p in self.folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.paths:
            raise SourceError(f"{self.folder}: no image files ({', '.join(IMAGE_SUFFIXES)}) in it")
        self.fps = float(fps)
        self.frame_count = len(self.paths)

    def __iter__(self) -> Iterator[Frame]:
        from PIL import Image, UnidentifiedImageError

        read = 0
        for i, path in enumerate(self.paths):
            try:
                with Image.open(path) as img:
                    rgb = np.asarray(img.convert("RGB"), dtype=np.uint8)
            except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as e:
                if self.strict:
                    raise SourceError(f"{path}: not a readable image ({e})") from None
                self.bad_frames.append({"index": i, "name": str(path), "error": str(e)})
                continue
            read += 1
            yield Frame(i, i / self.fps, rgb)
        if not read:
            raise SourceError(
                f"{self.folder}: none of its {len(self.paths)} images could be read "
                f"(first: {self.bad_frames[0]['name']}: {self.bad_frames[0]['error']})"
            )


def open_source(
    video: str | Path | None = None,
    camera: int | str | None = None,
    frames: str | Path | None = None,
    fps: float | None = None,
    strict: bool = False,
    reconnect_s: float = 5.0,
) -> FrameSource:
    """Exactly one of a video file, a camera (index or /dev path) or a folder of images; `strict`: an
    unreadable image of a folder is an error (else skipped); `reconnect_s`: how long a camera that stopped
    delivering is retried before the stream ends."""
    given = [x is not None for x in (video, camera, frames)]
    if sum(given) != 1:
        raise SourceError("give exactly one source: a video file, a camera or a frame folder")
    if video is not None:
        return VideoSource(str(video), fps=fps, live=False)
    if camera is not None:
        target: str | int = int(camera) if str(camera).isdigit() else str(camera)
        return VideoSource(target, fps=fps, live=True, reconnect_s=reconnect_s)
    return FolderSource(frames, fps=fps or 15.0, strict=strict)  # type: ignore[arg-type]


@dataclass
class Record:
    frame: int
    time_s: float
    latency_ms: float
    """Model time for this frame (image resize + network + denormalise)."""
    raw: np.ndarray
    """The imitator's output, float32 [n] (inside the limits, not rate limited)."""
    command: np.ndarray | None
    """The safe command, float32 [n]: finite, inside the limits, rate limited, free of self-collision; None
    while holding before any command was sent (nothing to hold yet)."""
    dropped: int = 0
    """Frames of a live source skipped before this one because the model was busy."""
    state: str = "following"
    """following, holding (the last command again) or waiting (holding, no command sent yet)."""
    event: str | None = None
    """What the safety layer did to this command (held and why, stopped short of a self-collision)."""
    signals: dict[str, float] = field(default_factory=dict)
    """The hold monitor's measurements (familiarity distance, arm spread in metres)."""
    rgb: np.ndarray | None = None
    """The input frame, with `keep_frames` (for the side-by-side video)."""
    gap: bool = False
    """No frame: the live source delivered nothing this period and the last command was held."""


LATENCY_WINDOW = 100_000
"""Per-frame latencies a stream keeps for its median / p95 (about an hour at 30 frames/s)."""


@dataclass
class StreamStats:
    frames: int = 0
    dropped: int = 0
    latencies_ms: deque[float] = field(default_factory=lambda: deque(maxlen=LATENCY_WINDOW))
    """The newest LATENCY_WINDOW per-frame latencies (bounded: a stream may run for days)."""
    latency_max_ms: float = float("nan")
    """The largest latency of the whole stream."""
    wall_s: float = 0.0
    held: int = 0
    gaps: int = 0
    """Periods a live source delivered nothing (the last command held; not counted in `frames`)."""

    def add_latency(self, ms: float) -> None:
        self.latencies_ms.append(ms)
        self.latency_max_ms = ms if not self.latency_max_ms >= ms else self.latency_max_ms

    def summary(self) -> dict[str, float | int]:
        """Median and p95 over the newest LATENCY_WINDOW frames, the maximum over all of them."""
        lat = np.asarray(self.latencies_ms or [float("nan")])
        return {
            "frames": self.frames,
            "dropped": self.dropped,
            "held": self.held,
            "source_gaps": self.gaps,
            "latency_ms_median": float(np.median(lat)),
            "latency_ms_p95": float(np.percentile(lat, 95)),
            "latency_ms_max": float(self.latency_max_ms),
            "frames_per_s": self.frames / self.wall_s if self.wall_s > 0 else 0.0,
        }


STALE_FRAMES = 4
"""At most this many buffered frames are skipped in a row (OpenCV's capture buffer holds a few)."""


def _latest(frames: Iterator[Frame], period_s: float) -> Iterator[tuple[Frame, int]]:
    """For live sources: skip frames that were buffered while the consumer was busy (their time is past)."""
    ready = time.monotonic()
    dropped = 0
    for frame in frames:
        # A read that returns sooner than half a period after the consumer got ready came from the buffer.
        now = time.monotonic()
        stale = now - ready < 0.5 * period_s and dropped < STALE_FRAMES and frame.index > 0
        if stale and frame.rgb is not None:
            dropped += 1
            continue
        yield frame, dropped
        dropped = 0
        ready = time.monotonic()


def imitate(
    imitator: Any,
    source: FrameSource,
    safe: Any,
    max_frames: int | None = None,
    stats: StreamStats | None = None,
    monitor: Any = None,
    samples: int = 1,
    robot: Any = None,
    keep_frames: bool = False,
) -> Iterator[Record]:
    """One `Record` per processed frame; `stats` (if given) collects frames, drops and latencies.

    With a `monitor` (`HoldMonitor`) each frame's familiarity (and, with `samples` > 1, the arms' spread over
    that many starting noises; needs `robot` for the FK) decides whether the robot follows or holds."""
    from dirigent.inference.confidence import arm_spread, pool_features

    stats = stats if stats is not None else StreamStats()
    live = source.live
    frames = _latest(iter(source), 1.0 / source.fps) if live else ((f, 0) for f in source)
    t0 = time.monotonic()
    last_raw: np.ndarray | None = None
    for frame, dropped in frames:
        if max_frames is not None and stats.frames >= max_frames:
            break
        if frame.rgb is None:  # a gap of a live source: hold the last command (nothing before the first)
            stats.gaps += 1
            stats.dropped += dropped
            if last_raw is None:
                continue
            reason = frame.note or f"{source.name}: no frame"
            command = None if safe.last is None else safe(last_raw, hold=reason)
            state = "waiting" if command is None else "holding"
            event = f"waiting: {reason}" if command is None else safe.last_event
            stats.wall_s = time.monotonic() - t0
            yield Record(frame.index, frame.time_s, 0.0, last_raw, command, dropped, state, event, gap=True)
            continue
        t = time.perf_counter()
        reason, signals = None, {}
        if monitor is None and samples <= 1:
            raw = imitator(frame.rgb)
        else:
            feats: list = []
            qs = imitator.sample(frame.rgb, max(samples, 1), features=feats)
            raw = qs[0]
            spread = arm_spread(robot, qs) if samples > 1 and robot is not None else None
            if monitor is not None:
                pooled = pool_features(feats) if monitor.familiarity is not None else None
                reason, signals = monitor(pooled, spread)
            elif spread is not None:
                signals = {"spread_m": float(np.max(spread))}
        latency = 1000 * (time.perf_counter() - t)
        state = "following" if reason is None else "holding"
        if reason is not None and safe.last is None:
            command, state, event = None, "waiting", f"waiting: {reason}"
        else:
            command = safe(raw, hold=reason)
            event = safe.last_event
        stats.frames += 1
        stats.dropped += dropped
        stats.held += state != "following"
        stats.add_latency(latency)
        stats.wall_s = time.monotonic() - t0
        rgb = frame.rgb if keep_frames else None
        last_raw = raw
        yield Record(frame.index, frame.time_s, latency, raw, command, dropped, state, event, signals, rgb)
