"""The ``plausible`` command: sub-commands dispatch to the jobs, in-process and as an installed script."""

import subprocess
import sys
from pathlib import Path

from plausible import cli


def test_help_lists_every_command(capsys):
    assert cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    for command in cli.COMMANDS:
        assert command in out


def test_unknown_command_is_an_error(capsys):
    assert cli.main(["estimat"]) == 2
    assert "unknown command 'estimat'" in capsys.readouterr().err


def test_commands_reach_their_job(capsys, tmp_path):
    assert cli.main(["estimate", "--dataset", str(tmp_path / "none"), "--out", str(tmp_path / "o"), "--serial"]) == 2
    assert "dataset directory not found" in capsys.readouterr().err


def test_installed_script_and_module_show_sub_command_help():
    script = subprocess.run(
        [str(Path(sys.executable).parent / "plausible"), "generate", "cuboids", "--help"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert script.returncode == 0 and "usage: plausible generate cuboids" in script.stdout
    module = subprocess.run(
        [sys.executable, "-m", "plausible", "catalogue", "--help"], capture_output=True, text=True, timeout=120
    )
    assert module.returncode == 0 and "usage: plausible catalogue" in module.stdout
