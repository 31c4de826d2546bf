"""``cabletouch run``: one full reconstruction (the simulated cell by default)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from app.cli.view import add_server_options, check_server_options

if TYPE_CHECKING:  # the runner (and the whole cell) is imported when a run starts
    from rich.table import Table
    from rich.text import Text

    from app.runner import Progress, RunOptions


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="reconstruct the cables of a scene (simulated cell by default)")
    p.add_argument(
        "--scene",
        default="cs1_occluded",
        help="built-in scene name or scene YAML (default: cs1_occluded)",
    )
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        help="cell configuration YAML (default: config/cell.sim.yaml)",
    )
    p.add_argument(
        "--mode",
        choices=("paper", "default"),
        default=None,
        help="method (default: the configuration's, 'default')",
    )
    p.add_argument(
        "--tree",
        default="reconstruct_cables",
        help="tree name in trees/ or an XML file (default: reconstruct_cables)",
    )
    p.add_argument("--out", type=Path, default=None, help="run record folder")
    p.add_argument("--seed", type=int, default=None, help="random seed of the simulated cell")
    p.add_argument("--show-tree", action="store_true", help="show the live tree while it runs")
    p.add_argument(
        "--no-figures",
        dest="figures",
        action="store_false",
        help="write report.html without its figures (faster; `cabletouch report RUN` draws them)",
    )
    p.add_argument(
        "--rerun",
        type=Path,
        default=None,
        help="also log the run to a Rerun .rrd file (extra 'viz')",
    )
    p.add_argument(
        "--serve",
        action="store_true",
        help="watch the run live in the browser (see `cabletouch view`)",
    )
    add_server_options(p)
    p.add_argument(
        "--serve-linger",
        type=float,
        default=None,
        metavar="S",
        help="with --serve: keep the page up S seconds after the run (default: until Ctrl-C)",
    )
    p.set_defaults(func=_run)


def _progress_view(pr: Progress, show_tree: bool) -> Text:
    from rich.text import Text

    line = Text.assemble(
        ("tick ", "dim"),
        f"{pr.tick:6d}  ",
        ("robot time ", "dim"),
        f"{pr.robot_time_s:7.1f} s  ",
        ("stage ", "dim"),
        (f"{pr.stage or '-':<18}", "bold"),
        ("endpoint ", "dim"),
        f"{pr.endpoint or '-':<8} ",
        ("touches ", "dim"),
        f"{pr.touches}",
    )
    if not show_tree or pr.tree is None:
        return line
    import py_trees

    tree_txt = py_trees.display.unicode_tree(pr.tree.root, show_status=True)
    return Text.assemble(line, "\n", Text.from_ansi(tree_txt))


def summary_table(result: dict, record_dir: Path) -> Table:
    from rich.table import Table

    t = Table(title=f"cabletouch run — {result.get('scene')} ({result.get('mode')} mode)")
    t.add_column("figure")
    t.add_column("value", justify="right")
    t.add_row("status", str(result.get("status")))
    if result.get("reason"):
        t.add_row("reason", str(result["reason"]))
    t.add_row("cables", str(len(result.get("cables") or [])))
    t.add_row("touches", str(result.get("touches")))
    rt = result.get("robot_time_s")
    t.add_row("robot time", "-" if rt is None else f"{rt:.1f} s")
    t.add_row("wall time", f"{result.get('wall_time_s', 0.0):.1f} s")
    m = result.get("metrics") or {}
    for key, label, scale, unit in (
        ("icp_rmse_m", "ICP RMSE", 1000, "mm"),
        ("centerline_mean_m", "centreline mean error", 1000, "mm"),
        ("hausdorff_m", "Hausdorff", 1000, "mm"),
        ("completeness", "completeness", 100, "%"),
        ("feelable_completeness", "feelable completeness", 100, "%"),
        ("hidden_feelable_completeness", "hidden feelable completeness", 100, "%"),
        ("hidden_solid_completeness", "hidden solid completeness", 100, "%"),
    ):
        v = m.get(key)
        if v is not None:
            t.add_row(label, f"{v * scale:.2f} {unit}")
    if "topology_ok" in m:
        t.add_row("topology", "ok" if m["topology_ok"] else "wrong")
    if "topology_feelable_ok" in m:
        t.add_row("topology (ends a pad can reach)", "ok" if m["topology_feelable_ok"] else "wrong")
    t.add_row("record", str(record_dir))
    return t


def _run(args: argparse.Namespace) -> int:
    if args.rerun is not None:  # a missing optional extra is bad input, before anything runs
        from app.record.rerun import RerunUnavailable, import_rerun

        try:
            import_rerun()
        except RerunUnavailable as err:
            print(f"cabletouch: error: {err}", file=sys.stderr)
            return 2
    from app.runner import RunOptions

    opts = RunOptions(
        scene=args.scene,
        mode=args.mode,
        config=args.config,
        tree=args.tree,
        out_dir=args.out,
        seed=args.seed,
        show_tree=args.show_tree,
        rerun=args.rerun,
        figures=args.figures,
    )
    if args.serve:
        return _run_served(args, opts)
    return _run_watched(args, opts)


def _run_served(args: argparse.Namespace, opts: RunOptions) -> int:
    """The run with its page served by a child process from the first tick on."""
    from app.record.store import default_run_dir
    from app.runner import effective_config, scene_label
    from app.viewer.live import LiveView

    check_server_options(args.host, args.port)
    if args.serve_linger is not None and not args.serve_linger >= 0:
        from app.cli import UsageError

        raise UsageError(f"--serve-linger must be >= 0 seconds, got {args.serve_linger}")
    if opts.out_dir is None:
        cfg = effective_config(opts)
        label = scene_label(opts.scene) if cfg.camera.backend == "sim" else cfg.name
        opts.out_dir = default_run_dir(cfg.run.out_dir, label)
    view = LiveView(args.host, args.port)
    try:
        code = _run_watched(args, opts, on_first_tick=lambda: view.start(Path(opts.out_dir)))
        if view.process is not None:
            until = "Ctrl-C" if args.serve_linger is None else f"{args.serve_linger:g} s or Ctrl-C"
            print(f"cabletouch: the run's page stays up until {until}", file=sys.stderr, flush=True)
            view.wait(args.serve_linger)
        return code
    except KeyboardInterrupt:
        return 130
    finally:
        view.stop()


def _run_watched(
    args: argparse.Namespace, opts: RunOptions, on_first_tick: Callable[[], None] | None = None
) -> int:
    from rich.console import Console
    from rich.live import Live
    from rich.text import Text

    from app.runner import run_reconstruction

    started = [on_first_tick is None]

    def first_tick() -> None:
        if not started[0]:
            started[0] = True
            on_first_tick()  # type: ignore[misc]

    console = Console(stderr=True)
    interactive = console.is_terminal
    if interactive:
        with Live(
            Text("starting…"), console=console, refresh_per_second=8, transient=not args.show_tree
        ) as live:

            def show(pr: Progress) -> None:
                first_tick()
                live.update(_progress_view(pr, args.show_tree))

            outcome = run_reconstruction(opts, on_progress=show)
    else:
        last = {"stage": None}

        def plain(pr: Progress) -> None:
            first_tick()
            if pr.stage != last["stage"]:
                last["stage"] = pr.stage
                print(
                    f"[{pr.robot_time_s:7.1f} s robot] stage {pr.stage} "
                    f"(endpoint {pr.endpoint or '-'}, touches {pr.touches})",
                    file=sys.stderr,
                    flush=True,
                )

        outcome = run_reconstruction(opts, on_progress=plain)
    Console().print(summary_table(outcome.result or {}, outcome.record_dir))
    if outcome.ok:
        return 0
    print(
        f"cabletouch: run {outcome.result.get('status') if outcome.result else 'failed'}: "
        f"{outcome.reason}",
        file=sys.stderr,
    )
    if outcome.result and outcome.result.get("status") == "interrupted":
        return 128 + (outcome.signal or 2)  # 130 SIGINT, 143 SIGTERM, 129 SIGHUP
    return 1
