"""DirigentPolicy: loss units, overfitting a tiny batch, outputs inside limits, checkpoints."""

from __future__ import annotations

import json

import pytest
import torch
import torch.nn.functional as F
from model_helpers import SIZE, make_batch, tiny_policy

from dirigent.models import DirigentPolicy
from dirigent.robots import load_robot


def test_loss_terms_have_the_documented_units(nicol, monkeypatch):
    policy = tiny_policy(nicol)
    batch = make_batch(nicol, batch=4)
    # A network that always answers "the middle of every joint range" (0 in normalised units).
    monkeypatch.setattr(
        policy.network, "denoise_with_keypoints", lambda x, t, feats: (torch.zeros_like(x), None)
    )
    loss, info = policy.compute_loss(batch)
    q = batch["action"]
    low, high = nicol.limits
    expected_joint = ((2 * (q - low) / (high - low) - 1) ** 2).mean()
    mid = ((low + high) / 2).expand_as(q)
    expected_cart = F.mse_loss(nicol.forward_kinematics(mid).position, nicol.forward_kinematics(q).position)
    assert info["joint_mse"] == pytest.approx(expected_joint.item(), rel=1e-5)
    assert info["cartesian_mse"] == pytest.approx(expected_cart.item(), rel=1e-5)
    assert info["loss"] == pytest.approx(info["joint_mse"] + info["cartesian_mse"], rel=1e-6)
    assert 1e-4 < info["cartesian_mse"] < 1.0  # metres squared: NICOL's arms reach about a metre


def test_loss_weights(nicol, monkeypatch):
    policy = tiny_policy(nicol, w_joint=0.5, w_cartesian=3.0)
    monkeypatch.setattr(
        policy.network, "denoise_with_keypoints", lambda x, t, feats: (torch.zeros_like(x), None)
    )
    _, info = policy.compute_loss(make_batch(nicol))
    assert info["loss"] == pytest.approx(0.5 * info["joint_mse"] + 3.0 * info["cartesian_mse"], rel=1e-6)


def test_tiny_config_overfits_a_tiny_batch(nicol):
    policy = tiny_policy(nicol, seed=0)
    batch = make_batch(nicol, batch=4, seed=1)
    opt = torch.optim.Adam(policy.parameters(), lr=3e-3)
    gen = torch.Generator().manual_seed(2)
    losses = []
    for _ in range(40):
        loss, info = policy.compute_loss(batch, generator=gen)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(info["loss"])
    first, last = sum(losses[:3]) / 3, sum(losses[-3:]) / 3
    assert last < first / 10, (first, last)
    # The overfitted model also predicts the batch from pure noise in one step.
    err = F.mse_loss(
        policy.normalize_actions(policy.predict(batch)), policy.normalize_actions(batch["action"])
    )
    assert err.item() < 0.05


def test_predictions_stay_inside_limits_even_for_a_wild_network(nicol, monkeypatch):
    policy = tiny_policy(nicol)
    monkeypatch.setattr(policy.network, "denoise", lambda x, t, f: 1e3 * torch.randn_like(x))
    q = policy.predict(make_batch(nicol, batch=8), steps=5)
    low, high = nicol.limits
    assert ((q >= low) & (q <= high)).all() and (q == high).any() and (q == low).any()


def test_images_of_another_size_and_uint8_are_accepted(nicol):
    policy = tiny_policy(nicol)
    batch = make_batch(nicol, batch=2)
    big = {"image": F.interpolate(batch["image"], size=(40, 40), mode="bilinear"), "action": batch["action"]}
    u8 = {"image": (batch["image"] * 255).round().to(torch.uint8), "action": batch["action"]}
    for b in (big, u8):
        assert policy.predict(b).shape == (2, 26)
    with pytest.raises(KeyError, match="image"):
        policy.predict({"action": batch["action"]})
    with pytest.raises(ValueError, match="past_images"):
        tiny_policy(nicol, past_frames=2).predict(batch)


def test_saved_and_reloaded_checkpoint_predicts_the_same(nicol, tmp_path):
    policy = tiny_policy(nicol, cartesian_in_diffusion=True)
    batch = make_batch(nicol, batch=3)
    opt = torch.optim.Adam(policy.parameters(), lr=1e-3)
    loss, _ = policy.compute_loss(batch)
    loss.backward()
    opt.step()  # move away from the initialisation
    policy.save_pretrained(tmp_path / "ckpt")
    meta = json.loads((tmp_path / "ckpt" / "config.json").read_text())
    assert meta["robot"]["name"] == "nicol" and meta["robot"]["action_names"] == nicol.action_names
    assert meta["scheduler"]["beta_schedule"] == "squaredcos_cap_v2" and meta["format_version"] == 1
    assert len(meta["normalization"]["action_low"]) == 26 and "position_low" in meta["normalization"]
    loaded = DirigentPolicy.from_pretrained(tmp_path / "ckpt", robot=nicol)
    assert not loaded.training
    policy.eval()
    for steps in (1, 4):
        a = policy.predict(batch, steps=steps, generator=torch.Generator().manual_seed(0))
        b = loaded.predict(batch, steps=steps, generator=torch.Generator().manual_seed(0))
        assert torch.equal(a, b)
    assert loaded.cfg == policy.cfg
    # Without a robot argument the built-in robot named in the checkpoint is loaded.
    assert DirigentPolicy.from_pretrained(tmp_path / "ckpt").robot.name == "nicol"


def test_checkpoint_written_before_the_block_options_loads_with_its_old_wiring(nicol, tmp_path):
    # dirigent 0.1 wrote no attention_32_kv_pool / decoder_attention / up_block: its network was the
    # predecessor wiring, which a missing field must mean, or the weights would not fit.
    policy = tiny_policy(nicol, attention_32_kv_pool=1, decoder_attention=True, up_block="predecessor").eval()
    policy.save_pretrained(tmp_path / "old")
    path = tmp_path / "old" / "config.json"
    meta = json.loads(path.read_text())
    for name in ("attention_32_kv_pool", "decoder_attention", "up_block"):
        del meta["model"][name]
    path.write_text(json.dumps(meta))
    loaded = DirigentPolicy.from_pretrained(tmp_path / "old", robot=nicol)
    assert loaded.cfg == policy.cfg
    batch = make_batch(nicol, batch=2)
    a = policy.predict(batch, generator=torch.Generator().manual_seed(0))
    assert torch.equal(a, loaded.predict(batch, generator=torch.Generator().manual_seed(0)))


@pytest.fixture()
def saved(nicol, tmp_path):
    path = tmp_path / "ckpt"
    tiny_policy(nicol).save_pretrained(path)
    return path


def test_truncated_checkpoint_is_refused(saved):
    weights = saved / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:-100])
    with pytest.raises(ValueError, match="model.safetensors.*truncated"):
        DirigentPolicy.from_pretrained(saved)
    # Also without the size/hash record, safetensors' own check names the file.
    meta = json.loads((saved / "config.json").read_text())
    del meta["weights"]
    (saved / "config.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="model.safetensors"):
        DirigentPolicy.from_pretrained(saved)


def test_corrupt_checkpoint_is_refused(saved):
    weights = saved / "model.safetensors"
    data = bytearray(weights.read_bytes())
    data[-10] ^= 0xFF
    weights.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="model.safetensors.*corrupt"):
        DirigentPolicy.from_pretrained(saved)


def test_checkpoint_for_another_robot_is_refused(saved):
    with pytest.raises(ValueError, match="robot 'nicol'.*not for robot 'nico'"):
        DirigentPolicy.from_pretrained(saved, robot=load_robot("nico"))


def test_unknown_config_fields_are_refused(saved):
    meta = json.loads((saved / "config.json").read_text())
    meta["model"]["dropout"] = 0.1
    (saved / "config.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"config.json model: unknown field\(s\) \['dropout'\]"):
        DirigentPolicy.from_pretrained(saved)


def test_missing_checkpoint_is_reported(tmp_path):
    with pytest.raises(FileNotFoundError, match="config.json"):
        DirigentPolicy.from_pretrained(tmp_path)


def test_keypoint_image_condition_is_used(nicol):
    policy = tiny_policy(nicol, condition="pose2d")
    batch = make_batch(nicol, batch=2)
    drawn = policy.condition_image(batch)
    assert drawn.shape == (2, 3, SIZE, SIZE) and drawn.max() > 0
    given = torch.rand(2, 3, SIZE, SIZE)
    assert torch.equal(policy.condition_image({**batch, "keypoint_image": given}), given)


def test_bf16_inference_copy_follows_the_weights(nicol):
    policy = tiny_policy(nicol, precision="bf16").eval()
    batch = make_batch(nicol, batch=2)
    net = policy.inference_network()
    assert net is not policy.network and net is policy.inference_network()  # cached while unchanged
    assert next(net.encoder_c.parameters()).dtype == torch.bfloat16 and net.head.weight.dtype == torch.float32
    before = policy.predict(batch, generator=torch.Generator().manual_seed(0))
    opt = torch.optim.SGD(policy.parameters(), lr=0.5)
    loss, _ = policy.compute_loss(batch)
    loss.backward()
    opt.step()
    assert policy.inference_network() is not net  # rebuilt after the optimizer changed the weights
    after = policy.predict(batch, generator=torch.Generator().manual_seed(0))
    assert not torch.equal(before, after)
    fp32 = tiny_policy(nicol, precision="fp32")
    assert fp32.inference_network() is fp32.network


def test_pose3d_condition_reads_the_keypoint_depth(nicol):
    policy = tiny_policy(nicol, condition="pose3d")
    batch = make_batch(nicol, batch=2)
    drawn = policy.condition_image(batch)
    farther = {**batch, "observation.human_keypoints_depth": batch["observation.human_keypoints_depth"] + 0.5}
    assert drawn.shape == (2, 3, SIZE, SIZE) and not torch.equal(drawn, policy.condition_image(farther))
    no_depth = {k: v for k, v in batch.items() if k != "observation.human_keypoints_depth"}
    with pytest.raises(KeyError, match="human_keypoints_depth"):
        policy.condition_image(no_depth)


def test_bf16_inference_copy_is_rebuilt_after_fused_adam_training(nicol):
    # Fused Adam updates weights in place without bumping tensor versions: the train/eval switch of a
    # training loop must still drop the stale bf16 copy.
    policy = tiny_policy(nicol, precision="bf16")
    batch = make_batch(nicol, batch=2)
    policy.eval()
    before = policy.predict(batch, generator=torch.Generator().manual_seed(0))
    policy.train()
    opt = torch.optim.Adam(policy.parameters(), lr=0.05, fused=True)
    for _ in range(3):
        loss, _ = policy.compute_loss(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
    policy.eval()
    after = policy.predict(batch, generator=torch.Generator().manual_seed(0))
    assert not torch.equal(before, after)
