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
        (["--sitl", "0"], "argument --sitl: expected 1..1024 drones"),
        (["--sitl", "1025"], "argument --sitl: expected 1..1024 drones"),
        (["--sitl", "2", "--network", "udpin:127.0.0.1:14551"], "argument --network: goes with --connect"),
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


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["--pilot", "hands"], "argument --pilot hands: needs an operator profile (--profile NAME)"),
        (["--pilot", "hands", "--profile", "example", "--input", "keyboard"],
         "--pilot hands flies synthetic[:PRESET] or replay:FILE, got 'keyboard'"),
        (["--pilot", "hands", "--profile", "example", "--input", "synthetic:nobody"], "unknown subject"),
        (["--pilot", "hands", "--profile", "example", "--input", "replay:/no/such.jsonl"], "/no/such.jsonl"),
        (["--pilot", "hands", "--profile", "nobody"], "profile 'nobody'"),
        (["--pilot", "hands", "--profile", "example", "--record-input", "exists.jsonl"], "exists (use --force"),
        (["--pilot", "remote", "--profile", "example"], "argument --profile: the remote model needs none"),
        (["--pilot", "remote", "--lag", "5"], "argument --lag: expected 0..2 s, got 5"),
        (["--pilot", "remote", "--noise", "-1"], "argument --noise: expected 0..10, got -1"),
        (["--lag", "0.3"], "argument --lag: only for --pilot hands or remote"),
        (["--pilot", "joystick"], "argument --pilot: invalid choice"),
    ],
)  # fmt: skip
def test_headless_pilot_options_are_checked_first(argv, expected, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "exists.jsonl").write_text("")
    started = []
    monkeypatch.setattr("groundstation.flight.sitl_launch.launch_sitl", lambda *a, **k: started.append(a))
    with pytest.raises(SystemExit) as exit_:
        main(["fly", "--headless", "--sitl", "2", *argv])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and not started  # refused before any simulator starts
    assert len(err.strip().splitlines()) == 1 and err.startswith("gs fly: error: ") and expected in err, err


def test_hands_and_remote_pilots_are_headless_only(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["fly", "--sitl", "2", "--pilot", "remote"])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "hands and remote pilots fly --headless" in err and len(err.splitlines()) == 1
