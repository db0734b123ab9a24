"""Graceful stops: SIGINT / SIGTERM set a flag, the loop finishes its step, writes checkpoints/last and exits.

Under torchrun every rank checks the flag after every step, and the ranks all-reduce it (max), so all of them
stop after the same step even when only some received the signal. With one process the check is a plain read.
"""

from __future__ import annotations

import os
import signal
import threading
from types import FrameType
from typing import Any

import torch

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
# Stop codes exchanged between ranks (max wins): 0 = go on, TIME_UP = time budget spent, else a signal number.
TIME_UP = 1


def exit_code(signum: int) -> int:
    """The shell convention for "killed by signal N": 128 + N (130 for SIGINT, 143 for SIGTERM)."""
    return 128 + signum


class GracefulStop:
    """Context manager that turns SIGINT / SIGTERM into `self.signum` instead of killing the process.

    A second SIGINT while the first is being handled aborts at once (KeyboardInterrupt, no checkpoint), as
    users expect from pressing Ctrl-C twice. Outside the main thread (where Python cannot set handlers) it
    does nothing and `signum` stays 0.
    """

    def __init__(self, verbose: bool = True):
        self.signum = 0
        self.verbose = verbose
        self._previous: dict[int, Any] = {}

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.signum == signal.SIGINT and signum == signal.SIGINT:
            raise KeyboardInterrupt
        if self.signum == 0:
            self.signum = signum
            if self.verbose:  # os.write: print() is not reentrant, and this may run in the middle of one
                name = signal.Signals(signum).name
                os.write(
                    2,
                    f"\n{name}: finishing the current step, then writing checkpoints/last "
                    f"(Ctrl-C again aborts without saving)\n".encode(),
                )

    def __enter__(self) -> GracefulStop:
        if threading.current_thread() is threading.main_thread():
            for s in STOP_SIGNALS:
                self._previous[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        self._previous.clear()


def agreed_stop(local: int, accelerator: Any) -> int:
    """The stop code all ranks agree on: the local one with one process, the maximum over ranks otherwise.

    Every rank must call this at the same points (after every step), like any collective.
    """
    if accelerator.num_processes == 1:
        return local
    t = torch.tensor([local], dtype=torch.int64, device=accelerator.device)
    torch.distributed.all_reduce(t, op=torch.distributed.ReduceOp.MAX)
    return int(t.item())


def ignore_stop_signals_in_worker(worker_id: int) -> None:
    """DataLoader `worker_init_fn`: a terminal's Ctrl-C reaches the whole process group, and a worker that
    died of it would make the main process fail while it finishes its step; the main process stops them."""
    for s in STOP_SIGNALS:
        signal.signal(s, signal.SIG_IGN)
