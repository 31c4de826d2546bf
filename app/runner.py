"""One reconstruction run: configuration → cell → tree → run record.

:func:`run_reconstruction` is what ``cabletouch run`` and ``cabletouch bench``
call. It opens the run record first (so even a run that fails to build its
cell leaves a readable record), builds the cell and the tree, ticks the tree
(on the virtual clock in simulation: as fast as possible, with the robot time
reported), and writes ``result.json`` last.

Every way out is a safe stop: SIGINT, SIGTERM and SIGHUP stop the arm, retract
the pad and close the record as ``interrupted`` (the CLI exits 130 / 143 / 129);
an exception anywhere in the tick loop stops and retracts too, and the record
closes as ``failed`` with the error (exit 1).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import py_trees

from app.config import CellConfig, load_config
from app.record.store import RunRecord, default_run_dir

if TYPE_CHECKING:
    from app.cell import Cell
    from behaviours.backends import ExplorationParams

log = logging.getLogger(__name__)


@dataclass
class RunOptions:
    scene: str = "cs1_occluded"
    mode: str | None = None
    config: Path | None = None
    tree: str = "reconstruct_cables"
    out_dir: Path | None = None
    seed: int | None = None
    show_tree: bool = False
    rerun: Path | None = None
    figures: bool = True  # draw the report's figures (a sweep's runs do not)


@dataclass
class RunOutcome:
    ok: bool
    reason: str
    record_dir: Path
    result: dict | None = None
    signal: int | None = None  # the signal that interrupted the run, if one did


@dataclass
class Progress:
    """What the runner tells a watcher after each tick."""

    tick: int = 0
    robot_time_s: float = 0.0
    stage: str = ""
    endpoint: str = ""
    touches: int = 0
    tree: py_trees.trees.BehaviourTree | None = None


#: the signals a run handles like Ctrl-C (on the cell: systemd's stop, a closed terminal)
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class RunInterrupted(BaseException):
    """A stop signal arrived outside the tick loop (while building the cell, say)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class _Interrupt:
    """Turns SIGINT, SIGTERM and SIGHUP into a flag checked between ticks (never mid-tick).

    Outside the tick loop (``in_loop`` False) and on a second signal the handler raises
    :class:`RunInterrupted` at once, so the run still ends through its safe stop.
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self.in_loop = False
        self._previous: dict[int, Any] = {}

    @property
    def requested(self) -> bool:
        return self.signum is not None

    def reason(self) -> str:
        if self.signum == signal.SIGINT:
            return "interrupted by the user (SIGINT)"
        return f"interrupted by {signal.Signals(self.signum or 0).name}"

    def __enter__(self) -> _Interrupt:
        for sig in STOP_SIGNALS:
            try:
                self._previous[sig] = signal.signal(sig, self._handle)
            except ValueError:  # not the main thread (e.g. a bench worker thread)
                break
        return self

    def _handle(self, signum: int, frame: object) -> None:
        again = self.requested
        if not again:
            self.signum = signum
        if again or not self.in_loop:  # a second signal, or no loop to notice the flag
            raise RunInterrupted(signum)

    def __exit__(self, *exc: object) -> None:
        for sig, previous in self._previous.items():
            signal.signal(sig, previous)
        self._previous.clear()


def effective_config(opts: RunOptions) -> CellConfig:
    cfg = load_config(opts.config)
    if opts.mode is not None:
        cfg = cfg.with_overrides(parameters={"mode": opts.mode})
    return cfg


def scene_label(scene: str) -> str:
    p = Path(scene)
    return p.stem if p.suffix in (".yaml", ".yml") else scene


def run_reconstruction(
    opts: RunOptions,
    on_progress: Callable[[Progress], None] | None = None,
    *,
    cell_hook: Callable[[Cell], None] | None = None,
) -> RunOutcome:
    """Run the reconstruction task once and return how it ended.

    ``cell_hook`` is called with the connected cell before the tree is built
    (fault injection in tests, extra devices of a composed task).
    """
    from app.cell import build_real_cell, build_sim_cell
    from behaviours.backends import Backends
    from trees.builder import build_tree

    cfg = effective_config(opts)
    if cfg.camera.backend == "sim":  # a bad scene is bad input: refuse it before any record
        from robot.sim.scene import load_scene

        load_scene(opts.scene)
    check_tree(opts.tree)
    seed = cfg.sim.seed if opts.seed is None else int(opts.seed)
    label = scene_label(opts.scene) if cfg.camera.backend == "sim" else cfg.name
    out = Path(opts.out_dir) if opts.out_dir else default_run_dir(cfg.run.out_dir, label)
    record = RunRecord(out).open(
        {
            "scene": label,
            "scene_source": str(opts.scene),
            "mode": cfg.parameters.mode,
            "seed": seed,
            "tree": str(opts.tree),
            "config": cfg.model_dump(mode="json"),
            "config_digest": cfg.digest(),
        }
    )
    wall_start = time.perf_counter()
    recorder = _RecorderAdapter(record, None)
    cell: Cell | None = None
    status = "failed"
    reason = ""
    result: dict | None = None
    interrupt = _Interrupt().__enter__()
    try:
        record.event("stage", name="build_cell")
        cell = (
            build_sim_cell(cfg, opts.scene, seed)
            if cfg.camera.backend == "sim"
            else build_real_cell(cfg)
        )
        if cell.ground_truth is not None:
            record.save_json("ground_truth.json", cell.ground_truth)
        recorder.clock = cell.clock
        cell.connect()
        if cell_hook is not None:
            cell_hook(cell)
        backends = Backends(
            camera=cell.camera,
            motion=cell.motion,
            tactile=cell.tactile,
            clock=cell.clock,
            recorder=recorder,
            params=exploration_params(cfg),
            segmenter=make_segmenter(cfg),
            ground_truth=cell.ground_truth,
            prompt=cfg.perception.prompt,
        )
        tree = build_tree(opts.tree, backends)
        status, reason = _tick(tree, cell, cfg, record, on_progress, interrupt)
        result = _result(tree, cfg, cell, label, status, reason, time.perf_counter() - wall_start)
    except (KeyboardInterrupt, RunInterrupted) as err:
        status = "interrupted"
        reason = interrupt.reason() if interrupt.requested else "interrupted by the user"
        if cell is not None and cell.safe_stop_report is None:
            _safe_stop_quietly(cell, cfg, interrupt)
        if isinstance(err, KeyboardInterrupt) and interrupt.signum is None:
            interrupt.signum = signal.SIGINT
    except Exception as err:  # the record must say why the run ended
        log.error("run failed: %s: %s", type(err).__name__, err)
        log.debug("run failed", exc_info=True)
        status, reason = "failed", f"{type(err).__name__}: {err}"
    finally:
        interrupt.in_loop = False
        try:
            if cell is not None:
                cell.close()
        finally:
            interrupt.__exit__()
    if result is None:
        result = {
            "status": status,
            "reason": reason,
            "scene": label,
            "mode": cfg.parameters.mode,
            "cables": [],
            "metrics": None,
            "touches": 0,
            "robot_time_s": cell.clock.now() if cell and cell.simulated else None,
            "wall_time_s": time.perf_counter() - wall_start,
        }
    result = settle_result(result, recorder)
    status, reason = result["status"], result["reason"]
    if cell is not None and cell.safe_stop_report is not None:
        record.event("safe_stop", **cell.safe_stop_report)
    record.event("end", status=status, reason=reason)
    record.finish(result)
    record.close()
    _write_report(out, figures=opts.figures)
    if opts.rerun is not None:
        _write_rerun(out, opts.rerun)
    return RunOutcome(
        ok=status == "completed",
        reason=reason,
        record_dir=out,
        result=result,
        signal=interrupt.signum if status == "interrupted" else None,
    )


def settle_result(result: dict, recorder: _RecorderAdapter) -> dict:
    """The result as the record supports it: counts from the streams, no empty success.

    ``touches`` is the number of lines written to ``touches.jsonl`` (also when the
    run was interrupted or failed before the tree published its count); a run
    that ends ``completed`` with no cable model is ``failed``, with the last
    behaviour failure as the reason.
    """
    out = dict(result)
    published = out.get("touches")
    if published not in (None, 0) and published != recorder.touches:
        log.warning(
            "the tree counted %s touches, the record holds %d: the record's count is reported",
            published,
            recorder.touches,
        )
    out["touches"] = recorder.touches
    if out.get("status") == "completed" and not out.get("cables"):
        why = f" (last failure: {recorder.last_failure})" if recorder.last_failure else ""
        out["status"] = "failed"
        out["reason"] = f"no cable was reconstructed{why}"
    return out


def check_tree(name_or_path: str) -> None:
    """Refuse an XML tree that cannot be built (TreeXMLError naming file, line and node)."""
    from trees.builder import load_document, resolve_tree, validate

    validate(*load_document(resolve_tree(name_or_path)))


def _write_rerun(out: Path, rrd: Path) -> None:
    """Log the whole record (frames, clouds, touches, pad poses, splines) into a .rrd file."""
    from app.record.rerun import RerunLogger, replay_record

    logger = RerunLogger(rrd)
    try:
        replay_record(out, logger)
    except Exception as err:
        log.error("could not write the Rerun file %s: %s: %s", rrd, type(err).__name__, err)
        log.debug("rerun export failed", exc_info=True)
    finally:
        logger.close()


def _write_report(out: Path, figures: bool = True) -> None:
    try:
        from app.record.report import write_report
    except ModuleNotFoundError:
        return
    try:
        write_report(out, figures=figures)
    except Exception as err:  # a report must never turn a run into a failure
        log.error("could not write the report of %s: %s: %s", out, type(err).__name__, err)
        log.debug("report failed", exc_info=True)


def exploration_params(cfg: CellConfig) -> ExplorationParams:
    """The leaves' :class:`~behaviours.backends.ExplorationParams`, mapped by name.

    Every key of ``parameters`` and ``exploration`` fills the field of the same
    name (a ``<name>_deg`` key the field ``<name>`` in radians, a list a tuple);
    ``pad_pitch_m`` is ``tactile.pitch_m``. A key with no field, or a field no key
    fills, is a bug here, never a silent default (``tests/app/test_exploration_params``).
    """
    from behaviours.backends import ExplorationParams

    values: dict[str, Any] = {"pad_pitch_m": cfg.tactile.pitch_m}
    for section in (cfg.parameters, cfg.exploration):
        for key in type(section).model_fields:
            value = getattr(section, key)
            if key.endswith("_deg"):
                key, value = key.removesuffix("_deg"), math.radians(value)
            values[key] = tuple(value) if isinstance(value, list) else value
    fields = {f.name for f in dataclasses.fields(ExplorationParams)}
    if set(values) != fields:
        raise RuntimeError(
            "configuration keys and ExplorationParams fields differ: "
            f"keys without a field {sorted(set(values) - fields)}, "
            f"fields without a key {sorted(fields - set(values))}"
        )
    return ExplorationParams(**values)


def make_segmenter(cfg: CellConfig):
    """The configured segmentation backend as ``segment(rgb, depth_m, K, prompt)``."""
    from perception.segmenters import make_backend

    pc = cfg.perception
    if pc.segmentation == "foundation":
        return make_backend("foundation", **pc.foundation_options()).segment
    return make_backend("classical").segment


class _RecorderAdapter:
    """The leaves' ``Recorder`` over the run record; counts what it writes.

    ``touches`` is the number of touch lines written, ``last_failure`` the
    node and reason of the newest ``failure`` event (the runner's reason for a
    run that reconstructed nothing).
    """

    def __init__(self, record: RunRecord, clock: Any) -> None:
        self._r = record
        self.clock = clock
        self.touches = 0
        self.last_failure = ""

    def event(self, kind: str, **fields: Any) -> None:
        if self.clock is not None:
            fields.setdefault("t", self.clock.now())
        if kind == "failure":
            self.last_failure = f"{fields.get('node', '?')}: {fields.get('reason', '')}"
        self._r.event(kind, **fields)

    def touch(self, record: dict) -> None:
        self._r.touch(record)
        self.touches += 1

    def save_image(self, name: str, array: np.ndarray) -> None:
        a = np.asarray(array)
        if a.dtype.kind == "f" and "depth" in Path(name).name:
            self._r.save_depth(name, a)
        else:
            self._r.save_image(name, array)

    def save_cloud(self, name: str, points: np.ndarray, colors: np.ndarray | None = None) -> None:
        self._r.save_cloud(name, points, colors)

    def save_json(self, name: str, obj: Any) -> None:
        self._r.save_json(name, obj)

    def tick(self, row: dict) -> None:
        self._r.tick(row)


def _realtime(cell: Cell, cfg: CellConfig) -> bool:
    """A simulated cell with a real driver in the loop: robot time is paced to the wall."""
    return cell.simulated and (
        cfg.tactile.backend == "emulated-serial" or cfg.arm.backend == "emulated-motoros"
    )


def _tick(
    tree,
    cell: Cell,
    cfg: CellConfig,
    record: RunRecord,
    on_progress: Callable[[Progress], None] | None,
    interrupt: _Interrupt,
) -> tuple[str, str]:
    """Tick until the root finishes; returns (status, reason).

    An exception anywhere in the loop (a tick, a progress callback, the clock) stops the
    tree, stops the arm and retracts the pad before it goes on up to the caller.
    """
    try:
        return _tick_loop(tree, cell, cfg, record, on_progress, interrupt)
    except Exception:
        log.exception("the tick loop failed: stopping the arm and retracting the pad")
        interrupt.in_loop = False
        with contextlib.suppress(Exception):
            from trees.runner import stop_tree

            stop_tree(tree)
        _safe_stop_quietly(cell, cfg, interrupt)
        raise


def _tick_loop(
    tree,
    cell: Cell,
    cfg: CellConfig,
    record: RunRecord,
    on_progress: Callable[[Progress], None] | None,
    interrupt: _Interrupt,
) -> tuple[str, str]:
    from trees.runner import stop_tree
    from trees.visitors import TickLog

    tree.setup(timeout=15.0)
    TickLog(record.tick, clock=cell.clock).attach(tree)
    period = cfg.run.tick_period_s
    max_time = cfg.run.max_robot_time_s
    progress = Progress(tree=tree)
    bb = py_trees.blackboard.Client(name="runner")
    for key in ("/status/stage", "/status/endpoint", "/result/touches"):
        bb.register_key(key, access=py_trees.common.Access.READ)
    realtime = _realtime(cell, cfg)
    interrupt.in_loop = True
    if interrupt.requested:  # a signal while the tree was set up
        raise RunInterrupted(interrupt.signum or signal.SIGINT)
    t0 = cell.clock.now()
    wall0 = time.perf_counter()
    while True:
        tree.tick()
        root = tree.root.status
        progress.tick = tree.count
        progress.robot_time_s = cell.clock.now() - t0
        progress.stage = _read(bb, "/status/stage", "")
        progress.endpoint = str(_read(bb, "/status/endpoint", ""))
        progress.touches = int(_read(bb, "/result/touches", 0) or 0)
        if on_progress is not None:
            on_progress(progress)
        if root == py_trees.common.Status.SUCCESS:
            return "completed", ""
        if root == py_trees.common.Status.FAILURE:
            return "failed", _failure_reason(tree)
        if interrupt.requested:
            interrupt.in_loop = False
            stop_tree(tree)
            _safe_stop(cell, cfg)
            return "interrupted", interrupt.reason()
        if progress.robot_time_s > max_time:
            stop_tree(tree)
            _safe_stop(cell, cfg)
            return "failed", f"robot time limit of {max_time} s reached"
        if not cell.simulated:
            cell.clock.sleep(period)
            continue
        cell.clock.advance(period)
        if realtime:  # a real driver in the loop: robot time may not run ahead of the wall
            ahead = (cell.clock.now() - t0) - (time.perf_counter() - wall0)
            if ahead > 0:
                time.sleep(ahead)


def _read(bb, key: str, default: Any) -> Any:
    try:
        return bb.get(key)
    except KeyError:
        return default


def _failure_reason(tree) -> str:
    """The feedback of the deepest failed behaviour: the tree's reason for failing."""
    reason = ""
    for node in tree.root.iterate():
        if node.status == py_trees.common.Status.FAILURE and node.feedback_message:
            reason = f"{node.name}: {node.feedback_message}"
    return reason or f"{tree.root.name} failed"


def _wait(cell: Cell, cfg: CellConfig, done: Callable[[], bool], max_robot_s: float) -> bool:
    """Let robot time pass (virtual clock, paced to the wall when a real driver is in the
    loop; the wall clock on the cell) until ``done()`` or ``max_robot_s``."""
    period = cfg.run.tick_period_s
    realtime = _realtime(cell, cfg)
    for _ in range(max(1, int(max_robot_s / period))):
        if done():
            return True
        if not cell.simulated:
            cell.clock.sleep(period)
            continue
        cell.clock.advance(period)
        if realtime:
            time.sleep(period)
    return done()


def _safe_stop(cell: Cell, cfg: CellConfig) -> None:
    """Stop the arm, let it come to rest, then lift the pad straight up by the safe height."""
    try:
        cell.arm.stop()
    except Exception:
        log.exception("arm stop failed")
    # a simulated arm comes exactly to rest; fed-back joints of a controller carry noise
    still = 1e-6 if cell.simulated and cfg.arm.backend == "sim" else 1e-3

    def at_rest() -> bool:
        return float(np.abs(cell.arm.joint_velocities()).max()) < still

    try:
        _wait(cell, cfg, at_rest, 20.0)
        pose = cell.kinematics.fk(cell.arm.joint_positions(), "pad")
        pose[:3, 3] += np.array([0.0, 0.0, cfg.exploration.safe_height_m])
        handle = cell.motion.move_linear(pose, "pad")
        _wait(cell, cfg, handle.done, 20.0)
        _wait(cell, cfg, at_rest, 2.0)
        speed = float(np.abs(cell.arm.joint_velocities()).max())
        cell.safe_stop_report = {"retract": handle.result().status, "max_joint_speed": speed}
        log.info("after the stop the pad retracted: %s", handle.result().status)
    except Exception as err:
        log.exception("retract after the stop failed")
        cell.safe_stop_report = {"retract": "failed", "error": f"{type(err).__name__}: {err}"}


def _safe_stop_quietly(cell: Cell, cfg: CellConfig, interrupt: _Interrupt) -> None:
    """:func:`_safe_stop` where a further stop signal must not cut it short."""
    interrupt.in_loop = True  # a signal now only sets the flag
    try:
        _safe_stop(cell, cfg)
    finally:
        interrupt.in_loop = False


def _result(
    tree, cfg: CellConfig, cell: Cell, scene: str, status: str, reason: str, wall_time_s: float
) -> dict:
    bb = py_trees.blackboard.Client(name="runner-result")
    for key in ("/result/cables", "/result/metrics", "/result/touches"):
        bb.register_key(key, access=py_trees.common.Access.READ)
    cables = _read(bb, "/result/cables", []) or []
    return {
        "status": status,
        "reason": reason,
        "scene": scene,
        "mode": cfg.parameters.mode,
        "cables": cables,
        "metrics": _read(bb, "/result/metrics", None),
        "touches": int(_read(bb, "/result/touches", 0) or 0),
        "robot_time_s": cell.clock.now() if cell.simulated else None,
        "wall_time_s": wall_time_s,
        "ticks": tree.count,
    }
