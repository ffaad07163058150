"""Serve the stroke-drawing page for a dataset and print its URL (``plausible annotate``).

Binds 127.0.0.1 unless ``--host`` says otherwise; the URL carries a fresh per-session token,
without which every request is refused. Strokes are saved to ``DATASET/strokes/`` or, with
``--out`` (or when the dataset is read-only), to ``OUT/strokes/``.
"""

from __future__ import annotations

import argparse
import logging
import socket
import sys
from pathlib import Path

from plausible.jobs.catalogue.annotate import store
from plausible.jobs.catalogue.annotate.server import AnnotateConfig, create_app, new_token
from plausible.jobs.common import cli

DEFAULT_PORT = 8765

log = logging.getLogger(__name__)


def bind(host: str, port: int) -> socket.socket:
    """A listening TCP socket on ``host:port`` (port 0: a free one)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind((host, port))
    sock.listen(64)
    sock.set_inheritable(True)
    return sock


def page_url(host: str, port: int, token: str) -> str:
    """The URL to open: ``http://host:port/?token=...``."""
    shown = f"[{host}]" if ":" in host else host
    return f"http://{shown}:{port}/?token={token}"


def build_parser(prog: str = "plausible annotate") -> argparse.ArgumentParser:
    """The page's options (``--help``)."""
    ap = cli.job_parser(prog, __doc__)
    ap.add_argument("--dataset", required=True, help="BOP-format dataset with rgb/ and depth/ (FORMATS.md)")
    ap.add_argument("--out", default=None, help="save strokes to OUT/strokes/ instead of DATASET/strokes/")
    cli.add_split(ap)
    ap.add_argument("--host", default="127.0.0.1", help="address to listen on (anything but localhost exposes it)")
    ap.add_argument("--port", type=int, default=DEFAULT_PORT, help="port (0: any free one)")
    cli.add_seed(ap, "the catalogue run's seed that 'extract' reproduces")
    return ap


def run_from_args(args: argparse.Namespace, progress: bool) -> int:
    """Make the session's application, listen, print where strokes go and the URL, serve."""
    dataset = Path(args.dataset)
    out = Path(args.out) if args.out else None
    root = store.choose_strokes_root(dataset, out, out is not None or store.is_writable_dir(dataset))
    if out is None and root != dataset:
        log.warning("warning: %s is read-only: strokes are saved to %s", dataset, root / "strokes")
    token = new_token()
    app = create_app(AnnotateConfig(str(dataset), str(root), token, split=args.split, seed=args.seed))
    try:
        sock = bind(args.host, args.port)
    except OSError as e:
        log.error("error: cannot listen on %s:%s (%s); try --port 0", args.host, args.port, e.strerror or e)
        app.state.preview.close()
        return cli.EXIT_USAGE
    port = sock.getsockname()[1]
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        log.warning("warning: listening on %s: anyone who can reach it and has the token can edit strokes", args.host)
    print(f"annotate {dataset}: strokes saved to {root / 'strokes'}", flush=True)
    print(page_url(args.host, port, token), flush=True)
    serve(app, sock)
    return cli.EXIT_OK


def serve(app, sock: socket.socket) -> None:
    """Serve ``app`` on the listening ``sock`` until interrupted; then close the preview and the socket."""
    import uvicorn

    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", access_log=False))
    try:
        server.run(sockets=[sock])
    finally:
        app.state.preview.close()
        sock.close()


def main(argv: list[str] | None = None, prog: str = "plausible annotate") -> int:
    """Command line (:mod:`plausible.jobs.common.cli`): serve until interrupted; exit 0, or 2 when
    the dataset is bad or the port cannot be had."""
    return cli.run_main(build_parser(prog), argv, run_from_args)


if __name__ == "__main__":
    sys.exit(main())
