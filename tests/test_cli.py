import subprocess
import sys

from dirigent.cli import COMMANDS, main


def test_help_lists_every_command(capsys):
    assert main([]) == 2
    out = capsys.readouterr().out
    for path in COMMANDS:
        assert path.split()[0] in out


def test_every_command_has_help():
    for path in COMMANDS:
        proc = subprocess.run(
            [sys.executable, "-m", "dirigent.cli", *path.split(), "--help"],
            capture_output=True, text=True, timeout=120,
        )
        assert proc.returncode == 0, f"`dirigent {path} --help` failed:\n{proc.stderr}"
        assert "usage: dirigent" in proc.stdout
