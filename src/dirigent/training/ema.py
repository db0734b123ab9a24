"""Weight averages for evaluation and the saved model: an exponential moving average (`EMA`) and WiSE-FT's
mix of fine-tuned and initial weights (`WiseFT`).

The EMA's decay ramps up as min(decay, (1 + n) / (10 + n)) after n updates (as in timm's and diffusers'
EMA), so a short run is not dominated by its random initial weights. `swapped(module)` puts the averaged
weights into the module for a `with` block (validation, saving) and restores the trained ones after it.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

import torch
from torch import nn


class EMA:
    def __init__(self, module: nn.Module, decay: float, updates: int = 0):
        if not 0.0 < decay < 1.0:
            raise ValueError(f"EMA decay must be in (0, 1), got {decay}")
        self.decay, self.updates = decay, updates
        self.shadow = [p.detach().clone().float() for p in module.parameters()]

    def current_decay(self) -> float:
        return min(self.decay, (1 + self.updates) / (10 + self.updates))

    @torch.no_grad()
    def update(self, module: nn.Module) -> None:
        params = [p.detach().float() for p in module.parameters()]
        torch._foreach_lerp_(self.shadow, params, 1.0 - self.current_decay())
        self.updates += 1

    def swapped(self, module: nn.Module) -> contextlib.AbstractContextManager[nn.Module]:
        return _swapped(module, lambda _: self.shadow)


class WiseFT:
    """WiSE-FT (Wortsman et al., CVPR 2022): the weights validated and saved are `alpha` x the fine-tuned
    ones (the EMA's, if any) + (1 - alpha) x the initial (--init-from) ones; training itself goes on from the
    fine-tuned weights. The mix keeps more of what a pretrained model knew about people it never saw
    (benchmarks/finetune.py). `swapped` is EMA's interface, so a checkpoint saves the mix the same way."""

    def __init__(self, initial: list[torch.Tensor], alpha: float, ema: EMA | None = None):
        if not 0.0 < alpha <= 1.0:
            raise ValueError(f"WiSE-FT alpha must be in (0, 1], got {alpha}")
        self.initial, self.alpha, self.ema = [t.detach().float() for t in initial], alpha, ema

    def swapped(self, module: nn.Module) -> contextlib.AbstractContextManager[nn.Module]:
        def mix(trained: list[torch.Tensor]) -> list[torch.Tensor]:
            tuned = self.ema.shadow if self.ema is not None else [w.float() for w in trained]
            pairs = zip(self.initial, tuned, strict=True)
            return [torch.lerp(w0, w.to(w0.device), self.alpha) for w0, w in pairs]

        return _swapped(module, mix)


@contextlib.contextmanager
def _swapped(
    module: nn.Module, weights: Callable[[list[torch.Tensor]], list[torch.Tensor]]
) -> Iterator[nn.Module]:
    """`module` with `weights(its trained weights)` for a `with` block; the trained ones go back after."""
    params = list(module.parameters())
    backup = [p.detach().clone() for p in params]
    with torch.no_grad():
        for p, w in zip(params, weights(backup), strict=True):
            p.copy_(w)
    try:
        yield module
    finally:
        with torch.no_grad():
            for p, b in zip(params, backup, strict=True):
                p.copy_(b)
