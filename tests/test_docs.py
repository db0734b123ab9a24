"""The README and the documentation site: short README, every documented command valid as written, the site
built strict, and every results table what the generator gives for the records on disk."""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from dirigent import cli, docs_tables
from dirigent.utils import records

ROOT = Path(__file__).resolve().parents[1]
# Pages whose fenced shell commands a new user copies: each must be valid as written.
QUICK_START = [
    "README.md",
    "docs/getting-started.md",
    "docs/recordings.md",
    "docs/robot.md",
    "docs/study.md",
    "docs/training.md",
]
SHELL_FENCE = re.compile(r"```(?:bash|sh|shell)\n(.*?)```", re.S)
ENV = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}


def shell_commands(page: Path) -> list[str]:
    out = []
    for block in SHELL_FENCE.findall(page.read_text(encoding="utf-8")):
        for line in block.splitlines():
            line = line.split(" # ")[0].strip()
            if line and not line.startswith("#"):
                out.extend(part.strip() for part in line.split("&&"))
    return out


def dirigent_argv(command: str) -> list[str] | None:
    """The `dirigent ...` arguments of a shell line (also inside torchrun ... $(which dirigent) ...)."""
    words = shlex.split(command.replace("$(which dirigent)", "dirigent"))
    for i, w in enumerate(words):
        if w.endswith("dirigent") and not w.startswith("-"):
            return words[i + 1 :]
    return None


def test_readme_is_short():
    assert len((ROOT / "README.md").read_text(encoding="utf-8").splitlines()) <= 220


@pytest.mark.parametrize("path", list(cli.COMMANDS))
def test_every_subcommand_has_help(path, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main([*path.split(), "--help"])
    assert e.value.code == 0, path
    assert "usage: dirigent" in capsys.readouterr().out


@pytest.mark.parametrize("page", QUICK_START)
def test_documented_commands_are_valid(page, capsys):
    """`dirigent` lines parse with the real parser (flags and choices as written); `make` targets exist;
    python scripts and modules answer --help; the cheap ones run."""
    commands = shell_commands(ROOT / page)
    assert commands, f"{page}: no shell commands found"
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    for command in commands:
        argv = dirigent_argv(command)
        words = shlex.split(command)
        if argv is not None:
            parser = cli.build_parser(argv)
            try:
                parser.parse_args(argv)
            except SystemExit as e:
                pytest.fail(f"{page}: `{command}` does not parse (exit {e.code}): {capsys.readouterr().err}")
        elif words[0] == "make":
            for target in words[1:]:
                assert re.search(rf"^{re.escape(target)}:", makefile, re.M), (
                    f"{page}: no make target {target}"
                )
        elif words[0].endswith("python") and words[1] == "-m":
            run = subprocess.run([sys.executable, "-m", words[2], "--help"], cwd=ROOT, capture_output=True)
            assert run.returncode == 0, f"{page}: `{command}`: {run.stderr.decode()[-500:]}"
        elif words[0].endswith("python") and words[1].startswith("benchmarks/"):
            run = subprocess.run([sys.executable, words[1], "--help"], cwd=ROOT, capture_output=True)
            assert run.returncode == 0, f"{page}: `{command}`: {run.stderr.decode()[-500:]}"
        elif words[0].endswith("pip"):
            continue  # installs: `make install` is what the tests run in
        else:
            pytest.fail(f"{page}: `{command}`: no check for this kind of command; add one here")
    capsys.readouterr()


def test_a_cheap_readme_command_runs(capsys):
    assert cli.main(["robots", "show", "nicol"]) in (0, None)
    assert "r_joint1" in capsys.readouterr().out


def test_results_tables_match_the_records():
    stale = [str(p.relative_to(ROOT)) for p, (old, new) in docs_tables.render_all(ROOT).items() if old != new]
    assert not stale, f"results tables differ from docs/results: run `make results` ({stale})"
    assert "README.md" in {p.name for p in docs_tables.render_all(ROOT)}


def test_changing_a_record_makes_the_check_fail(tmp_path):
    shutil.copytree(ROOT / "docs", tmp_path / "docs")
    shutil.copy(ROOT / "README.md", tmp_path / "README.md")
    assert all(old == new for old, new in docs_tables.render_all(tmp_path).values())
    demos = sorted((tmp_path / "docs" / "results" / "demo").glob("*.json"))
    record = [p for p in demos if "_robot-" not in p.name][-1]  # make demo's (NICOL), not demo --robot's
    data = json.loads(record.read_text())
    group = next(k for k in data["figures"]["groups"] if k.startswith("ours: unseen person"))
    data["figures"]["groups"][group]["axis_error_m"]["x"] += 0.001
    record.write_text(json.dumps(data))
    stale = {p.name for p, (old, new) in docs_tables.render_all(tmp_path).items() if old != new}
    assert "README.md" in stale and "results.md" in stale
    assert docs_tables.main(["--root", str(tmp_path), "--check"]) == 1
    assert docs_tables.main(["--root", str(tmp_path)]) == 0  # rewrites
    assert docs_tables.main(["--root", str(tmp_path), "--check"]) == 0


def test_every_record_is_used_by_a_page():
    used = "\n".join(new for _, new in docs_tables.render_all(ROOT).values())
    for path in sorted((ROOT / "docs" / "results").glob("*/*.json")):
        assert path.relative_to(ROOT).as_posix() in used, f"{path}: no page uses this record; git rm it"


def test_write_record_fills_cpu_date_commit(tmp_path):
    cpu = {"model": "AMD EPYC (family 25, model 1)", "isa": "AVX2", "cores": "2"}
    path = records.write_record(
        "model_speed",
        {"results": []},
        "python x.py",
        cpu=cpu,
        root=tmp_path,
        date="2030-01-02",
        name="batch16",
    )
    assert path == tmp_path / "model_speed" / "2030-01-02_zen3-avx2_batch16.json"
    rec = json.loads(path.read_text())
    assert rec["cpu_kind"] == "zen3-avx2" and rec["command"] == "python x.py" and "git_commit" in rec
    assert (
        records.cpu_kind(
            {
                "model": "Intel(R) Xeon(R) Processor",
                "isa": "AVX2 (ONEDNN_MAX_CPU_ISA=AVX2; the CPU has AMX-BF16)",
            }
        )
        == "xeon-avx2"
    )
    fresh = records.write_record("demo", {}, "make demo", root=tmp_path)  # this machine's CPU, today
    assert json.loads(fresh.read_text())["cpu"]["isa"]


def test_site_builds_strict(tmp_path):
    run = subprocess.run(
        [
            str(Path(sys.executable).parent / "mkdocs"),
            "build",
            "--strict",
            "--site-dir",
            str(tmp_path / "site"),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=ENV,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    assert (tmp_path / "site" / "reference" / "api" / "index.html").is_file()
    assert "load_robot" in (tmp_path / "site" / "reference" / "api" / "index.html").read_text()


def test_strict_build_fails_on_a_broken_link(tmp_path):
    """The same validation settings on a two-page site: a link to a missing page must fail the build."""
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text())
    config["plugins"] = ["search"]
    config["nav"] = ["index.md"]
    config.pop("exclude_docs", None)
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "index.md").write_text("# Home\n\nSee [a page that is missing](missing.md).\n")
    (tmp_path / "mkdocs.yml").write_text(yaml.safe_dump(config))
    run = subprocess.run(
        [str(Path(sys.executable).parent / "mkdocs"), "build", "--strict"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=ENV,
    )
    assert run.returncode != 0 and "missing.md" in run.stderr
