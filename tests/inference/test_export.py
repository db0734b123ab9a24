"""`dirigent export`: the ONNX graphs on ONNX Runtime give PyTorch's commands within 1e-4, without torch."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from dirigent.cli import main
from dirigent.inference import Imitator
from dirigent.inference.export import export_onnx
from dirigent.inference.onnx_backend import OnnxImitator
from dirigent.models import DirigentConfig, DirigentPolicy

FRAMES = [
    np.random.default_rng(i).integers(0, 256, (40 + 7 * i, 30 + 5 * i, 3), dtype=np.uint8) for i in range(3)
]


@pytest.fixture(scope="module")
def film_run(tmp_path_factory, nicol):
    """The cpu preset's wiring (FiLM noisy path), small."""
    torch.manual_seed(1)
    cfg = DirigentConfig.preset(
        "cpu", image_size=16, widths=[8, 16, 16], bottleneck_width=32, precision="fp32"
    )
    run = tmp_path_factory.mktemp("film_run")
    DirigentPolicy(cfg, nicol).save_pretrained(run / "checkpoints" / "last" / "pretrained_model")
    return run


@pytest.fixture(scope="module")
def exported(run_dir, tmp_path_factory):
    return export_onnx(run_dir, tmp_path_factory.mktemp("export") / "onnx")


@pytest.mark.parametrize("which", ["run_dir", "film_run"])
def test_onnx_equals_torch(which, request, tmp_path):
    run = request.getfixturevalue(which)
    out = request.getfixturevalue("exported") if which == "run_dir" else export_onnx(run, tmp_path / "onnx")
    assert {p.name for p in out.iterdir()} >= {"encoder.onnx", "denoiser.onnx", "deploy.json", "config.json"}
    deploy = json.loads((out / "deploy.json").read_text())
    assert deploy["max_abs_diff_vs_torch"] < 1e-4 and len(deploy["action_names"]) == 26
    torch_im = Imitator.from_pretrained(run, device="cpu", precision="fp32")
    onnx_im = Imitator.from_pretrained(out, backend="onnxruntime")
    assert isinstance(onnx_im, OnnxImitator) and onnx_im.action_names == torch_im.action_names
    np.testing.assert_allclose(
        onnx_im.predict_batch(FRAMES), torch_im.predict_batch(FRAMES), atol=1e-4, rtol=0
    )
    np.testing.assert_allclose(onnx_im(FRAMES[1]), torch_im(FRAMES[1]), atol=1e-4, rtol=0)
    # K samples share the image path; the same noise rows in both backends
    ks_onnx, ks_torch = onnx_im.sample(FRAMES[2], 5), torch_im.sample(FRAMES[2], 5)
    np.testing.assert_allclose(ks_onnx, ks_torch, atol=1e-4, rtol=0)
    np.testing.assert_allclose(ks_torch[0], torch_im(FRAMES[2]), atol=1e-5, rtol=0)
    low, high = onnx_im.limits
    assert (ks_onnx >= low).all() and (ks_onnx <= high).all()


def test_runs_without_torch(run_dir, exported, tmp_path):
    """The deployment path imports neither torch nor the training code."""
    out = exported
    np.save(tmp_path / "frame.npy", FRAMES[0])
    want = Imitator.from_pretrained(run_dir, device="cpu", precision="fp32")(FRAMES[0])
    code = (
        "import sys, numpy as np; sys.modules['torch'] = None\n"  # any `import torch` now fails
        "from dirigent.inference.onnx_backend import OnnxImitator\n"
        f"q = OnnxImitator.from_pretrained({str(out)!r})(np.load({str(tmp_path / 'frame.npy')!r}))\n"
        f"np.save({str(tmp_path / 'q.npy')!r}, q)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    np.testing.assert_allclose(np.load(tmp_path / "q.npy"), want, atol=1e-4, rtol=0)


def test_export_cli(run_dir, tmp_path, capsys):
    assert main(["export", "--run", str(run_dir), "--out", str(tmp_path / "x")]) == 0
    assert "ONNX Runtime vs PyTorch: max |diff|" in capsys.readouterr().out
    assert main(["export", "--run", str(tmp_path / "nothing")]) == 2
    assert "no such run" in capsys.readouterr().err
    with pytest.raises(FileNotFoundError, match="run `dirigent export"):
        OnnxImitator.from_pretrained(tmp_path)


def test_export_refuses_pose_models(nicol, tmp_path, capsys):
    cfg = DirigentConfig.preset("tiny", image_size=16, precision="fp32", condition="pose2d")
    DirigentPolicy(cfg, nicol).save_pretrained(tmp_path / "p")
    assert main(["export", "--run", str(tmp_path / "p")]) == 2
    assert "RGB models without past frames" in capsys.readouterr().err


def test_openvino_ir_equals_onnx(run_dir, tmp_path):
    """`--format openvino` (where the openvino package is installed): the IR computes what the ONNX does."""
    ov = pytest.importorskip("openvino")
    out = tmp_path / "ov"
    assert main(["export", "--run", str(run_dir), "--format", "openvino", "--out", str(out)]) == 0
    onnx_im = OnnxImitator.from_pretrained(out)
    core = ov.Core()
    enc = core.compile_model(str(out / "encoder.xml"), "CPU", {"INFERENCE_PRECISION_HINT": "f32"})
    image = onnx_im._images([FRAMES[0]])
    got = [enc(image)[k] for k in range(3)]
    for a, b in zip(got, onnx_im.features([FRAMES[0]]), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-4, rtol=0)
