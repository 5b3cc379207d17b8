"""``gs fly`` refuses what it cannot fly before anything starts: one line naming the option."""

from __future__ import annotations

import pytest

from groundstation.cli import main
from groundstation.hands.sources.base import Availability
from groundstation.hands.sources.leap import LeapSource


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["--sitl", "2", "--input", "wand"], "argument --input: 'wand' is not an input"),
        (["--sitl", "2", "--input", "synthetic"], "hands need an operator profile (--profile NAME)"),
        (["--sitl", "2", "--input", "leap", "--profile", "example"], "argument --input leap: not available here"),
        (["--sitl", "2", "--input", "synthetic:nobody", "--profile", "example"], "unknown subject"),
        (["--sitl", "2", "--input", "replay:", "--profile", "example"], "expected a recording file"),
        (["--sitl", "2", "--input", "replay:/no/such.jsonl", "--profile", "example"], "/no/such.jsonl"),
        (["--sitl", "2", "--profile", "nobody"], "profile 'nobody'"),
        (["--sitl", "2", "--report", "r.json"], "argument --report: reports come from --headless flights"),
        (["--sitl", "0"], "argument --sitl: expected 1..254 drones"),
    ],
)
def test_flight_screen_options_are_checked_first(argv, expected, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(LeapSource, "availability", classmethod(lambda cls: Availability(False, "no bindings")))
    with pytest.raises(SystemExit) as exit_:
        main(["fly", *argv])
    err = capsys.readouterr().err
    assert exit_.value.code == 2
    assert len(err.strip().splitlines()) == 1 and err.startswith("gs fly: error: ") and expected in err, err
