"""The ``cabletouch`` command line.

Exit statuses: 0 the job was done, 1 the job failed (the reason is printed),
2 bad input (a configuration key, a file, an argument: named in one line, no
traceback), 130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Sequence

from app.errors import JobFailed, RecordError, UsageError

log = logging.getLogger(__name__)

__all__ = ["JobFailed", "RecordError", "UsageError", "build_parser", "main"]

# Sub-command modules: each exposes register(subparsers).
_COMMAND_MODULES = (
    "app.cli.config",
    "app.cli.run",
    "app.cli.scene",
    "app.cli.perceive",
    "app.cli.tactile",
    "app.cli.motion",
    "app.cli.tree",
    "app.cli.report",
    "app.cli.bench",
    "app.cli.sweep",
    "app.cli.view",
    "app.cli.models",
    "app.cli.cell",
    "app.cli.calibrate",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cabletouch",
        description="Visuo-tactile reconstruction of cables (simulated cell by default).",
    )
    verbosity = parser.add_mutually_exclusive_group()
    verbosity.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    verbosity.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in _COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as err:
            if err.name != name:
                raise
            continue
        module.register(sub)
    return parser


def _setup_logging(verbose: bool, quiet: bool) -> None:
    level = logging.DEBUG if verbose else logging.WARNING if quiet else logging.INFO
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s", force=True)


def bad_input_types() -> tuple[type[BaseException], ...]:
    """The project's error types that mean *bad input* (exit status 2).

    Imported here, lazily (by :func:`main` only once a command raised), so that
    ``import app.cli`` and a light command stay light, and a Ctrl-C while the
    heavy libraries load is still caught by :func:`main`.
    """
    from app.config import ConfigError
    from perception.deprojection import InvalidDepthError
    from perception.onnx_session import ModelInterfaceError
    from perception.tokenizer import TokenizerError
    from robot.sim.scene import SceneError
    from robot.suntouch import FrameShapeError
    from trees.builder import TreeXMLError

    return (
        UsageError,
        ConfigError,
        SceneError,
        TreeXMLError,
        InvalidDepthError,
        ModelInterfaceError,
        TokenizerError,
        FrameShapeError,
        FileNotFoundError,
        IsADirectoryError,
        NotADirectoryError,
    )


def _one_line(err: BaseException) -> str:
    text = str(err).strip() or type(err).__name__
    lines = text.splitlines()
    more = len(lines) - 1
    return lines[0] + (f" (and {more} more)" if more > 0 else "")


def _quiet_stdout() -> None:
    """After a broken pipe: point stdout at /dev/null so the exit flush cannot fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def main(argv: Sequence[str] | None = None) -> int:
    """Run one ``cabletouch`` command and return its exit status (the one error path).

    2: bad input (the project's loader errors, a missing input file), one line;
    1: the job failed (:class:`JobFailed`, an I/O error, any unexpected error:
    one line, the traceback only with ``-v``); 130: interrupted (also while
    starting up); a reader that closes the pipe (``| head``) ends it quietly, 0.
    """
    verbose = False
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        verbose = bool(args.verbose)
        _setup_logging(args.verbose, args.quiet)
        try:
            return int(args.func(args) or 0)
        except Exception as err:  # the error types are imported only when one is raised
            if isinstance(err, bad_input_types()):
                print(f"cabletouch: error: {_one_line(err)}", file=sys.stderr)
                return 2
            if isinstance(err, JobFailed):
                print(f"cabletouch: failed: {_one_line(err)}", file=sys.stderr)
                return 1
            raise
    except KeyboardInterrupt:
        print("cabletouch: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        _quiet_stdout()
        return 0
    except MemoryError:
        print("cabletouch: failed: out of memory", file=sys.stderr)
        return 1
    except OSError as err:
        where = f" ({err.filename})" if getattr(err, "filename", None) else ""
        print(f"cabletouch: failed: {err.strerror or err}{where}", file=sys.stderr)
        return 1
    except Exception as err:  # the contract: no traceback reaches a user
        if verbose:
            log.exception("unexpected error")
        print(
            f"cabletouch: failed: unexpected {type(err).__name__}: {_one_line(err)} "
            "(run with -v for the traceback)",
            file=sys.stderr,
        )
        return 1


def run_main() -> None:
    """Console-script entry point: :func:`main`, then a flush that a closed pipe cannot break."""
    status = main()
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        _quiet_stdout()
    sys.exit(status)


if __name__ == "__main__":
    run_main()
