"""The kill switch needs a second request within its window; the first only warns."""

from __future__ import annotations

import pytest

from groundstation.flight.kill import KillSwitch


def test_single_request_only_arms_and_warns():
    switch = KillSwitch(window_s=1.0)
    assert switch.warning(0.0) == ""
    assert switch.request(10.0) is False
    assert switch.pending(10.5)
    assert switch.warning(10.5).startswith("KILL armed") and "0.5 s" in switch.warning(10.5)
    assert switch.fired == 0


def test_second_request_within_the_window_fires_once():
    switch = KillSwitch(window_s=1.0)
    assert switch.request(10.0) is False
    assert switch.request(10.9) is True
    assert switch.fired == 1
    assert switch.warning(10.9) == ""  # fired: disarmed again
    assert switch.request(11.0) is False  # a third press starts over


def test_late_confirmation_arms_afresh():
    switch = KillSwitch(window_s=1.0)
    switch.request(10.0)
    assert switch.request(11.2) is False  # too late: this is a new first request
    assert not switch.pending(12.3)
    assert switch.request(12.1) is True
    assert switch.fired == 1


def test_cancel_and_bad_window():
    switch = KillSwitch()
    switch.request(0.0)
    switch.cancel()
    assert switch.request(0.5) is False
    with pytest.raises(ValueError, match="window_s"):
        KillSwitch(window_s=0.0)
