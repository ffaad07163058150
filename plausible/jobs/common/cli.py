"""The jobs' command line: one parser skeleton, one logging set-up, one set of exit codes.

Every job's ``main`` has the same three parts::

    def main(argv: list[str] | None = None, prog: str = "plausible X") -> int:
        return cli.run_main(build_parser(prog), argv, run_from_args)

``build_parser`` starts from :func:`job_parser` (``prog``, the module docstring's first
paragraph, ``-q/-v``) and adds the job's options, the shared ones through :func:`add_split`,
:func:`add_seed`, :func:`add_config` and :func:`add_no_progress`; ``run_from_args(args,
progress)`` does the job and returns its exit status. :func:`run_main` parses, sets up logging
once (:mod:`plausible.jobs.common.console`), and turns a bad dataset or configuration into one
line on standard error and :data:`EXIT_USAGE`, Ctrl-C into :data:`EXIT_INTERRUPTED`.
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Callable, Mapping

from plausible.datasets.bop_io import DatasetError
from plausible.jobs.common import console
from plausible.pipeline.config_overrides import ConfigError

EXIT_OK = 0  # everything done (or already done)
EXIT_USAGE = 2  # bad arguments, dataset or configuration: nothing was done (argparse's own status too)
EXIT_SOME_FAILED = 3  # some items failed (their rows say why); the others are written
EXIT_ALL_FAILED = 4  # every item to do failed
EXIT_INTERRUPTED = 130  # Ctrl-C: 128 + SIGINT, what a shell reports for an interrupted command
EXIT_CODES = {
    EXIT_OK: "done",
    EXIT_USAGE: "bad arguments, dataset or configuration (nothing done)",
    EXIT_SOME_FAILED: "some items failed",
    EXIT_ALL_FAILED: "every item failed",
    EXIT_INTERRUPTED: "interrupted",
}

USAGE_ERRORS = (DatasetError, ConfigError)  # what every job reports as a usage error (exit 2)

log = logging.getLogger(__name__)


def exit_code(counts: Mapping[str, int]) -> int:
    """A job's exit status from its counts of items.

    Parameters
    ----------
    counts : mapping
        ``ok`` (done now), the failed ones under ``error`` (the estimate job's name) or
        ``failed`` (the catalogue's), and optionally ``skipped`` (done by an earlier run, not
        failed); missing keys count 0.

    Returns
    -------
    int
        :data:`EXIT_OK` when nothing failed, :data:`EXIT_SOME_FAILED` when something failed
        and something else is done, :data:`EXIT_ALL_FAILED` when every item failed.
    """
    failed = counts.get("error", 0) + counts.get("failed", 0)
    if not failed:
        return EXIT_OK
    return EXIT_SOME_FAILED if counts.get("ok", 0) or counts.get("skipped", 0) else EXIT_ALL_FAILED


def job_parser(prog: str, doc: str | None, *, show_defaults: bool = True) -> argparse.ArgumentParser:
    """A job's parser: ``prog``, the first paragraph of ``doc`` (the module's docstring) as its
    description, defaults shown in the help when ``show_defaults``, and ``-q/-v``."""
    ap = argparse.ArgumentParser(
        prog=prog,
        description=(doc or "").split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter if show_defaults else argparse.HelpFormatter,
    )
    console.add_verbosity(ap)
    return ap


def add_split(ap: argparse.ArgumentParser) -> None:
    """``--split`` (default ``test``)."""
    ap.add_argument("--split", default="test", help="the dataset's split folder")


def add_seed(ap: argparse.ArgumentParser, help: str) -> None:
    """``--seed`` (an integer, default 0); ``help`` says what derives from it."""
    ap.add_argument("--seed", type=int, default=0, help=help)


def add_config(ap: argparse.ArgumentParser, help: str) -> None:
    """``--config FILE.json`` (default none): overrides of the job's configuration
    (:func:`plausible.jobs.common.config_file.apply_config_file`)."""
    ap.add_argument("--config", default=None, metavar="FILE.json", help=help)


def add_no_progress(ap: argparse.ArgumentParser) -> None:
    """``--no-progress``: no progress bar (``-q`` implies it)."""
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")


def int_range(ap: argparse.ArgumentParser, text: str, name: str, example: str = "1-3") -> tuple[int, int]:
    """``lo-hi`` of option ``name`` as two ints; ``ap.error`` (exit 2) when it is not of the form
    of ``example`` or not ``1 <= lo <= hi``."""
    try:
        lo, hi = (int(x) for x in text.split("-"))
    except ValueError:
        ap.error(f"{name} must look like {example}")
    if not 1 <= lo <= hi:
        ap.error(f"{name} needs 1 <= lo <= hi")
    return lo, hi


def run_main(
    ap: argparse.ArgumentParser,
    argv: list[str] | None,
    body: Callable[[argparse.Namespace, bool], int | None],
    *,
    errors: tuple[type[BaseException], ...] = (),
    error_prefix: str = "error: ",
) -> int:
    """Parse ``argv`` with ``ap``, set up logging, run ``body(args, progress)``; its exit status.

    ``progress`` is whether to show progress bars (neither ``-q`` nor ``--no-progress``). A
    :data:`USAGE_ERRORS` or ``errors`` exception from ``body`` is logged as
    ``<error_prefix><message>`` and gives :data:`EXIT_USAGE`; Ctrl-C gives
    :data:`EXIT_INTERRUPTED`. Bad arguments exit through argparse (status 2, its usage line).
    """
    args = ap.parse_args(argv)
    progress = console.configure(args) and not getattr(args, "no_progress", False)
    try:
        return int(body(args, progress) or EXIT_OK)
    except USAGE_ERRORS + tuple(errors) as e:
        log.error("%s%s", error_prefix, e)
        return EXIT_USAGE
    except KeyboardInterrupt:
        log.error("interrupted")
        return EXIT_INTERRUPTED
