"""``cabletouch tactile monitor`` and ``tactile emulate`` (app/cli/tactile.py)."""

import json
import subprocess
import sys
import time

import numpy as np
import pytest

from app.cli import main as cabletouch
from app.cli.tactile import sweeping_ridge
from robot.interfaces import TactileFrame
from robot.suntouch import SUNTouchDriver
from robot.suntouch.emulator import SUNTouchEmulator


def main(argv: list[str]) -> int:
    """``cabletouch tactile ARGV``."""
    return cabletouch(["tactile", *argv])


def test_monitor_shows_the_map_rate_and_counters(capsys):
    maps = [np.full((6, 2), 2.0)]
    with SUNTouchEmulator(source=maps) as emu:
        rc = main(["monitor", "--port", emu.path, "--duration", "0.6"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "SUNTouch tactile map" in out and "col 1" in out
    assert "0.000 (+0.000)" in out  # bias-free at rest
    for word in (
        "rate",
        "round trip",
        "timeouts",
        "garbage",
        "glitches",
        "finger-limited",
        "reconnects",
    ):
        assert word in out
    assert "link: round trip" in out and "low latency refused" in out  # a pty refuses it
    frames = int(out.rsplit("frames ", 1)[1].split()[0])
    assert frames > 100  # about 1 kHz for 0.6 s (a loaded machine gets less)


def test_monitor_warns_about_a_slow_adapter_and_names_the_fix(capsys):
    with SUNTouchEmulator(source=[np.full((6, 2), 2.0)], timing="ftdi-16ms") as emu:
        rc = main(["monitor", "--port", emu.path, "--duration", "0.3"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "warning: SUNTouch" in out and "setserial" in out and "latency_timer" in out


def test_monitor_a_finger_of_another_shape_is_bad_input_in_one_line(capsys):
    with SUNTouchEmulator(5, 5) as emu:
        rc = main(["monitor", "--port", emu.path, "--duration", "0.3"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "\n" not in err
    assert err.startswith("tactile monitor: SUNTouch ")
    assert "answers 50 bytes a poll, but --rows / --cols = 6 x 2 needs 24" in err
    assert "set --rows / --cols to 5 x 5" in err


def test_monitor_names_a_missing_port(capsys):
    assert main(["monitor", "--port", "/nonexistent/ttyUSB7", "--duration", "0.1"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == "tactile monitor: --port /nonexistent/ttyUSB7: no such device"


def test_bad_driver_arguments_are_named(capsys):
    assert main(["monitor", "--port", "", "--duration", "0.1"]) == 2
    assert "port must be a device path" in capsys.readouterr().err
    assert main(["monitor", "--port", "/dev/null", "--rate", "0", "--duration", "0.1"]) == 2
    assert "rate_hz must be > 0" in capsys.readouterr().err


def test_bad_shape_and_bad_script_are_named(tmp_path, capsys):
    assert main(["emulate", "--rows", "0"]) == 2
    assert "--rows must be in 1..32, got 0" in capsys.readouterr().err
    assert main(["emulate", "--scripted", str(tmp_path / "none.json")]) == 2
    assert "none.json: no such file" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps([[[1.0, 1.0]] * 5]))
    assert main(["emulate", "--scripted", str(bad)]) == 2
    assert "maps must have shape (N, 6, 2), got (1, 5, 2)" in capsys.readouterr().err


def test_emulate_prints_its_path_and_serves_a_script(tmp_path):
    script = tmp_path / "maps.npy"
    np.save(script, np.stack([np.full((6, 2), 1.0 + 0.001 * k) for k in range(50)]))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "app.cli",
            "tactile",
            "emulate",
            "--scripted",
            str(script),
            "--duration",
            "3",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        path = proc.stdout.readline().strip()
        assert path.endswith("ttySUNTouch")
        with SUNTouchDriver(path) as drv:
            t0 = time.monotonic()
            while not isinstance(drv.latest(), TactileFrame) and time.monotonic() - t0 < 2:
                time.sleep(0.01)
            frame = drv.latest()
        assert isinstance(frame, TactileFrame)
        assert 1.0 - 1e-3 <= frame.raw_volts.min() and frame.raw_volts.max() <= 1.05
    finally:
        proc.terminate()
        proc.wait(timeout=5)


def test_default_emulation_is_a_sweeping_ridge():
    t = {"now": 0.0}
    source = sweeping_ridge(6, 2, clock=lambda: t["now"])
    assert np.all(source() == 2.5)  # at rest first: the monitor can take its bias
    t["now"] = 2.0
    first = source()
    assert first.shape == (6, 2) and int(np.argmin(first[:, 0])) == 0
    t["now"] = 5.0  # half a sweep: the ridge is at the far end
    assert int(np.argmin(source()[:, 0])) == 5
    assert source().max() == pytest.approx(2.5, abs=0.01)
    assert source().min() == pytest.approx(1.9, abs=0.01)


def test_monitor_names_a_port_that_is_a_file_or_a_folder(tmp_path, capsys):
    (tmp_path / "ttyUSB0").write_text("not a device")
    for port in (tmp_path / "ttyUSB0", tmp_path):
        assert main(["monitor", "--port", str(port), "--duration", "0.1"]) == 2  # was 1
        err = capsys.readouterr().err
        assert err.strip() == f"tactile monitor: --port {port}: not a serial device"
