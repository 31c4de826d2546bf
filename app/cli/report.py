"""``cabletouch report RUN [--embed] [--rerun FILE.rrd]``: rebuild a record's report.

Redraws the figures and ``report.html``; ``--rerun`` also replays the record
(frames, clouds, touches, pad poses, curves) into a Rerun recording.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _report(args: argparse.Namespace) -> int:
    from app.record.report import write_report  # matplotlib: only when a report is drawn

    run = Path(args.run)
    if not (run / "manifest.json").is_file():
        print(
            f"cabletouch report: error: not a run record (no manifest.json): {run}", file=sys.stderr
        )
        return 2
    logger = None
    if args.rerun is not None:
        from app.record.rerun import RerunLogger, RerunUnavailable

        if Path(args.rerun).suffix != ".rrd":
            print(
                f"cabletouch report: error: --rerun file must end in .rrd: {args.rerun}",
                file=sys.stderr,
            )
            return 2
        try:
            logger = RerunLogger(args.rerun, sdk=getattr(args, "rerun_sdk", None))
        except RerunUnavailable as err:
            print(f"cabletouch report: error: {err}", file=sys.stderr)
            return 2
    try:
        out = write_report(run, embed=args.embed)
        if logger is not None:
            from app.record.rerun import replay_record

            with logger:
                counts = replay_record(run, logger)
            print(f"{args.rerun}: " + ", ".join(f"{v} {k}" for k, v in counts.items()))
    except OSError as err:
        print(
            f"cabletouch report: error: could not write the report of {run}: {err}", file=sys.stderr
        )
        return 1
    print(out)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("report", help="rebuild the figures and report.html of a run record")
    p.add_argument("run", help="run record folder (runs/<time>-<scene>)")
    p.add_argument(
        "--embed",
        action="store_true",
        help="embed the PNGs in report.html (one self-contained file)",
    )
    p.add_argument(
        "--rerun",
        default=None,
        metavar="FILE.rrd",
        help="also replay the record into a Rerun file (optional extra 'viz')",
    )
    p.set_defaults(func=_report)
