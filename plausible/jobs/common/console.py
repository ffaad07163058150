"""What a job says on the console: ``-q/--quiet`` and ``-v/--verbose`` for every command.

Messages go through :mod:`logging` (logger ``plausible``) to standard error: warnings and
errors always, progress and summaries unless ``--quiet``, debugging detail with
``--verbose``, which also lets pybullet's build banner and Ray's start-up messages through.
Every job's parser gets the two options and :func:`configure` runs once per command, both through
:mod:`plausible.jobs.common.cli`.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys

VERBOSE_ENV = "PLAUSIBLE_VERBOSE"  # set by --verbose; read where third-party noise is hidden


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is when a message comes (a test may have replaced it)."""

    def emit(self, record: logging.LogRecord) -> None:
        self.stream = sys.stderr
        super().emit(record)


def add_verbosity(ap: argparse.ArgumentParser) -> None:
    """Add ``-q/--quiet`` and ``-v/--verbose`` to a job's parser."""
    g = ap.add_mutually_exclusive_group()
    g.add_argument("-q", "--quiet", action="store_true", help="only warnings and errors, no progress bar")
    g.add_argument(
        "-v", "--verbose", action="store_true", help="debugging detail, and pybullet's and Ray's own start-up messages"
    )


def configure(args: argparse.Namespace) -> bool:
    """Set up logging for the parsed ``args``; returns whether to show progress bars."""
    level = logging.WARNING if args.quiet else logging.DEBUG if args.verbose else logging.INFO
    logger = logging.getLogger("plausible")
    logger.setLevel(level)
    if not logger.handlers:
        handler = _StderrHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(message)s"))
        logger.addHandler(handler)
        logger.propagate = False
    if args.verbose:
        os.environ[VERBOSE_ENV] = "1"
    return not args.quiet


def verbose() -> bool:
    """Whether ``--verbose`` was given (third-party start-up messages shown)."""
    return os.environ.get(VERBOSE_ENV) == "1"
