"""``cabletouch config show|check``: print or validate a cell configuration."""

from __future__ import annotations

import argparse
import sys


def _config_show(args: argparse.Namespace) -> int:
    from app.config import dump_config, load_config

    cfg = load_config(args.config)
    sys.stdout.write(dump_config(cfg))
    return 0


def _config_check(args: argparse.Namespace) -> int:
    from app.config import load_config

    cfg = load_config(args.file)
    print(f"{args.file}: ok (cell {cfg.name!r}, mode {cfg.parameters.mode}, digest {cfg.digest()})")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("config", help="show or check a cell configuration")
    csub = p.add_subparsers(dest="config_cmd", required=True)
    show = csub.add_parser("show", help="print the effective configuration")
    show.add_argument("--config", default=None, help="cell YAML (default: config/cell.sim.yaml)")
    show.set_defaults(func=_config_show)
    check = csub.add_parser("check", help="validate a configuration file")
    check.add_argument("file")
    check.set_defaults(func=_config_check)
