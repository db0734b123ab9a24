"""Imitator: any image input -> joint command inside the limits; bad inputs give clear errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from PIL import Image

from dirigent.inference import ImageError, Imitator, load_rgb, resolve_checkpoint


@pytest.fixture(scope="module")
def imitator(run_dir):
    return Imitator.from_pretrained(run_dir)


def _inside(q: np.ndarray, robot) -> bool:
    low, high = (x.numpy() for x in robot.limits)
    return bool(((q >= low) & (q <= high)).all())


def test_run_folder_and_pretrained_model_folder_both_load(run_dir, tmp_path):
    ckpt = run_dir / "checkpoints" / "last" / "pretrained_model"
    assert resolve_checkpoint(run_dir) == ckpt == resolve_checkpoint(ckpt)
    with pytest.raises(FileNotFoundError, match="no checkpoint found"):
        resolve_checkpoint(tmp_path)
    with pytest.raises(FileNotFoundError, match="no such run"):
        resolve_checkpoint(tmp_path / "missing")


def test_images_of_any_size_and_kind(imitator, nicol, tmp_path):
    rng = np.random.default_rng(0)
    arr = rng.integers(0, 256, (120, 90, 3), dtype=np.uint8)
    path = tmp_path / "frame.jpg"
    Image.fromarray(arr).save(path)
    assert imitator.action_names == nicol.action_names
    outs = [imitator(arr), imitator(Image.fromarray(arr)), imitator(path), imitator(str(path))]
    for q in outs:
        assert q.shape == (26,) and q.dtype == np.float32 and _inside(q, nicol)
    assert np.array_equal(outs[0], outs[1])  # same pixels, same seed, same answer
    assert np.allclose(outs[0], outs[2], atol=0.2)  # JPEG changes pixels a little
    # The same as the policy on the bicubic-resized frame.
    small = torch.from_numpy(load_rgb(arr, 16).copy()).permute(2, 0, 1)[None].float() / 255
    noise = torch.randn(1, 26, generator=torch.Generator().manual_seed(0))
    direct = imitator.policy.predict({"image": small}, noise=noise)
    assert np.allclose(outs[0], direct[0].numpy(), atol=1e-6)
    batch = imitator.predict_batch([arr, rng.integers(0, 256, (16, 16, 3), dtype=np.uint8)])
    assert batch.shape == (2, 26) and np.allclose(batch[0], outs[0], atol=1e-5)
    gray, rgba = arr[..., 0], np.concatenate([arr, arr[..., :1]], axis=2)
    assert np.allclose(imitator(rgba), outs[0], atol=1e-6) and imitator(gray).shape == (26,)


def test_non_image_inputs_are_named(imitator, tmp_path):
    bad = tmp_path / "notes.txt"
    bad.write_text("not an image")
    with pytest.raises(ImageError, match="notes.txt.*not a readable image"):
        imitator(bad)
    with pytest.raises(ImageError, match="missing.png: image file not found"):
        imitator(tmp_path / "missing.png")
    with pytest.raises(ImageError, match="HxWx3"):
        imitator(np.zeros((4, 4, 5), dtype=np.uint8))
    with pytest.raises(ImageError, match="uint8"):
        imitator(np.full((4, 4, 3), 300, dtype=np.int32))


def test_steps_option(run_dir, nicol):
    im50 = Imitator.from_pretrained(run_dir, steps=50)
    q = im50(np.zeros((20, 20, 3), dtype=np.uint8))
    assert im50.steps == 50 and _inside(q, nicol)


def test_past_frame_history(nicol, tmp_path):
    from dirigent.models import DirigentConfig, DirigentPolicy

    policy = DirigentPolicy(
        DirigentConfig.preset("tiny", image_size=16, precision="fp32", past_frames=2), nicol
    )
    im = Imitator(policy)
    frames = [np.full((16, 16, 3), v, dtype=np.uint8) for v in (0, 120, 250)]
    first = im(frames[0])
    im(frames[1])
    third = im(frames[2])
    im.reset()
    again = im(frames[0])
    assert np.array_equal(first, again) and not np.array_equal(first, third)
