"""tighten_timer_slack: the calling thread's timer slack, and only that thread's."""

import sys
import threading

import pytest

from robot.timer_slack import tighten_timer_slack, timer_slack_ns

linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl is Linux's")


@linux
def test_a_thread_tightens_its_own_slack_only():
    before = timer_slack_ns()
    seen = {}

    def reader():
        seen["took"] = tighten_timer_slack()
        seen["slack"] = timer_slack_ns()
        seen["set_to"] = tighten_timer_slack(5000), timer_slack_ns()

    t = threading.Thread(target=reader)
    t.start()
    t.join()
    assert seen == {"took": True, "slack": 1, "set_to": (True, 5000)}
    assert timer_slack_ns() == before  # the caller's thread keeps its own


def test_a_slack_below_one_nanosecond_is_refused():
    with pytest.raises(ValueError, match="timer slack must be >= 1 ns"):
        tighten_timer_slack(0)
