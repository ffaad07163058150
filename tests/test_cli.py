"""The ``plausible`` command: sub-commands dispatch to the jobs, in-process and as an installed script; every
job's command line shares one skeleton (``-q/-v``, usage errors as one line and exit 2, Ctrl-C as 130) and
one set of exit codes."""

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from plausible import cli
from plausible.jobs.common import cli as jobs_cli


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


# --------------------------------------------------------------------------- the jobs' shared skeleton
def test_exit_code_from_counts():
    assert jobs_cli.exit_code({"ok": 3, "error": 0, "skipped": 1}) == jobs_cli.EXIT_OK == 0
    assert jobs_cli.exit_code({}) == jobs_cli.EXIT_OK  # nothing to do is not a failure
    assert jobs_cli.exit_code({"ok": 3, "error": 1, "skipped": 0}) == jobs_cli.EXIT_SOME_FAILED == 3
    assert jobs_cli.exit_code({"ok": 0, "error": 1, "skipped": 2}) == jobs_cli.EXIT_SOME_FAILED  # done earlier
    assert jobs_cli.exit_code({"ok": 0, "error": 2, "skipped": 0}) == jobs_cli.EXIT_ALL_FAILED == 4
    assert jobs_cli.exit_code({"ok": 0, "failed": 5}) == jobs_cli.EXIT_ALL_FAILED  # the catalogue's name
    assert jobs_cli.exit_code({"ok": 1, "failed": 5}) == jobs_cli.EXIT_SOME_FAILED
    assert jobs_cli.EXIT_USAGE == 2 and jobs_cli.EXIT_INTERRUPTED == 130


def test_the_jobs_share_one_set_of_exit_codes():
    from plausible.jobs.catalogue import job as catalogue_job
    from plausible.jobs.estimate import job as estimate_job

    for job in (estimate_job, catalogue_job):
        assert job.exit_code is jobs_cli.exit_code
        assert (job.EXIT_OK, job.EXIT_USAGE, job.EXIT_SOME_FAILED, job.EXIT_ALL_FAILED) == (0, 2, 3, 4)


@pytest.mark.parametrize("command", list(cli.COMMANDS))
def test_every_command_shows_its_help_with_the_shared_verbosity(command, capsys):
    with pytest.raises(SystemExit) as stop:
        cli.main([*command.split(), "--help"])
    assert stop.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: plausible {command} [-h] [-q | -v]")
    assert "-q, --quiet" in out and "-v, --verbose" in out


@pytest.mark.parametrize("command", ["estimate", "evaluate", "report", "catalogue", "evaluate-catalogue", "annotate"])
def test_a_missing_dataset_is_one_line_and_exit_2_for_every_command(command, tmp_path, capsys):
    # -q before the command reaches every job (each accepts it); the error still shows
    argv = ["-q", command, "--dataset", str(tmp_path / "none"), "--out", str(tmp_path / "o")]
    assert cli.main(argv + (["--serial"] if command == "estimate" else [])) == jobs_cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert err == f"error: {tmp_path / 'none'}: dataset directory not found\n"


def test_evaluate_without_a_bop_csv_is_a_usage_error(cuboid_dataset, tmp_path, capsys):
    assert cli.main(["evaluate", "--dataset", str(cuboid_dataset), "--out", str(tmp_path)]) == jobs_cli.EXIT_USAGE
    assert "error: " in (err := capsys.readouterr().err) and "pipf_cuboids-test.csv" in err


def test_ctrl_c_exits_130_and_leaves_no_partial_output(tmp_path, interruptible):
    out = tmp_path / "cuboids"
    cmd = [sys.executable, "-m", "plausible", "generate", "cuboids", "--out", str(out), "--profile", "tabletop"]
    proc = subprocess.Popen(
        interruptible([*cmd, "--scenes-per-category", "50"]),  # SIGINT at its default, as in a terminal
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        for line in proc.stderr:  # the first scene is written: the job is under way
            if line.startswith("scene"):
                break
        proc.send_signal(signal.SIGINT)
        rest = proc.stderr.read()
        assert proc.wait(timeout=300) == jobs_cli.EXIT_INTERRUPTED, rest
    finally:
        proc.kill()
        proc.wait()
    assert rest.rstrip().endswith("interrupted") and "Traceback" not in rest
    assert list(tmp_path.iterdir()) == []  # the dataset is written whole or not at all
