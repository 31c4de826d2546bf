"""Issue 13's contract on ``calibrate``, ``cell check`` and ``view`` (added after it): a bad
input is one line, exit 2, before any work, and leaves nothing behind."""

from __future__ import annotations

import pytest
import yaml

from app.cli import main
from app.record.store import RunRecord


def _one_line(err: str) -> str:
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("cabletouch")]
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize("which", ["hand-eye", "tactile"])
def test_calibrate_refuses_a_folder_as_out_before_calibrating(tmp_path, capsys, which):
    assert main(["calibrate", which, "--out", str(tmp_path)]) == 2
    captured = capsys.readouterr()
    assert "is a folder: give the overlay's file name" in _one_line(captured.err)
    assert "views" not in captured.out and "presses" not in captured.out  # nothing ran
    assert (
        list(tmp_path.iterdir()) == [] and not tmp_path.with_name(tmp_path.name + ".tmp").exists()
    )


@pytest.mark.parametrize(
    ("sections", "fragment"),
    [
        (
            {"tactile": {"backend": "real"}},
            "tactile.backend 'real' does not go with camera.backend 'sim'",
        ),
        ({"arm": {"backend": "real"}}, "arm.backend 'real' does not go with camera.backend 'sim'"),
        (
            {"camera": {"backend": "real"}, "arm": {"backend": "real"}},
            "tactile.backend 'sim' does not go with camera.backend 'real'",
        ),
    ],
    ids=["real-pad-in-sim", "real-arm-in-sim", "sim-pad-on-real"],
)
def test_a_mix_of_simulated_and_real_backends_is_refused_at_load(
    tmp_path, capsys, sections, fragment
):
    cfg = tmp_path / "mix.yaml"
    cfg.write_text(yaml.safe_dump(sections))
    assert main(["cell", "check", "--config", str(cfg)]) == 2  # was exit 1 "unexpected ValueError"
    assert fragment in _one_line(capsys.readouterr().err)
    assert main(["config", "check", str(cfg)]) == 2
    assert fragment in capsys.readouterr().err


def test_view_of_a_damaged_record_names_the_line(tmp_path, capsys):
    out = tmp_path / "run"
    with RunRecord(out).open({"scene": "x"}) as rec:
        rec.event("stage", name="a")
        rec.finish({"status": "completed", "reason": "", "cables": [], "touches": 0})
    with open(out / "events.jsonl", "ab") as fh:
        fh.write(b'\x8a\x00garbage\n{"kind": "end"}\n')
    assert main(["view", str(out), "--port", "0"]) == 2  # was: served the record, lines skipped
    assert "events.jsonl:2: not a JSON line" in _one_line(capsys.readouterr().err)
