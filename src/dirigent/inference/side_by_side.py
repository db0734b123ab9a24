"""What the robot is about to do, beside what it sees: the input frame | NICOL rendered in the commanded pose
(the raw prediction as a translucent ghost), with frame number, latency and state written on it.

`SideBySideWriter` appends one picture per processed frame to an MP4 (OpenCV); `side_by_side` makes one
picture (what `dirigent predict --render` writes for single images).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from dirigent.robots.render import RobotRenderer

GREEN, AMBER, GREY = (40, 170, 60), (230, 150, 20), (120, 120, 120)


def _label(img: np.ndarray, lines: list[tuple[str, tuple[int, int, int]]]) -> None:
    """Text lines at the top left, on a dark band so they read on any background."""
    if not lines:
        return
    font, scale = cv2.FONT_HERSHEY_SIMPLEX, 0.4
    width = max(cv2.getTextSize(text, font, scale, 1)[0][0] for text, _ in lines) + 10
    band = img[: 15 * len(lines) + 6, :width]
    band[:] = (band * 0.35).astype(np.uint8)
    for k, (text, color) in enumerate(lines):
        cv2.putText(img, text, (5, 15 + 15 * k), font, scale, color, 1, cv2.LINE_AA)


def side_by_side(
    frame: np.ndarray,
    robot_view: np.ndarray,
    lines: list[tuple[str, tuple[int, int, int]]] = (),
) -> np.ndarray:
    """RGB uint8 [S, W + S, 3]: the frame scaled to the robot view's height S, then the robot view."""
    s = robot_view.shape[0]
    h, w = frame.shape[:2]
    size = (max(1, round(w * s / h)), s)
    left = cv2.resize(np.ascontiguousarray(frame), size, interpolation=cv2.INTER_AREA)
    out = np.concatenate([left, robot_view], axis=1)
    _label(out, list(lines))
    return out


def state_lines(rec: Any) -> list[tuple[str, tuple[int, int, int]]]:
    """Frame, latency and state of a stream `Record` as coloured text lines."""
    color = {"following": GREEN, "holding": AMBER}.get(rec.state, GREY)
    lines = [(f"frame {rec.frame}   {rec.latency_ms:.1f} ms", (255, 255, 255)), (rec.state.upper(), color)]
    if rec.event:
        lines.append((rec.event[:60], color))
    return lines


class SideBySideWriter:
    """MP4 of side-by-side pictures, one per `add(record)`; the video's size comes from the first frame."""

    def __init__(self, path: str | Path, robot: Any, fps: float, size: int = 240) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.renderer = RobotRenderer(robot, size)
        self.fps = float(fps)
        self.frames = 0
        self._writer: cv2.VideoWriter | None = None
        self._tmp = self.path.with_name(f".{self.path.stem}.tmp.mp4")

    def add(self, rec: Any) -> None:
        if rec.rgb is None:
            raise ValueError("the record has no frame (run the stream with keep_frames=True)")
        shown = rec.command if rec.command is not None else rec.raw
        view = self.renderer.render(shown, ghost=rec.raw)
        picture = side_by_side(rec.rgb, view, state_lines(rec))
        if self._writer is None:
            h, w = picture.shape[:2]
            self._writer = cv2.VideoWriter(str(self._tmp), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, (w, h))
            if not self._writer.isOpened():
                raise ValueError(f"{self.path}: OpenCV cannot write MP4 here")
        self._writer.write(cv2.cvtColor(picture, cv2.COLOR_RGB2BGR))
        self.frames += 1

    def close(self) -> None:
        """Finish the file (renamed into place only when complete)."""
        if self._writer is not None:
            self._writer.release()
            self._writer = None
            self._tmp.replace(self.path)
        self.renderer.close()


class BackgroundSideBySideWriter:
    """`SideBySideWriter` in a thread of its own, so that rendering and encoding overlap the next frame's
    prediction instead of adding to it. `live=True`: `add` never waits; a picture that finds the queue full
    is left out of the video (counted in `dropped`), never a command. Offline (`live=False`) `add` waits for
    room, so the video has every frame. The renderer's GL context is made in the worker thread."""

    def __init__(
        self,
        path: str | Path,
        robot: Any,
        fps: float,
        size: int = 240,
        live: bool = False,
        queue_size: int = 4,
    ) -> None:
        import queue
        import threading

        self.path, self.live, self.dropped = Path(path), bool(live), 0
        self._queue: queue.Queue = queue.Queue(maxsize=queue_size)
        self._error: BaseException | None = None
        self._writer: SideBySideWriter | None = None
        self._ready = threading.Event()
        self._thread = threading.Thread(
            target=self._work, args=(robot, float(fps), size), name="side-by-side", daemon=True
        )
        self._thread.start()
        self._ready.wait()
        self._raise()

    @property
    def frames(self) -> int:
        return 0 if self._writer is None else self._writer.frames

    def _work(self, robot: Any, fps: float, size: int) -> None:
        try:
            self._writer = SideBySideWriter(self.path, robot, fps=fps, size=size)
        except BaseException as e:  # reported by the constructor
            self._error = e
            return
        finally:
            self._ready.set()
        try:
            while (rec := self._queue.get()) is not None:
                if self._error is None:
                    self._writer.add(rec)
        except BaseException as e:  # reported at the next add or at close
            self._error = e
            while self._queue.get() is not None:  # let add() and close() go on
                pass
        finally:
            try:
                self._writer.close()  # in this thread: the GL context is this thread's
            except BaseException as e:
                self._error = self._error or e

    def _raise(self) -> None:
        if self._error is not None:
            raise self._error

    def add(self, rec: Any) -> None:
        import queue

        self._raise()
        if rec.rgb is None:
            raise ValueError("the record has no frame (run the stream with keep_frames=True)")
        if not self.live:
            self._queue.put(rec)
            return
        try:
            self._queue.put_nowait(rec)
        except queue.Full:
            self.dropped += 1

    def close(self) -> None:
        """Wait for the pictures already queued, then finish the file."""
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()
        self._raise()
