"""``cabletouch sweep SPEC.yaml``: a study of scenes x modes x arms, resumable; and
``cabletouch sweep report DIR``: its Markdown summary with intervals and plots."""

from __future__ import annotations

import argparse
import datetime as _dt
import sys
from pathlib import Path

from app.sweep.engines import ENGINES, EngineError, make_engine


def _err(msg: str) -> int:
    print(f"cabletouch sweep: error: {msg}", file=sys.stderr)
    return 2


def _default_out(spec_path: str) -> Path:
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    return Path("runs") / f"sweep-{Path(spec_path).stem}-{stamp}"


def _report(args: argparse.Namespace) -> int:
    from app.sweep.report import ReportError, write_report
    from app.sweep.table import DamagedTableError

    if not args.dir:
        return _err("sweep report needs the sweep's folder: cabletouch sweep report DIR")
    try:
        md = write_report(Path(args.dir))
    except (ReportError, DamagedTableError) as err:
        return _err(str(err))
    print(f"wrote {md}")
    return 0


def _sweep(args: argparse.Namespace, worker=None) -> int:
    try:
        from app.sweep.runner import run_spec
    except ImportError as err:  # the results table is Parquet
        return _err(
            f"the sweep's results table needs {err.name}: pip install 'cabletouch[cluster]'"
        )

    if args.spec == "report":
        return _report(args)
    from app.sweep.spec import SpecError, load_spec  # pydantic and the configuration

    if args.dir:
        return _err(f"unexpected argument {args.dir!r} (the folder is --out DIR)")
    if args.resume and not args.out:
        return _err("--resume needs the sweep's folder: --out DIR")
    if args.retry_failed and not args.resume:
        return _err("--retry-failed goes with --resume")
    try:
        spec = load_spec(args.spec)
        engine = make_engine(args.engine, args.address, args.workers)
    except (SpecError, EngineError) as err:
        return _err(str(err))
    out = Path(args.out) if args.out else _default_out(args.spec)
    kwargs = {} if worker is None else {"worker": worker}
    try:
        outcome = run_spec(
            spec,
            out,
            engine,
            resume=args.resume,
            retry_failed=args.retry_failed,
            show_progress=False if args.no_progress else None,
            **kwargs,
        )
    except SpecError as err:
        return _err(str(err))
    except EngineError as err:
        print(f"cabletouch sweep: {err}", file=sys.stderr)
        return 1
    print(
        f"{outcome.planned} run(s) planned, {outcome.skipped} already in the table, "
        f"{outcome.ran} ran ({outcome.failed} failed); rows in {out / 'rows'}"
    )
    for e in outcome.errors:
        print(f"  {e['id']}: {e['status']}: {e['reason']}", file=sys.stderr)
    return 1 if outcome.errors else 0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "sweep",
        help="run a sweep spec (scenes x modes x arms) locally or on Ray; "
        "'sweep report DIR' summarises one",
        description="cabletouch sweep SPEC.yaml [--engine local|ray] [--address ADDR] "
        "[--out DIR] [--resume]   |   cabletouch sweep report DIR",
    )
    p.add_argument("spec", metavar="SPEC.yaml|report", help="the sweep spec, or 'report'")
    p.add_argument(
        "dir", nargs="?", default=None, metavar="DIR", help="with 'report': the sweep's folder"
    )
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default="local",
        help="local (a process pool, default) or ray (extra [cluster])",
    )
    p.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        help="ray: 'auto' or ray://host:port joins a cluster; none starts a local Ray on 127.0.0.1",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=2,
        metavar="N",
        help="worker processes (local) or CPUs of a started local Ray (default 2)",
    )
    p.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="the sweep's folder (default runs/sweep-<spec>-<UTC time>)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="go on with --out DIR: skip the runs its table already holds",
    )
    p.add_argument(
        "--retry-failed",
        action="store_true",
        help="with --resume: run again the jobs whose row is 'failed'",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress line")
    p.set_defaults(func=_sweep)
