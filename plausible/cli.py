"""The ``plausible`` command: one entry point, one sub-command per job.

    plausible estimate --dataset DIR --out DIR        # pose estimation (PI-PF and the other methods)
    plausible evaluate --dataset DIR --out DIR        # errors and plausibility of a run's BOP CSV
    plausible overlay --dataset DIR --out DIR         # the estimates' silhouettes over each RGB image
    plausible report --dataset DIR --out DIR          # Table I and plots for every method in OUT/<method>/
    plausible catalogue --dataset DIR --out DIR       # stroke annotations -> object meshes
    plausible evaluate-catalogue --dataset DIR --out DIR
    plausible annotate --dataset DIR [--port 8765]    # draw stroke annotations in a local web page
    plausible catalogue-to-models CATALOGUE_OUT OUT_MODELS   # the catalogue as a models/ folder
    plausible generate cuboids --out DIR              # synthetic BOP datasets
    plausible generate strokes --out DIR
    plausible generate meshes --out DIR
    plausible generate sequences --out DIR

``plausible COMMAND --help`` lists a command's options; ``python -m plausible`` is the same. Every
command shares ``-q/-v`` and one set of exit statuses (:mod:`plausible.jobs.common.cli`).
"""

from __future__ import annotations

import importlib
import logging
import os
import sys

from plausible.jobs.common.cli import EXIT_CODES, EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE

# command -> (module with main(argv, prog), one-line description)
COMMANDS = {
    "estimate": ("plausible.jobs.estimate.job", "estimate the poses of a BOP dataset's target objects"),
    "evaluate": (
        "plausible.jobs.evaluate.poses",
        "evaluate a run's BOP CSV: errors per category and role, plausibility",
    ),
    "report": (
        "plausible.jobs.evaluate.report",
        "Table I beside the paper's, with plots, for every method of a comparison",
    ),
    "overlay": (
        "plausible.jobs.evaluate.overlay",
        "draw each estimate's silhouette over the image's RGB, with a legend",
    ),
    "catalogue": ("plausible.jobs.catalogue.job", "build the object catalogue from stroke annotations"),
    "evaluate-catalogue": ("plausible.jobs.evaluate.catalogue", "score a catalogue against the dataset's true meshes"),
    "annotate": (
        "plausible.jobs.catalogue.annotate.launcher",
        "serve the stroke-drawing page to annotate a dataset's objects",
    ),
    "catalogue-to-models": (
        "plausible.jobs.catalogue.to_models",
        "write a catalogue's meshes as a BOP models/ folder (model frames, symmetries, physics)",
    ),
    "generate cuboids": ("plausible.jobs.generate.cuboids", "generate box scenes in the paper's Table I categories"),
    "generate strokes": ("plausible.jobs.generate.strokes", "generate stroke-annotated scenes of varied objects"),
    "generate meshes": ("plausible.jobs.generate.meshes", "generate cluttered scenes of meshes (stacked, leaning)"),
    "generate sequences": (
        "plausible.jobs.generate.sequences",
        "generate manipulation sequences: boxes picked, placed, pushed, stacked between frames",
    ),
}


VERBOSITY = ("-q", "--quiet", "-v", "--verbose")  # accepted before the command too


def usage() -> str:
    """The top-level help text."""
    width = max(len(c) for c in COMMANDS)
    lines = [
        "usage: plausible [-q | -v] COMMAND [options]   (plausible COMMAND --help for its options)",
        "",
        "physics-informed scene estimation and sketch-based object capture",
        "",
        "commands:",
    ]
    lines += [f"  {c:<{width}}  {d}" for c, (_, d) in COMMANDS.items()]
    lines += ["", "exit status: " + ", ".join(f"{code} {what}" for code, what in EXIT_CODES.items())]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Dispatch ``argv`` (default ``sys.argv[1:]``) to a job's ``main``; returns its exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    flags = []
    while argv and argv[0] in VERBOSITY:  # plausible -v estimate ... == plausible estimate -v ...
        flags.append(argv.pop(0))
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(usage())
        return EXIT_OK
    if any(a in ("-v", "--verbose") for a in argv + flags):
        # before the job's modules load: pybullet prints its banner when first imported
        os.environ["PLAUSIBLE_VERBOSE"] = "1"
    for words in (2, 1):
        name = " ".join(argv[:words])
        if len(argv) >= words and name in COMMANDS:
            module = importlib.import_module(COMMANDS[name][0])
            return int(module.main(argv[words:] + flags, prog=f"plausible {name}") or EXIT_OK)
    print(f"plausible: unknown command {' '.join(argv[:2])!r}\n\n{usage()}", file=sys.stderr)
    return EXIT_USAGE


def console_main() -> int:
    """The ``plausible`` command (and ``python -m plausible``): :func:`main`, except that an
    interrupted job (Ctrl-C, exit 130) leaves at once, once its output is flushed: what it
    committed is whole already, and Ray's graceful shutdown and the interpreter's clean-up take
    seconds on a loaded machine. Tests call :func:`main`, which always returns."""
    code = main()
    if code == EXIT_INTERRUPTED:
        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


if __name__ == "__main__":
    sys.exit(console_main())
