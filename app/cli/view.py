"""``cabletouch view RUN``: the run's page in the browser (a finished, killed or live record)."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

log = logging.getLogger(__name__)

DEFAULT_PORT = 8765


def add_server_options(p: argparse.ArgumentParser, prefix: str = "") -> None:
    """``--port`` and ``--host`` (shared by ``view`` and ``run --serve``)."""
    p.add_argument(
        f"--{prefix}port",
        type=int,
        default=DEFAULT_PORT,
        help=f"TCP port of the page (default {DEFAULT_PORT}; 0 picks a free one)",
    )
    p.add_argument(
        f"--{prefix}host",
        default="127.0.0.1",
        help="address to listen on (default 127.0.0.1: this machine only)",
    )


def check_server_options(host: str, port: int) -> None:
    """Bad values are bad input; another host than this machine's gets a warning."""
    from app.cli import UsageError
    from app.viewer.server import LOCAL_HOSTS

    if not 0 <= port <= 65535:
        raise UsageError(f"--port must be 0-65535, got {port}")
    try:
        import starlette  # noqa: F401
        import uvicorn  # noqa: F401
    except ModuleNotFoundError as err:
        raise UsageError(
            f"the run's page needs the 'web' extra ({err.name} is missing): "
            "pip install 'cabletouch[web]'"
        ) from err
    if host not in LOCAL_HOSTS:
        print(
            f"cabletouch: warning: serving on {host}: anyone who can reach this machine "
            "can read the run (the page is read-only)",
            file=sys.stderr,
        )


def _view(args: argparse.Namespace) -> int:
    from app.cli import UsageError
    from app.viewer.follow import RecordError, RecordFollower
    from app.viewer.server import bind, make_app, serve

    check_server_options(args.host, args.port)
    run = Path(args.run)
    try:
        RecordFollower(run).manifest()
        if not args.live:
            RecordFollower(run).result()
    except RecordError as err:
        raise UsageError(str(err)) from err
    if not args.live:  # a finished record is read whole first: a damaged line is named, as
        from app.record.store import load_record  # `report` names it (a torn last one is not)

        load_record(run)
    try:
        sock = bind(args.host, args.port)
    except OSError as err:
        raise UsageError(f"cannot listen on {args.host}:{args.port}: {err.strerror}") from err
    host, port = sock.getsockname()[:2]
    shown = f"[{host}]" if ":" in host else host
    print(f"serving {run} at http://{shown}:{port}/  (Ctrl-C stops)", flush=True)
    serve(make_app(run, live=args.live), sock, parent_pid=args.exit_with_parent)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("view", help="show a run record in the browser")
    p.add_argument("run", help="a run record folder")
    add_server_options(p)
    p.add_argument(
        "--live",
        action="store_true",
        help="follow a record that is still being written (what run --serve does)",
    )
    p.add_argument(
        "--exit-with-parent", type=int, default=None, metavar="PID", help=argparse.SUPPRESS
    )  # run --serve: stop when that run's process is gone
    p.set_defaults(func=_view)
