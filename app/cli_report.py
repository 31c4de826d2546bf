"""``cabletouch report RUN``: rebuild a run record's figures and ``report.html``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from app.report import write_report


def _report(args: argparse.Namespace) -> int:
    run = Path(args.run)
    if not (run / "manifest.json").is_file():
        print(f"cabletouch report: error: not a run record (no manifest.json): {run}",
              file=sys.stderr)
        return 2
    try:
        out = write_report(run, embed=args.embed)
    except OSError as err:
        print(f"cabletouch report: error: could not write the report of {run}: {err}",
              file=sys.stderr)
        return 1
    print(out)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("report", help="rebuild the figures and report.html of a run record")
    p.add_argument("run", help="run record folder (runs/<time>-<scene>)")
    p.add_argument("--embed", action="store_true",
                   help="embed the PNGs in report.html (one self-contained file)")
    p.set_defaults(func=_report)


def main(argv: list[str] | None = None) -> int:
    """Run the ``report`` sub-command alone (``python -m app.cli_report RUN``)."""
    parser = argparse.ArgumentParser(prog="cabletouch")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["report", *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
