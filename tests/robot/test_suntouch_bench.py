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
        module.main(["--duration", "0.3", "--in-process", "--modes", "low-latency,chunked"])
    finally:
        sys.modules.pop(spec.name, None)
    results = [json.loads(line) for line in capsys.readouterr().out.strip().splitlines()]
    assert [r["mode"] for r in results] == ["low-latency", "chunked"]
    for result in results:
        for key in (
            "rate_hz",
            "polls",
            "frames",
            "lost_polls",
            "sequence_gaps",
            "bias_s",
            "finger_limited",
            "round_trip_ms_connect",
            "latest_age_ms_p99",
        ):
            assert key in result
        # one poll can straddle the snapshot that opens the window
        assert result["frames"] > 0 and result["polls"] >= result["frames"] - 1
        assert result["bias_ok"] and result["bias_s"] > 0


def test_compare_exports_the_other_revisions_driver_beside_this_bench(tmp_path):
    spec = importlib.util.spec_from_file_location(
        "compare_tactile", SCRIPT.with_name("compare_tactile.py")
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    tree = module.export("HEAD", tmp_path)
    assert (tree / "robot" / "suntouch" / "driver.py").is_file()
    assert (tree / "bench" / "bench_tactile.py").read_text() == SCRIPT.read_text()
    assert not (tree / "tests").exists()
    assert module.main(["--before", "HEAD", "--rounds", "0"]) == 2
