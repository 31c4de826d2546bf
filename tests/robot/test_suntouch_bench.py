"""bench/bench_tactile.py runs and reports its figures (a smoke test, not a timing test)."""

import importlib.util
import json
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "bench" / "bench_tactile.py"


def test_bench_reports_rate_and_loss(capsys):
    spec = importlib.util.spec_from_file_location("bench_tactile", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
        module.main(["--duration", "0.3", "--in-process"])
    finally:
        sys.modules.pop(spec.name, None)
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("rate_hz", "polls", "frames", "lost_polls", "sequence_gaps", "latest_age_ms_p99"):
        assert key in result
    # one poll can straddle the snapshot that opens the window
    assert result["frames"] > 0 and result["polls"] >= result["frames"] - 1
