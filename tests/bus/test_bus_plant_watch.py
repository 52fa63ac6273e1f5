"""The controller's watch on its plant, over real Zenoh sessions: a plant that fails says why on its
status key and then leaves, and the two can arrive in either order; the run reports the plant's own
reason, and a plant that leaves without a word is lost."""

from __future__ import annotations

import time

from quadftc.bus import codec, keys
from quadftc.bus.ctrl_node import LOST_GRACE_S, _PlantWatch
from quadftc.bus.messages import Phase, Status

FAILED = Status(k=25, t=0.5, source="plant", phase=Phase.failed, stats={"reason": "plant_error", "detail": "boom"})


def _watch_and_leave(pair, run_id: str, then_status: bool) -> _PlantWatch:
    """A plant token on one session, watched from the other; the token leaves first, then (if
    asked) the failed status follows 50 ms later, well within the grace."""
    a, b = pair
    token = b.liveliness().declare_token(keys.plant_token("rig"))
    watch = _PlantWatch(a, run_id, "rig", on_problem=lambda: None)
    time.sleep(0.2)  # the watch has seen the token (history)
    token.undeclare()
    if then_status:
        time.sleep(0.05)
        b.put(keys.status(run_id), codec.encode_status(FAILED))
    time.sleep(LOST_GRACE_S + 0.5)  # past the grace, with room for a loaded machine
    watch.close()
    return watch


def test_a_failed_status_after_the_plant_left_is_the_reason_reported(pair):
    watch = _watch_and_leave(pair, "late-status", then_status=True)
    assert watch.lost_reason == "plant_failed: plant_error: boom"


def test_a_plant_that_leaves_without_a_word_is_lost(pair):
    watch = _watch_and_leave(pair, "silent", then_status=False)
    assert watch.lost_reason == "plant_lost"
