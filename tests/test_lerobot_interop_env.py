"""benchmarks/lerobot_interop.py's `--python` / `--lerobot`: another interpreter gets the project's own torch
build first (never PyPI's CUDA build) and a run whose lerobot cannot be installed is recorded as not run, with
pip's error and what lerobot's DatasetInfo (read from its source) says of our info.json. The real environment
(PyPI, minutes) is not built here: pip is replaced by a recorder."""

from __future__ import annotations

import importlib.util
import json
import sys
import zipfile
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "lerobot_interop.py"
# lerobot 0.7.1's DatasetInfo, abridged to its shape: annotated fields, defaults, a method.
DATASET_INFO = """
from dataclasses import dataclass, field
@dataclass
class DatasetInfo:
    codebase_version: str
    fps: int
    features: dict[str, dict]
    total_episodes: int = 0
    total_frames: int = 0
    total_tasks: int = 0
    chunks_size: int = field(default=1000)
    data_files_size_in_mb: int = 100
    video_files_size_in_mb: int = 200
    data_path: str = "data"
    video_path: str | None = None
    robot_type: str | None = None
    splits: dict[str, str] = field(default_factory=dict)
    def to_dict(self) -> dict:
        return {}
"""
PIP_ERROR = (
    "pip install torch==2.13.0+cpu: exit 1: ERROR: Could not find a version that satisfies the requirement "
    "torch==2.13.0+cpu (from versions: 2.12.1, 2.13.0)\nERROR: No matching distribution found for "
    "torch==2.13.0+cpu"
)


@pytest.fixture()
def script(monkeypatch):
    spec = importlib.util.spec_from_file_location("lerobot_interop_under_test", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _wheel(path: Path, text: str | None) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("lerobot/__init__.py", "")
        if text is not None:
            z.writestr("lerobot/datasets/utils.py", text)
    return path


def test_info_fields_are_read_from_lerobots_source(script, tmp_path):
    fields = script.info_fields(_wheel(tmp_path / "lerobot-0.7.1-py3-none-any.whl", DATASET_INFO))
    assert "robot_type" in fields and "to_dict" not in fields and len(fields) == 13
    assert script.info_fields(_wheel(tmp_path / "lerobot-0.4.4-py3-none-any.whl", "X = 1\n")) is None
    site = tmp_path / "site"
    (site / "lerobot" / "datasets").mkdir(parents=True)
    (site / "lerobot" / "datasets" / "utils.py").write_text(DATASET_INFO)
    assert script.info_fields(site) == fields
    info = tmp_path / "info.json"
    info.write_text(json.dumps({"codebase_version": "v3.0", "fps": 15, "features": {}, "camera": "left_eye"}))
    check = script.fields_check(fields, info, "0.7.1")
    assert not check["ok"] and check["unknown"] == ["camera"]  # what lerobot 0.6+ would warn about
    info.write_text(json.dumps({"codebase_version": "v3.0", "fps": 15, "features": {}}))
    assert script.fields_check(fields, info, "0.7.1")["ok"]


def test_another_python_installs_the_projects_torch_first_or_stops(script, tmp_path, monkeypatch):
    calls: list[list[str]] = []
    site = tmp_path / "site"

    def pip(py, args):
        calls.append(args)
        if args[0].startswith("torch=="):
            raise script.EnvError(PIP_ERROR)

    monkeypatch.setattr(script, "_pip", pip)
    monkeypatch.setattr(script, "_make_venv", lambda python, env: site)
    monkeypatch.setattr(script, "_versions", lambda py: {"lerobot": "0.7.1"})
    monkeypatch.setattr(script, "_python_version", lambda python: "3.12.1")
    with pytest.raises(script.EnvError, match="No matching distribution found for torch==2.13.0"):
        script.build_env(tmp_path / "env", "/usr/bin/python3.12", "0.7.1")
    from importlib.metadata import version

    assert calls == [[f"torch=={version('torch')}"]]  # nothing after it: no CUDA build pulled in
    calls.clear()
    with pytest.raises(script.EnvError):  # --torch: what the user opted into instead
        script.build_env(tmp_path / "env", "/usr/bin/python3.12", "0.7.1", "torch==9.9.9")
    assert calls == [["torch==9.9.9"]]
    assert not (tmp_path / "env" / ".dirigent-interop.json").exists()
    # This project's Python shares its torch through a .pth; 0.4.4 gets its pinned dependencies.
    calls.clear()
    site.mkdir()
    (tmp_path / "env").mkdir()  # what the venv would be
    monkeypatch.setattr(script, "_python_version", lambda python: ".".join(map(str, sys.version_info[:3])))
    info = script.build_env(tmp_path / "env", sys.executable, "0.4.4")
    assert calls == [["--no-deps", "lerobot==0.4.4", script.TORCHVISION], script.DEPS]
    assert (site / "dirigent_project_site.pth").is_file() and info["lerobot"] == "0.4.4"
    with pytest.raises(script.EnvError, match="built for lerobot 0.4.4"):  # the stamp says what it holds
        script.build_env(tmp_path / "env", sys.executable, "0.7.1")


def test_a_run_that_cannot_install_lerobot_is_recorded_as_not_run(script, tmp_path, monkeypatch):
    monkeypatch.setenv("DIRIGENT_PROGRESS", "0")
    monkeypatch.setenv("DIRIGENT_RESULTS_DIR", str(tmp_path / "results"))
    monkeypatch.chdir(tmp_path)

    def fail(env, python, lerobot, torch=None):
        raise script.EnvError(PIP_ERROR)

    monkeypatch.setattr(script, "build_env", fail)
    monkeypatch.setattr(script, "_python_version", lambda python: "3.12.1")
    wheel = _wheel(tmp_path / "lerobot-0.7.1-py3-none-any.whl", DATASET_INFO)
    monkeypatch.setattr(script, "lerobot_source", lambda env, python, lerobot, scratch: wheel)
    out = tmp_path / "li"
    argv = ["--python", "/usr/bin/python3.12", "--lerobot", "0.7.1", "--out", str(out), "--participants", "2"]
    assert script.main([*argv, "--seconds", "2", "--resolution", "32", "--record"]) == 1
    result = json.loads((out / "lerobot_interop.json").read_text())
    assert result["ok"] is False and result["env_error"] == PIP_ERROR and result["python"] == "3.12.1"
    assert result["checks"]["info_json_fields_known"]["ok"], result["checks"]  # our info.json: lerobot's own
    from dirigent.docs_tables import TABLES
    from dirigent.utils.records import read_records

    (record,) = read_records(tmp_path / "results")["lerobot_interop"]
    assert record["path"].endswith("_lerobot-0-7-1-py3-12.json")
    table = TABLES["lerobot-interop"](read_records(tmp_path / "results"))
    assert "| 0.7.1 (Python 3.12) |" in table and "not run: `pip install torch==2.13.0+cpu` failed" in table
    assert "Could not find a version that satisfies the requirement torch==2.13.0+cpu" in table
    assert "| all |" in table
