"""The DIRIGENt network: parameter count, shapes of every ablation variant, the noise-level embedding."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F
from model_helpers import SIZE, make_batch, tiny_config, tiny_policy

from dirigent.models import DirigentConfig
from dirigent.models.config import upgrade_model_dict
from dirigent.models.network import (
    DirigentNetwork,
    SelfAttention,
    SpatialSoftmax,
    count_parameters,
    timestep_embedding,
)
from dirigent.utils.config import from_dict, to_dict


def test_paper_parameter_count_is_pinned():
    assert count_parameters(DirigentNetwork(DirigentConfig.preset("paper"), 26)) == 7_893_152
    assert count_parameters(DirigentNetwork(DirigentConfig.preset("fast"), 26)) == 7_693_984
    assert 7_893_152 - 7_693_984 == 2 * 99_584  # the two 32x32 attention blocks (paths A and B)
    # The perspective-taking code's block internals: the 8.17M wiring of research/cpu-envelope.md without
    # path B's two time projections (see network.py).
    assert count_parameters(DirigentNetwork(DirigentConfig.preset("predecessor"), 26)) == 8_103_840


def test_attention_equals_multihead_attention_with_pooled_keys():
    torch.manual_seed(0)
    sa = SelfAttention(16, 4, kv_pool=2)
    x = torch.randn(2, 16, 8, 8)
    tokens = sa.norm(x.flatten(2).transpose(1, 2))
    pooled = F.avg_pool2d(tokens.transpose(1, 2).reshape(2, 16, 8, 8), 2).flatten(2).transpose(1, 2)
    expected = sa.mha(tokens, pooled, pooled, need_weights=False)[0]
    assert torch.allclose(sa.attend(tokens, pooled), expected, atol=1e-6)  # training on CPU: matmul + softmax
    with torch.no_grad():  # fused SDPA
        assert torch.allclose(sa.attend(tokens, pooled), expected, atol=1e-6)
    assert torch.allclose(sa.attend(tokens, tokens), sa.mha(tokens, tokens, tokens)[0], atol=1e-6)
    out = sa(x)
    manual = x.flatten(2).transpose(1, 2) + expected
    manual = manual + sa.ff(manual)
    assert torch.allclose(out, manual.transpose(1, 2).reshape(2, 16, 8, 8), atol=1e-6)


def test_configs_saved_before_the_block_options_load_as_the_predecessor_wiring():
    old = {
        k: v
        for k, v in to_dict(DirigentConfig.preset("predecessor")).items()
        if k not in ("attention_32_kv_pool", "decoder_attention", "up_block")
    }
    cfg = from_dict(DirigentConfig, upgrade_model_dict(old))
    assert cfg == DirigentConfig.preset("predecessor")
    new = to_dict(DirigentConfig.preset("paper"))
    assert from_dict(DirigentConfig, upgrade_model_dict(new)) == DirigentConfig.preset("paper")


def test_repeat_lift_has_no_parameters_and_pads():
    net = DirigentNetwork(tiny_config(lift="repeat"), 26)
    lin = DirigentNetwork(tiny_config(lift="linear"), 26)
    assert count_parameters(lin) - count_parameters(net) == 26 * 3 * SIZE * SIZE + 3 * SIZE * SIZE
    x = torch.arange(26, dtype=torch.float32).unsqueeze(0)
    m = net.lift_vector(x).flatten()
    reps = 3 * SIZE * SIZE // 26
    assert torch.equal(m[: 26 * reps], x[0].repeat_interleave(reps))
    assert torch.count_nonzero(m[26 * reps :]) == 0


VARIANTS = {
    "rgb": {},
    "pose2d": {"condition": "pose2d"},
    "pose3d": {"condition": "pose3d"},
    "past_frames": {"past_frames": 3},
    "no_noisy_input": {"noisy_input": False},
    "direct_cartesian": {"cartesian_in_diffusion": True},
    "cartesian_consistency": {"cartesian_in_diffusion": True, "cartesian_consistency": True},
    "joint_loss_only": {"w_cartesian": 0.0},
    "cartesian_loss_only": {"w_joint": 0.0},
    "repeat_lift": {"lift": "repeat"},
    "legacy_time_embedding": {"legacy_time_embedding": True},
    "no_attention_32": {"attention_32": False},
    "predecessor_blocks": {"attention_32_kv_pool": 1, "decoder_attention": True, "up_block": "predecessor"},
    "contiguous": {"channels_last": False},
    "bf16": {"precision": "bf16"},
    "ddim_50": {"inference_steps": 50, "ddim_eta": 0.1},
    "film_noisy_path": {"noisy_path": "film"},
    "film_direct_cartesian": {"noisy_path": "film", "cartesian_in_diffusion": True},
    "spatial_head": {"head": "spatial", "spatial_keypoints": 4},
    "spatial_head_bf16": {"head": "spatial", "spatial_keypoints": 4, "precision": "bf16"},
}


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_every_ablation_variant_trains_and_predicts(name, nicol):
    policy = tiny_policy(nicol, **VARIANTS[name])
    batch = make_batch(nicol, batch=2, past=3)
    loss, info = policy.compute_loss(batch)
    assert loss.ndim == 0 and math.isfinite(loss.item())
    assert {"loss", "joint_mse", "cartesian_mse"} <= set(info)
    if policy.cfg.cartesian_in_diffusion:
        assert policy.network.vector_dim == 26 + 14 and "direct_cartesian_mse" in info
        assert ("consistency_mse" in info) == policy.cfg.cartesian_consistency
    loss.backward()
    grads = [p.grad for p in policy.network.parameters() if p.requires_grad]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    q = policy.predict(batch, steps=min(policy.cfg.inference_steps, 3))
    low, high = nicol.limits
    assert q.shape == (2, 26) and q.dtype == torch.float32
    assert ((q >= low) & (q <= high)).all()


def test_denoise_with_cached_condition_equals_forward():
    net = DirigentNetwork(tiny_config(), 26).eval()
    x, t, c = torch.randn(2, 26), torch.tensor([5, 900]), torch.rand(2, 3, SIZE, SIZE)
    feats = net.encode_condition(c)
    assert torch.allclose(net(x, t, c), net.denoise(x, t, feats), atol=1e-6)
    # The noise level reaches the output.
    assert not torch.allclose(net.denoise(x, torch.tensor([5, 5]), feats), net.denoise(x, t, feats))


def test_bad_shapes_are_reported():
    net = DirigentNetwork(tiny_config(), 26)
    with pytest.raises(ValueError, match=r"\[B, 3, 16, 16\]"):
        net.encode_condition(torch.rand(1, 3, 8, 8))
    with pytest.raises(ValueError, match=r"\[B, 26\]"):
        net.denoise(torch.rand(1, 20), torch.tensor([1]), net.encode_condition(torch.rand(1, 3, SIZE, SIZE)))


def test_time_embedding_is_correct_and_legacy_reproduces_the_bug():
    t = torch.arange(1000)
    emb = timestep_embedding(t, 256)
    assert emb.shape == (1000, 256)
    i = 37
    f = 10000.0 ** (-i / 128)
    assert torch.allclose(emb[:, i], torch.sin(t * f), atol=1e-4)
    assert torch.allclose(emb[:, 128 + i], torch.cos(t * f), atol=1e-4)
    varying = (emb.std(0) > 1e-3).sum().item()
    legacy = timestep_embedding(t, 256, legacy=True)
    legacy_varying = (legacy.std(0) > 1e-3).sum().item()
    assert varying > 200 and legacy_varying <= 6
    # The legacy embedding aliases: t and t + 44 (~7 * 2 pi) look almost the same; the correct one does not.
    assert (legacy[900] - legacy[856]).abs().max() < 0.1 < (emb[900] - emb[856]).abs().max()


def test_config_validation():
    with pytest.raises(ValueError, match="cartesian_consistency"):
        DirigentConfig(cartesian_consistency=True)
    with pytest.raises(ValueError, match="condition"):
        DirigentConfig(condition="depth")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown model preset"):
        DirigentConfig.preset("huge")
    assert DirigentConfig.preset("fast").attention_32 is False


def test_cpu_preset_has_a_third_of_the_flops_and_uses_the_noisy_vector():
    from torch.utils.flop_counter import FlopCounterMode

    def flops(name: str) -> int:
        net = DirigentNetwork(DirigentConfig.preset(name, channels_last=False), 26).eval()
        with FlopCounterMode(display=False) as fc, torch.no_grad():
            net(torch.randn(1, 26), torch.tensor([999]), torch.rand(1, 3, 64, 64))
        return fc.get_total_flops()

    paper, cpu, small = flops("paper"), flops("cpu"), flops("small")
    assert paper > 3 * cpu, (paper, cpu)  # measured: 6.43 vs 1.51 GFLOP per forward pass
    assert cpu > 3 * small, (cpu, small)  # the study preset's network
    net = DirigentNetwork(DirigentConfig.preset("cpu", channels_last=False), 26)
    assert net.encoder_x is None and net.lift is None and count_parameters(net) == 2_914_752
    torch.manual_seed(0)
    for p in net.parameters():  # FiLM starts as the identity; give it weights to see the vector's effect
        p.data.normal_(0, 0.05)
    c, t = torch.rand(2, 3, 64, 64), torch.tensor([500, 500])
    with torch.no_grad():
        a, b = net(torch.zeros(2, 26), t, c), net(torch.ones(2, 26), t, c)
    assert not torch.allclose(a, b)


def test_space_to_depth_reads_every_pixel_at_the_cost_of_the_folded_size():
    from torch.utils.flop_counter import FlopCounterMode

    cfg = DirigentConfig.preset("small128", channels_last=False)
    assert (cfg.image_size, cfg.space_to_depth) == (128, 2)
    net = DirigentNetwork(cfg, 26).eval()
    small = DirigentNetwork(DirigentConfig.preset("small", channels_last=False), 26).eval()
    t = torch.tensor([999])
    with FlopCounterMode(display=False) as fc, torch.no_grad():
        net(torch.zeros(1, 26), t, torch.rand(1, 3, 128, 128))
    with FlopCounterMode(display=False) as fc_small, torch.no_grad():
        small(torch.zeros(1, 26), t, torch.rand(1, 3, 64, 64))
    assert fc.get_total_flops() < 1.1 * fc_small.get_total_flops()  # only the first conv widens
    # a change of one pixel of a 2 x 2 block (invisible after 2x average pooling) reaches the output
    torch.manual_seed(0)
    img = torch.rand(1, 3, 128, 128)
    other = img.clone()
    other[0, :, 40, 40], other[0, :, 41, 41] = img[0, :, 41, 41], img[0, :, 40, 40]
    with torch.no_grad():
        assert not torch.allclose(net(torch.zeros(1, 26), t, img), net(torch.zeros(1, 26), t, other))
    with pytest.raises(ValueError, match="space_to_depth"):
        DirigentConfig(image_size=36, space_to_depth=2)
    with pytest.raises(ValueError, match=r"\[B, 3, 128, 128\]"):
        net.encode_condition(torch.rand(1, 3, 64, 64))


def test_spatial_head_reads_where_the_features_are():
    ss = SpatialSoftmax(channels=1, keypoints=1, size=5)
    with torch.no_grad():
        ss.conv.weight.fill_(50.0)  # a sharp softmax: the expectation sits on the brightest pixel
        ss.conv.bias.zero_()
    x = torch.zeros(2, 1, 5, 5)
    x[0, 0, 1, 4] = 1.0  # row 1 (v = -0.5), column 4 (u = 1)
    x[1, 0, 2, 2] = 1.0  # the centre
    assert torch.allclose(ss(x), torch.tensor([[1.0, -0.5], [0.0, 0.0]]), atol=1e-4)
    cfg = DirigentConfig.preset("small-spatial", channels_last=False)
    assert cfg.head == "spatial"
    net = DirigentNetwork(cfg, 26)
    small = DirigentNetwork(DirigentConfig.preset("small", channels_last=False), 26)
    # the read-out replaces a 24,576 x 26 linear layer over every pixel
    assert count_parameters(net) < count_parameters(small) - 400_000
    assert "head_conv.grid" not in net.state_dict()  # a fixed grid, not saved with the weights
    with pytest.raises(ValueError, match="head"):
        DirigentConfig(head="pooled")


def test_head_dropout_acts_in_training_only():
    net = DirigentNetwork(tiny_config(head_dropout=0.5), 26)
    x, t, c = torch.randn(2, 26), torch.tensor([999, 999]), torch.rand(2, 3, SIZE, SIZE)
    with torch.no_grad():
        assert not torch.allclose(net(x, t, c), net(x, t, c))  # train mode: a new mask each call
        net.eval()
        assert torch.equal(net(x, t, c), net(x, t, c))
    with pytest.raises(ValueError, match="head_dropout"):
        DirigentConfig(head_dropout=1.0)
