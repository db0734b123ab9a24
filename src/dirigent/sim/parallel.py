"""The recordings `record` writes, simulated in this process or also in worker processes (`workers`).

Each recording depends on (seed, person, recording) alone (its plan, random streams and renderer are its
own), so any process can simulate and render it: the dataset does not depend on the worker count. With
`workers` = N, this process simulates every N-th recording itself (it has everything imported, so it renders
while the others start, ~6 s on a 2-core Zen 3) and N - 1 worker processes take the rest round-robin, sending
the frames back in chunks through bounded queues; this process hands them to the writer in dataset order (the
writer's JPEG encoding stays here).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import queue
import time
import traceback
from collections.abc import Iterator
from typing import Any

import numpy as np

Key = tuple[int, int]
"""(participant, recording)."""

CHUNK = 16
"""Frames per message from a worker."""
QUEUE_BYTES = 256 * 2**20
"""Frames a worker may have waiting, in bytes (at least 6 chunks): a whole recording at 256 px, so that a
worker renders its next recording while this process renders its own."""
NOT_STARTED, STARTED, TAKEN = 0, 1, 2
"""The states of a worker's recording (`_in_workers`)."""
STEAL = True
"""This process takes a worker's recording that the worker has not started when it is to be written (off only
in a test that makes the workers do their share)."""
AUTO_MIN_FRAMES = 1500
"""`workers=None` uses workers from this many frames on (a worker takes about 6 s to start)."""


def auto_workers(jobs: int, frames: int) -> int:
    """The worker count `record` uses by default: one per idle CPU, at most one per recording; 1 (in this
    process) for small runs or where fewer than two CPUs are idle. Measured on 2 busy cores (load ~10):
    2 workers were slower than 1: they only contend with the other processes (benchmarks/sim_fps.py)."""
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    idle = cpus - os.getloadavg()[0] if hasattr(os, "getloadavg") else float(cpus)
    n = min(cpus, jobs, int(idle + 0.5))
    if n < 2 or frames < AUTO_MIN_FRAMES:
        return 1
    return n


def recordings(
    robot, settings, people, todo: list[Key], plans: dict, ref, camera_pose, timer, bar, workers: int
) -> Iterator[tuple[Key, Any, Iterator[np.ndarray]]]:
    """(key, SimRecording, its frames) for every key of `todo`, in order. A recording's frames must be
    consumed before the next item is asked for. With workers > 1, the stages' seconds are those of the
    workers (summed, so they exceed the wall time) and "wait" is the time this process waited for frames."""
    if workers <= 1 or len(todo) <= 1:
        yield from _in_process(robot, settings, people, todo, plans, ref, camera_pose, timer, bar)
    else:
        yield from _in_workers(robot, settings, people, todo, plans, ref, camera_pose, timer, bar, workers)


def _in_process(robot, settings, people, todo, plans, ref, camera_pose, timer, bar):
    from .demonstration import solve_demonstrations

    for i, person in enumerate(people):
        mine = [r for (pi, r) in todo if pi == i]
        if not mine:
            continue
        with timer("ik"):
            # Only the plans to record: each solution depends on its own plan alone (see
            # solve_demonstrations), so a shard or a resumed run solves what it needs.
            solved = solve_demonstrations(robot, [plans[(i, r)] for r in mine])
            demos = dict(zip(mine, solved, strict=True))
        for r in mine:
            yield (i, r), *_here(robot, settings, person, demos[r], i, r, ref, camera_pose, timer, bar)


def _here(robot, settings, person, demo, i, r, ref, camera_pose, timer, bar):
    """(SimRecording, its frames) of recording (i, r), simulated and rendered in this process."""
    from .recording import render_frames, simulate_recording

    rec, renderer = simulate_recording(robot, person, demo, settings, i, r, ref, camera_pose, timer)
    return rec, render_frames(rec, renderer, timer, bar)


@contextlib.contextmanager
def _single_threaded() -> Iterator[None]:
    """Spawned workers inherit os.environ: one BLAS / OpenMP / llvmpipe thread each, as the processes already
    fill the CPUs (extra threads only contend with them)."""
    names = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "LP_NUM_THREADS")
    saved = {n: os.environ.get(n) for n in names}
    for n in names:
        os.environ.setdefault(n, "1")
    try:
        yield
    finally:
        for n, v in saved.items():
            if v is None:
                os.environ.pop(n, None)
            else:
                os.environ[n] = v


def _in_workers(robot, settings, people, todo, plans, ref, camera_pose, timer, bar, workers):
    import torch

    # This process simulates too: one thread per process fills the CPUs (llvmpipe's count holds where this
    # process had no GL context yet).
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with _single_threaded():
            yield from _shared(robot, settings, people, todo, plans, ref, camera_pose, timer, bar, workers)
    finally:
        torch.set_num_threads(threads)


def _shared(robot, settings, people, todo, plans, ref, camera_pose, timer, bar, workers):
    from .arm_ik import warm_up
    from .demonstration import solve_demonstrations

    warm_up()  # the workers then load the compiled IK from numba's cache
    ctx = mp.get_context("spawn")  # fork would copy this process's GL and torch thread state
    n = min(workers, len(todo))
    chunk_bytes = CHUNK * settings.resolution**2 * 3
    queues = [ctx.Queue(maxsize=max(6, QUEUE_BYTES // chunk_bytes)) for _ in range(n - 1)]
    # Recording j belongs to worker j % n - 1 (j % n == 0: to this process), but a worker that has not started
    # it when its turn to be written comes (as while the workers start up) loses it to this process.
    state = ctx.Array("b", len(todo))  # NOT_STARTED, STARTED (by its worker) or TAKEN (by this process)
    procs = []
    for w in range(n - 1):
        jobs = list(range(w + 1, len(todo), n))
        args = (robot, settings, people, todo, jobs, plans, ref, camera_pose, queues[w], state)
        p = ctx.Process(target=_work, args=args, daemon=True, name=f"sim-record-{w}")
        p.start()
        procs.append(p)
    try:
        for j, key in enumerate(todo):
            with state.get_lock():
                mine = j % n == 0 or (STEAL and state[j] == NOT_STARTED)
                if mine:
                    state[j] = TAKEN
            if mine:
                i, r = key
                with timer("ik"):
                    demo = solve_demonstrations(robot, [plans[key]])[0]
                yield key, *_here(robot, settings, people[i], demo, i, r, ref, camera_pose, timer, bar)
                continue
            q, proc = queues[j % n - 1], procs[j % n - 1]
            kind, payload = _get(q, proc, timer)
            assert kind == "rec" and payload[0] == j, (kind, j)
            done: dict[str, Any] = {}
            frames = _frames(q, proc, timer, bar, done)
            yield key, payload[1], frames
            for _ in frames:  # a consumer that stopped early: drain up to this recording's end
                pass
            # Added only now, so that `record` does not count the workers' concurrent seconds as its own.
            for stage, sec in done["stages"].items():
                timer.add(stage, sec)
    finally:
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(timeout=10)
        for q in queues:
            q.cancel_join_thread()
            q.close()


def _frames(q, proc, timer, bar, done: dict) -> Iterator[np.ndarray]:
    while True:
        kind, payload = _get(q, proc, timer)
        if kind == "done":
            done["stages"] = payload
            return
        assert kind == "frames", kind
        for img in payload:
            if bar is not None:
                bar.update(1)
            yield img


def _get(q, proc, timer) -> tuple[str, Any]:
    """The next message of a worker; its exception re-raised here; a worker that died is an error."""
    t0 = time.perf_counter()
    try:
        while True:
            try:
                kind, payload = q.get(timeout=1.0)
                break
            except queue.Empty:
                if not proc.is_alive():
                    raise RuntimeError(
                        f"sim record: worker {proc.name} died (exit code {proc.exitcode})"
                    ) from None
    finally:
        timer.add("wait", time.perf_counter() - t0)
    if kind == "error":
        exc, tb = payload
        if isinstance(exc, BaseException):
            raise exc from RuntimeError(f"in worker {proc.name}:\n{tb}")
        raise RuntimeError(f"sim record: worker {proc.name} failed:\n{tb}")
    return kind, payload


def _work(robot, settings, people, todo, jobs, plans, ref, camera_pose, out, state) -> None:
    """Worker process: simulate and render the recordings `jobs` (indices into `todo`) that the parent has not
    taken, in order, sending each (its index and SimRecording), its frames and its stages."""
    import torch

    from .demonstration import solve_demonstrations
    from .recording import StageTimer, render_frames, simulate_recording

    torch.set_num_threads(1)
    try:
        for j in jobs:
            with state.get_lock():
                if state[j] == TAKEN:
                    continue
                state[j] = STARTED
            i, r = todo[j]
            timer = StageTimer()
            with timer("ik"):
                demo = solve_demonstrations(robot, [plans[(i, r)]])[0]
            rec, renderer = simulate_recording(
                robot, people[i], demo, settings, i, r, ref, camera_pose, timer
            )
            out.put(("rec", (j, rec)))
            chunk: list[np.ndarray] = []
            for img in render_frames(rec, renderer, timer):
                chunk.append(img)
                if len(chunk) == CHUNK:
                    out.put(("frames", np.stack(chunk)))
                    chunk = []
            if chunk:
                out.put(("frames", np.stack(chunk)))
            out.put(("done", dict(timer.seconds)))
    except BaseException as e:  # noqa: BLE001  (handed to the parent, which raises it)
        tb = traceback.format_exc()
        try:
            out.put(("error", (e, tb)))
        except Exception:  # noqa: BLE001  (an exception that does not pickle)
            out.put(("error", (None, tb)))
        raise SystemExit(1) from None
