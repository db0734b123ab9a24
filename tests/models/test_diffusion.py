"""The diffusion: the cosine schedule by hand, 1-step and 50-step DDIM against hand-computed steps, and the
condition path running once per frame."""

from __future__ import annotations

import math

import pytest
import torch
from model_helpers import make_batch, tiny_config, tiny_policy

from dirigent.models.diffusion import ActionDiffusion

T = 1000


def alpha_bar_by_hand() -> list[float]:
    """squaredcos_cap_v2: beta_i = min(1 - f((i+1)/T) / f(i/T), 0.999), f(x) = cos((x+0.008)/1.008 pi/2)^2."""

    def f(x: float) -> float:
        return math.cos((x + 0.008) / 1.008 * math.pi / 2) ** 2

    out, prod = [], 1.0
    for i in range(T):
        beta = min(1 - f((i + 1) / T) / f(i / T), 0.999)
        prod *= 1 - beta
        out.append(prod)
    return out


def fake_denoiser(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """A fixed, t-dependent x0 'prediction' that sometimes leaves [-1, 1] (so clipping is exercised)."""
    return 1.5 * torch.tanh(x) * (t.float() / T).unsqueeze(1) + 0.2


def test_schedule_matches_hand_computed_alpha_bar():
    abar = torch.tensor(alpha_bar_by_hand(), dtype=torch.float64)
    diff = ActionDiffusion(tiny_config())
    assert torch.allclose(diff.alphas_cumprod.double(), abar, rtol=1e-4, atol=1e-9)
    assert abs(abar[500].item() - 0.4923) < 1e-3 and abar[999].item() < 1e-8


def test_one_step_is_x0_from_pure_noise_at_t999():
    diff = ActionDiffusion(tiny_config())
    noise = torch.randn(4, 7, generator=torch.Generator().manual_seed(0))
    out = diff.sample(fake_denoiser, (4, 7), steps=1, noise=noise)
    expected = (1.5 * torch.tanh(noise) * 0.999 + 0.2).clamp(-1, 1)
    assert torch.allclose(out, expected, atol=1e-6)


@pytest.mark.parametrize("eta", [0.0, 0.5])
def test_fifty_ddim_steps_match_hand_computed_steps(eta):
    abar = alpha_bar_by_hand()
    diff = ActionDiffusion(tiny_config())
    noise = torch.randn(3, 5, generator=torch.Generator().manual_seed(1))
    out = diff.sample(
        fake_denoiser,
        (3, 5),
        steps=50,
        eta=eta,
        noise=noise,
        generator=torch.Generator().manual_seed(7) if eta else None,
    )
    assert [int(t) for t in diff.sample_scheduler.timesteps] == list(range(999, 0, -20))
    if eta:
        # eta > 0 adds fresh noise each step: different from the deterministic run, still inside [-1, 1].
        det = diff.sample(fake_denoiser, (3, 5), steps=50, eta=0.0, noise=noise)
        assert not torch.allclose(out, det) and out.abs().max() <= 1
        return
    x = noise.double()
    for t in range(999, 0, -20):
        a_t = abar[t]
        a_prev = abar[t - 20] if t - 20 >= 0 else 1.0
        x0 = fake_denoiser(x.float(), torch.full((3,), t)).double().clamp(-1, 1)
        eps = (x - math.sqrt(a_t) * x0) / math.sqrt(1 - a_t)
        x = math.sqrt(a_prev) * x0 + math.sqrt(1 - a_prev) * eps
    assert torch.allclose(out.double(), x0, atol=1e-4)


def test_training_noise_levels(nicol):
    gen = torch.Generator().manual_seed(0)
    diff = ActionDiffusion(tiny_config())
    t = diff.sample_timesteps(4000, torch.device("cpu"), gen)
    assert t.min() >= 0 and t.max() <= 999 and len(t.unique()) > 900
    no_noise = ActionDiffusion(tiny_config(noisy_input=False))
    assert (no_noise.sample_timesteps(50, torch.device("cpu")) == 999).all()


def test_condition_path_runs_once_per_frame_in_50_step_sampling(nicol):
    policy = tiny_policy(nicol)
    calls = {"condition": 0, "noisy": 0}
    policy.network.encoder_c.register_forward_hook(
        lambda *a: calls.__setitem__("condition", calls["condition"] + 1)
    )
    policy.network.encoder_x.register_forward_hook(lambda *a: calls.__setitem__("noisy", calls["noisy"] + 1))
    q = policy.predict(make_batch(nicol, batch=2), steps=50)
    assert q.shape == (2, 26)
    assert calls == {"condition": 1, "noisy": 50}


def test_predict_is_reproducible_with_a_generator(nicol):
    policy = tiny_policy(nicol)
    batch = make_batch(nicol, batch=2)
    a = policy.predict(batch, generator=torch.Generator().manual_seed(3))
    b = policy.predict(batch, generator=torch.Generator().manual_seed(3))
    c = policy.predict(batch, generator=torch.Generator().manual_seed(4))
    assert torch.equal(a, b) and not torch.equal(a, c)
