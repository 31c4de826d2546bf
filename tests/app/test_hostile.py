"""Issue 13, one test per finding: every bad input refused in one line, no hang,
nothing half-written, no silent merge."""

from __future__ import annotations

import json
import multiprocessing as mp
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from app.cli import main
from app.config import DEFAULT_CONFIG
from app.errors import RecordError
from app.record.store import LOCK_NAME, RunRecord, dumps, load_record
from robot.sim.scene import SCENES_DIR

DATA = Path(__file__).with_name("data")


def _strict_loads(text: str):
    def refuse(name: str):
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


def _one_line_error(err: str) -> str:
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("cabletouch")]
    assert len(lines) == 1, err
    return lines[0]


def _cfg(tmp_path: Path, **sections) -> Path:
    data = yaml.safe_load(DEFAULT_CONFIG.read_text())
    for section, fields in sections.items():
        node = data.setdefault(section, {})
        for key, value in fields.items():
            *parents, last = key.split(".")
            for p in parents:
                node = node.setdefault(p, {})
            node[last] = value
            node = data[section]
    p = tmp_path / "cell.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def _scene(tmp_path: Path, edit) -> Path:
    data = yaml.safe_load((SCENES_DIR / "cs1_clear.yaml").read_text())
    edit(data)
    p = tmp_path / "scene.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


# -- silent merge ------------------------------------------------------------
def _take(path: str, queue) -> None:
    try:
        RunRecord(path).open({"scene": "race"}).close()
        queue.put("took")
    except RecordError:
        queue.put("refused")


def test_of_racing_runs_on_one_folder_exactly_one_takes_it(tmp_path):
    out = tmp_path / "run"
    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    procs = [ctx.Process(target=_take, args=(str(out), queue)) for _ in range(6)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=60)
    answers = sorted(queue.get(timeout=5) for _ in procs)
    assert answers == ["refused"] * 5 + ["took"]
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [LOCK_NAME, "manifest.json", "events.jsonl", "touches.jsonl", "ticks.jsonl"]
    )


def test_a_second_run_on_a_record_exits_2_and_touches_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    RunRecord(out).open({"scene": "first"}).close()
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    assert main(["run", "--scene", "cs1_clear", "--out", str(out)]) == 2
    assert "already holds a run record" in _one_line_error(capsys.readouterr().err)
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before


def test_out_pointing_at_a_file_or_a_taken_folder_is_refused(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["run", "--scene", "cs1_clear", "--out", str(f)]) == 2
    assert "is a file" in _one_line_error(capsys.readouterr().err)
    taken = tmp_path / "taken"
    taken.mkdir()
    (taken / LOCK_NAME).write_text("1\n")
    with pytest.raises(RecordError, match="taken by another run"):
        RunRecord(taken).open({})
    assert [p.name for p in taken.iterdir()] == [LOCK_NAME]


# -- NaN and inf pass validation ------------------------------------------------
@pytest.mark.parametrize(
    ("section", "key", "value", "fragment"),
    [
        ("safety", "workspace.min", [float("nan"), -0.35, 0.0], "safety.workspace.min.0"),
        (
            "calibration",
            "flange_T_camera.xyz",
            [0.0, float("inf"), 0.0],
            "calibration.flange_T_camera.xyz.1",
        ),
        ("calibration", "tactile.gain_m_per_V", float("nan"), "calibration.tactile.gain_m_per_V"),
        ("run", "tick_period_s", 1e-9, "run.tick_period_s"),
        ("tactile", "frame_timeout_s", 1e-7, "frame_timeout_s must be at least"),
    ],
)
def test_non_finite_and_tiny_config_numbers_exit_2_naming_the_key(
    tmp_path, capsys, section, key, value, fragment
):
    path = _cfg(tmp_path, **{section: {key: value}})
    assert main(["config", "check", str(path)]) == 2
    assert fragment in _one_line_error(capsys.readouterr().err)


@pytest.mark.parametrize(
    ("edit", "fragment"),
    [
        (
            lambda d: d["cables"][0]["control_points"][1].__setitem__(0, float("nan")),
            "cables.0.control_points.1.0",
        ),
        (lambda d: d["plane"].__setitem__("center", [float("nan"), 0.0, 0.1]), "plane.center.0"),
        (
            lambda d: d.setdefault("camera", {}).__setitem__("position", [0.42, 0.0, float("inf")]),
            "camera.position.2",
        ),
        (
            lambda d: d.setdefault("camera", {}).__setitem__("position", [0.42, 0.0, 1e9]),
            "camera.position.2",
        ),
    ],
)
def test_non_finite_scene_numbers_exit_2_at_once(tmp_path, capsys, edit, fragment):
    path = _scene(tmp_path, edit)
    out = tmp_path / "render"
    assert main(["scene", "render", str(path), "--out", str(out)]) == 2
    assert fragment in capsys.readouterr().err
    assert not out.exists()


# -- bogus success ------------------------------------------------------------
def test_a_run_that_reconstructs_nothing_fails_with_the_reason(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["run", "--scene", str(DATA / "short_cable.yaml"), "--out", str(out), "--no-figures"]
    assert main(args) == 1
    err = capsys.readouterr().err
    assert "no cable was reconstructed" in err and "Traceback" not in err
    rec = load_record(out)
    assert rec.result["status"] == "failed"
    assert rec.result["reason"].startswith("no cable was reconstructed")
    assert rec.result["touches"] == len(rec.touches)
    assert [e["status"] for e in rec.events if e["kind"] == "end"] == ["failed"]


# -- tracebacks instead of one line ------------------------------------------
def test_binary_or_empty_configuration_and_scene_exit_2(tmp_path, capsys):
    blob = tmp_path / "blob.yaml"
    blob.write_bytes(bytes(range(256)) * 4)
    assert main(["config", "check", str(blob)]) == 2
    assert "binary" in _one_line_error(capsys.readouterr().err)
    assert main(["scene", "render", str(blob), "--out", str(tmp_path / "r")]) == 2
    assert "binary" in capsys.readouterr().err
    latin = tmp_path / "latin.yaml"
    latin.write_bytes("name: caf\xe9\n".encode("latin-1"))
    assert main(["config", "check", str(latin)]) == 2
    assert "not UTF-8" in _one_line_error(capsys.readouterr().err)
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    assert main(["config", "check", str(empty)]) == 2
    assert "empty" in _one_line_error(capsys.readouterr().err)


def _record(tmp_path: Path) -> Path:
    out = tmp_path / "run"
    with RunRecord(out).open({"scene": "x", "mode": "default"}) as rec:
        rec.event("stage", name="a")
        rec.tick({"kind": "tick", "tick": 1, "changed": [], "visited": [], "writes": {}})
        rec.finish({"status": "completed", "reason": "", "cables": [], "touches": 0})
    return out


@pytest.mark.parametrize(
    ("name", "content", "fragment"),
    [
        ("result.json", "{not json", "result.json: damaged"),
        ("result.json", "[1, 2]", "result.json: damaged (a JSON list"),
        ("manifest.json", "\x00\x01\x02", "manifest.json: damaged"),
        ("ticks.jsonl", '{"kind": "tick"}\n[1]\n{"kind": "tick"}\n', "ticks.jsonl:2"),
        ("events.jsonl", 'garbage\n{"kind": "end"}\n', "events.jsonl:1"),
    ],
)
def test_report_on_a_damaged_record_exits_2_and_leaves_no_stale_report(
    tmp_path, capsys, name, content, fragment
):
    run = _record(tmp_path)
    (run / "report.html").write_text("<p>completed</p>")
    (run / "figures").mkdir()
    (run / "figures" / "spline.png").write_bytes(b"old")
    (run / name).write_text(content)
    assert main(["report", str(run)]) == 2
    assert fragment in _one_line_error(capsys.readouterr().err)
    assert not (run / "report.html").exists()
    assert not (run / "figures" / "spline.png").exists()


def test_a_torn_last_line_is_still_read(tmp_path):
    run = _record(tmp_path)
    with open(run / "events.jsonl", "a") as fh:
        fh.write('{"kind": "to')
    rec = load_record(run)
    assert rec.torn_lines == {"events": 1} and rec.events[0]["kind"] == "stage"


@pytest.mark.parametrize(
    "content",
    [
        '{"kind": "tree", "nodes": []}\n[1, 2]\n3\n',
        '{"kind": "tree", "nodes": [1]}\n',
        '{"kind": "tree", "nodes": []}\n{"kind": "tick", "tick": 1, "changed": 5}\n',
    ],
)
def test_replay_of_ticks_that_are_json_but_not_tick_objects_exits_2(tmp_path, capsys, content):
    log = tmp_path / "ticks.jsonl"
    log.write_text(content)
    assert main(["replay", str(log)]) == 2
    assert "ticks.jsonl" in _one_line_error(capsys.readouterr().err)


def test_ctrl_c_while_starting_exits_130_quietly(monkeypatch, capsys):
    import app.cli as cli

    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "build_parser", interrupted)
    assert cli.main(["scene", "list"]) == 130
    assert capsys.readouterr().err.strip() == "cabletouch: interrupted"


def test_a_closed_pipe_ends_quietly():
    code = (
        "import sys; sys.argv = ['cabletouch', 'scene', 'list']; "
        "from app.cli import run_main; run_main()"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        cwd=Path(__file__).parents[2],
    )
    proc.stdout.read(1)  # the first byte, then the reader goes away (as `| head -c 1` does)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0
    assert "Traceback" not in err and "BrokenPipe" not in err


def test_an_unexpected_error_is_one_line_with_status_1(monkeypatch, capsys):
    import app.cli.config as cli_config

    def boom(args):
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(cli_config, "_config_show", boom)
    assert main(["config", "show"]) == 1
    line = _one_line_error(capsys.readouterr().err)
    assert "ZeroDivisionError" in line and "-v" in line


# -- perceive: wrong input read as right ---------------------------------------
@pytest.fixture()
def images(tmp_path):
    h, w = 48, 64
    rgb = np.full((h, w, 3), 180, np.uint8)
    mask = np.zeros((h, w), np.uint8)
    mask[20:24, 5:60] = 255
    cv2.imwrite(str(tmp_path / "rgb.png"), rgb)
    cv2.imwrite(str(tmp_path / "mask.png"), mask)
    cv2.imwrite(str(tmp_path / "white.png"), np.full((h, w), 255, np.uint8))
    depth_mm = np.full((h, w), 500, np.uint16)
    cv2.imwrite(str(tmp_path / "depth.png"), depth_mm)
    np.save(tmp_path / "mm.npy", depth_mm)
    np.save(tmp_path / "bool.npy", depth_mm > 0)
    np.save(tmp_path / "complex.npy", depth_mm.astype(complex))
    np.save(tmp_path / "mm_float.npy", depth_mm.astype(np.float32))
    good = {"fx": 45.0, "fy": 45.0, "cx": 31.5, "cy": 23.5}
    for name, fx in (("k", 45.0), ("k0", 0.0), ("knan", float("nan")), ("kabc", "abc")):
        (tmp_path / f"{name}.json").write_text(json.dumps({**good, "fx": fx}))
    return tmp_path


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--depth", "{d}/mm.npy", "--intrinsics", "{d}/k.json"], "dtype uint16"),
        (["--depth", "{d}/bool.npy", "--intrinsics", "{d}/k.json"], "dtype bool"),
        (["--depth", "{d}/complex.npy", "--intrinsics", "{d}/k.json"], "dtype complex128"),
        (["--depth", "{d}/mm_float.npy", "--intrinsics", "{d}/k.json"], "not metres"),
        (["--depth", "{d}/depth.png", "--intrinsics", "{d}/k0.json"], "k0.json: fx must be in"),
        (
            ["--depth", "{d}/depth.png", "--intrinsics", "{d}/knan.json"],
            "knan.json: fx must be fin",
        ),
        (
            ["--depth", "{d}/depth.png", "--intrinsics", "{d}/kabc.json"],
            "kabc.json: fx must be a n",
        ),
        (["--mask", "{d}/white.png"], "white.png: 100 % of the pixels are cable"),
    ],
)
def test_perceive_refuses_wrong_arrays_and_intrinsics_naming_them(images, capsys, args, fragment):
    argv = [
        "perceive",
        "--rgb",
        f"{images}/rgb.png",
        *(a.format(d=images) for a in args),
        "--out",
        f"{images}/out.json",
    ]
    assert main(argv) == 2
    assert fragment in _one_line_error(capsys.readouterr().err)
    assert not (images / "out.json").exists()


def test_perceive_out_is_strict_json_written_whole(images, capsys):
    out = images / "out.json"
    assert (
        main(
            [
                "perceive",
                "--rgb",
                f"{images}/rgb.png",
                "--mask",
                f"{images}/mask.png",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    doc = _strict_loads(out.read_text())
    assert set(doc) == {"cables", "timings_ms", "message"}
    assert [p.name for p in images.iterdir() if p.name.endswith(".tmp")] == []


# -- partial output --------------------------------------------------------------
def test_a_render_that_fails_half_way_leaves_nothing(tmp_path, monkeypatch, capsys):
    import robot.sim.ground_truth

    def broken(*a, **k):
        raise RuntimeError("ground truth failed")

    # scene render imports it when it renders
    monkeypatch.setattr(robot.sim.ground_truth, "compute_ground_truth", broken)
    out = tmp_path / "render"
    assert main(["scene", "render", "cs1_clear", "--out", str(out)]) == 1
    assert "ground truth failed" in _one_line_error(capsys.readouterr().err)
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


# -- minor -------------------------------------------------------------------------
def test_records_are_strict_json(tmp_path):
    out = tmp_path / "run"
    with RunRecord(out).open({"scene": "x", "limit": float("inf")}) as rec:
        rec.event("touch", indicator=float("nan"), pose=np.array([1.0, np.nan]))
        rec.save_json("extra.json", {"v": np.float32("nan")})
        rec.finish({"status": "completed", "metrics": {"icp_rmse_m": float("nan")}})
    for f in ("manifest.json", "extra.json", "result.json"):
        _strict_loads((out / f).read_text())
    event = _strict_loads((out / "events.jsonl").read_text().splitlines()[0])
    assert event == {"kind": "touch", "indicator": None, "pose": [1.0, None]}
    assert _strict_loads((out / "result.json").read_text())["metrics"] == {"icp_rmse_m": None}
    assert dumps({"a": (1, float("-inf"))}) == '{"a": [1, null]}'


def test_touch_counts_come_from_the_stream_also_when_interrupted(tmp_path):
    from app.runner import _RecorderAdapter, settle_result

    rec = RunRecord(tmp_path / "run").open({})
    adapter = _RecorderAdapter(rec, None)
    for i in range(3):
        adapter.touch({"i": i})
    interrupted = {"status": "interrupted", "reason": "SIGINT", "cables": [], "touches": 0}
    settled = settle_result(interrupted, adapter)
    assert settled["touches"] == 3 and settled["status"] == "interrupted"
    adapter.event("failure", node="Sort", reason="too short")
    done = settle_result({"status": "completed", "reason": "", "cables": [], "touches": 3}, adapter)
    assert done["status"] == "failed"
    assert done["reason"] == "no cable was reconstructed (last failure: Sort: too short)"
    rec.close()
    assert len(load_record(tmp_path / "run").touches) == 3


def test_tactile_emulate_stopped_by_sigterm_removes_its_folder():
    import signal

    proc = subprocess.Popen(
        [sys.executable, "-m", "app.cli", "tactile", "emulate"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=Path(__file__).parents[2],
    )
    try:
        pty_link = Path(proc.stdout.readline().strip())
        assert pty_link.parent.is_dir() and pty_link.parent.name.startswith("suntouch-")
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "Traceback" not in proc.stderr.read()
    assert not pty_link.parent.exists()


# -- every float of every section, new ones included -----------------------------------
def _float_fields(model, prefix=()):
    """(key path, default) of every float-valued field of a pydantic model, recursively."""
    from pydantic import BaseModel

    for name, field in model.model_fields.items():
        ann, default = field.annotation, field.default
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            yield from _float_fields(ann, (*prefix, name))
        elif isinstance(default, float) or (
            isinstance(default, tuple)
            and default
            and all(isinstance(x, int | float) for x in default)
        ):
            yield (*prefix, name), default


def _nested(path, value):
    data = value
    for key in reversed(path):
        data = {key: data}
    return data


def _poison(default, bad):
    return [bad, *default[1:]] if isinstance(default, tuple) else bad


CONFIG_FLOATS = list(_float_fields(__import__("app.config").config.CellConfig))


@pytest.mark.parametrize("bad", [float("nan"), float("inf")], ids=["nan", "inf"])
def test_every_float_of_the_configuration_refuses_non_finite_values(bad):
    from app.config import ConfigError, validate_config

    assert len(CONFIG_FLOATS) >= 45  # the walk sees the whole schema
    for path, default in CONFIG_FLOATS:
        with pytest.raises(ConfigError) as err:
            validate_config(_nested(path, _poison(default, bad)), source="c.yaml")
        assert "c.yaml: " + ".".join(path) in str(err.value), path


def test_every_float_of_a_scene_refuses_non_finite_values():
    from robot.sim.scene import Scene, SceneError, scene_from_dict

    base = yaml.safe_load((SCENES_DIR / "cs1_clear.yaml").read_text())
    paths = [(p, d) for p, d in _float_fields(Scene)]
    assert len(paths) > 25
    for path, default in paths:
        data = json.loads(json.dumps(base))
        node = data
        for key in path[:-1]:
            node = node.setdefault(key, {})
        node[path[-1]] = _poison(default, float("nan"))
        with pytest.raises(SceneError) as err:
            scene_from_dict(data, "s.yaml")
        assert "s.yaml: " + ".".join(path) in str(err.value), path
