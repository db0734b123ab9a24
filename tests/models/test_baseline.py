"""The HoRoPose-style baseline: sizes, training signal, limits, checkpoints through `load_pretrained`."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from model_helpers import make_batch, tiny_policy

from dirigent.inference import Imitator
from dirigent.models import BaselineConfig, BaselinePolicy, DirigentPolicy, load_pretrained


def _tiny(robot, **kw) -> BaselinePolicy:
    torch.manual_seed(0)
    return BaselinePolicy(BaselineConfig.preset("tiny", precision="fp32", **kw), robot)


def test_backbone_and_head_sizes_match_the_resnets(nicol):
    policy = BaselinePolicy(BaselineConfig(), nicol)
    count = lambda m: sum(p.numel() for p in m.parameters())  # noqa: E731
    assert count(policy.network.backbone) == 11_176_512  # torchvision resnet18 without fc
    assert count(policy.network.regressor) == (512 + 26) * 1024 + 1024 + 1024 * 1024 + 1024 + 1024 * 26 + 26
    with pytest.raises(ValueError, match="backbone"):
        BaselineConfig(backbone="vgg")  # type: ignore[arg-type]


def test_baseline_learns_and_stays_inside_limits(nicol):
    policy = _tiny(nicol, dropout=0.0)
    batch = make_batch(nicol, batch=4, size=32, seed=1)
    opt = torch.optim.Adam(policy.parameters(), lr=3e-3)
    losses = []
    for _ in range(30):
        loss, info = policy.compute_loss(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(info["loss"])
    assert {"joint_mse", "cartesian_mse", "keypoint_error_m"} <= set(info)
    assert sum(losses[-3:]) < 0.3 * sum(losses[:3])
    policy.eval()
    q = policy.predict({"image": torch.rand(5, 3, 50, 50)})
    low, high = nicol.limits
    assert q.shape == (5, 26) and ((q >= low) & (q <= high)).all()


def test_baseline_checkpoint_roundtrip_and_dispatch(nicol, tmp_path):
    policy = _tiny(nicol).eval()
    batch = make_batch(nicol, batch=2, size=32)
    policy.save_pretrained(tmp_path / "base")
    loaded = load_pretrained(tmp_path / "base")
    assert isinstance(loaded, BaselinePolicy) and torch.equal(loaded.predict(batch), policy.predict(batch))
    with pytest.raises(ValueError, match="format 'dirigent-baseline'"):
        DirigentPolicy.from_pretrained(tmp_path / "base")
    tiny_policy(nicol).save_pretrained(tmp_path / "dirigent")
    assert isinstance(load_pretrained(tmp_path / "dirigent"), DirigentPolicy)
    imitator = Imitator.from_pretrained(tmp_path / "base")
    out = imitator(np.zeros((70, 40, 3), dtype=np.uint8))
    assert out.shape == (26,) and out.dtype == np.float32


def test_horopose_preset_and_mean_pose_start(nicol, tmp_path):
    """`horopose`: ResNet-50 at 256 px refining from the training frames' mean pose, which travels with the
    checkpoint; an untrained network (residuals ~0) then answers about the mean pose."""
    cfg = BaselineConfig.preset("horopose", precision="fp32", channels_last=False)
    assert (cfg.backbone, cfg.image_size, cfg.init) == ("resnet50", 256, "mean")
    small = BaselineConfig.preset("tiny", precision="fp32", channels_last=False, init="mean")
    policy = BaselinePolicy(small, nicol).eval()
    low, high = (t.numpy() for t in nicol.limits)
    mean_q = torch.from_numpy(((low + high) / 2 + 0.3 * (high - low) / 2).astype(np.float32))
    policy.set_init(policy.normalize_actions(mean_q[None])[0])
    with torch.no_grad():
        out = policy.predict({"image": torch.rand(2, 3, 32, 32)})
    assert torch.allclose(out, mean_q.expand(2, -1), atol=0.05 * float((high - low).max()))
    policy.save_pretrained(tmp_path / "b")
    back = BaselinePolicy.from_pretrained(tmp_path / "b", robot=nicol)
    assert torch.allclose(back.network.q_init, policy.network.q_init)
