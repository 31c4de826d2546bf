"""``cabletouch render`` and ``cabletouch replay``: look at trees and recorded tick logs.

* ``render TREE [--format ascii|unicode|dot|svg|png] [--out FILE]`` -- TREE is a
  tree name of ``trees/`` or the path of an XML file; text and dot go to stdout
  unless ``--out`` is given; svg/png need ``--out`` (and Graphviz's ``dot``).
* ``replay RUN [--step]`` -- RUN is a run folder (its ``ticks.jsonl``) or a tick
  log; prints the tree with statuses for every logged tick (``--step``: wait
  for Enter between ticks, ``q`` + Enter stops).

Exit status: 0 ok, 1 the job failed, 2 bad input (one-line error).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from app.errors import RecordError
from app.record.store import read_jsonl
from trees.display import FORMATS, render, replay_frames


def _error(msg: str, code: int) -> int:
    print(f"cabletouch: error: {msg}", file=sys.stderr)
    return code


def render_command(args: argparse.Namespace) -> int:
    if args.format in ("svg", "png") and not args.out:
        return _error(f"--format {args.format} needs --out FILE", 2)
    from behaviours.backends import Backends  # every leaf and backend of the project
    from trees.builder import TreeXMLError, build_tree

    try:
        tree = build_tree(args.tree, Backends.offline())
    except FileNotFoundError as e:
        return _error(str(e), 2)
    except TreeXMLError as e:
        return _error(str(e).splitlines()[0], 2)
    try:
        data = render(tree.root, args.format, args.out)
    except (OSError, subprocess.SubprocessError, AssertionError) as e:
        return _error(f"rendering {args.format} failed: {e}", 1)
    if args.out:
        print(f"wrote {args.out}")
    elif isinstance(data, str):
        print(data)
    return 0


_TICK_FIELDS = {"changed": list, "visited": list, "writes": dict, "tick": int}


def check_tick_log(path: Path) -> None:
    """Refuse a tick log whose lines are not the tick records ``replay`` draws.

    Every line must be a JSON object (a torn last line is allowed), the tree
    line must hold a list of node objects and every tick line its fields with
    their types; :class:`RecordError` names ``file:line`` otherwise.
    """
    rows, _ = read_jsonl(path)
    for row in rows:
        kind = row.get("kind")
        where = f"{path}: tick {row.get('tick', '?')}"
        if kind == "tree":
            nodes = row.get("nodes")
            if not isinstance(nodes, list) or not all(isinstance(n, dict) for n in nodes):
                raise RecordError(f"{path}: the tree line's nodes are not a list of objects")
        elif kind == "tick":
            for key, typ in _TICK_FIELDS.items():
                if not isinstance(row.get(key), typ):
                    raise RecordError(f"{where}: {key!r} is missing or not a {typ.__name__}")


def replay_command(args: argparse.Namespace) -> int:
    log_path = Path(args.run)
    log_path = log_path / "ticks.jsonl" if log_path.is_dir() else log_path
    try:
        if log_path.is_file():
            check_tick_log(log_path)
        frames = replay_frames(args.run)
        first = next(frames, None)
    except (FileNotFoundError, ValueError) as e:
        return _error(str(e).splitlines()[0], 2)
    except (KeyError, TypeError, AttributeError) as e:
        return _error(f"{log_path}: damaged tick log ({type(e).__name__}: {e})", 2)
    if first is None:
        print("the tick log has no ticks")
        return 0
    print(first)
    count = 1
    for frame in _checked(frames, log_path):
        if args.step:
            try:
                answer = input("-- Enter: next tick, q: quit -- ")
            except EOFError:
                answer = "q"
            if answer.strip().lower().startswith("q"):
                break
        else:
            print()
        print(frame)
        count += 1
    print(f"\n{count} ticks shown")
    return 0


def _checked(frames, log_path: Path):
    """The frames, a damaged tick found on the way becoming a RecordError naming the log."""
    try:
        yield from frames
    except (KeyError, TypeError, AttributeError, ValueError) as e:
        raise RecordError(f"{log_path}: damaged tick log ({type(e).__name__}: {e})") from None


def register(subparsers: argparse._SubParsersAction) -> None:
    r = subparsers.add_parser("render", help="draw a behaviour tree (XML of trees/ or a file)")
    r.add_argument("tree", help="a tree name of trees/ (e.g. reconstruct_cables) or an XML path")
    r.add_argument("--format", choices=FORMATS, default="unicode")
    r.add_argument("--out", help="write to FILE instead of stdout (required for svg, png)")
    r.set_defaults(func=render_command)
    p = subparsers.add_parser("replay", help="step through a recorded tick log")
    p.add_argument("run", help="a run folder (with ticks.jsonl) or a ticks.jsonl file")
    p.add_argument("--step", action="store_true", help="wait for Enter between ticks")
    p.set_defaults(func=replay_command)
