"""``gs bench link`` at 256 vehicles: two MAVLink networks, every vehicle found and streamed to."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from groundstation.bench.cli import main
from groundstation.bench.link_bench import vehicle_layout


def test_benchmark_vehicles_are_laid_out_as_the_sitl_lays_them():
    assert vehicle_layout(3) == [(0, 1), (0, 2), (0, 3)]
    layout = vehicle_layout(256)
    assert layout[127:129] == [(0, 128), (1, 1)] and layout[-1] == (1, 128) and len(set(layout)) == 256


def test_the_link_bench_finds_and_streams_to_256_vehicles_on_two_networks(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out_json = tmp_path / "link.json"
    assert main(["link", "--sizes", "256", "--seconds", "1", "--repeat", "1", "--json", str(out_json)]) == 0
    (size,) = json.loads(out_json.read_text())["sizes"]
    assert (size["n"], size["discovered"]) == (256, 256)
    # The vehicles' 66 messages/s arrive and setpoints go out to them (rates loose: a busy
    # machine slows the benchmark's own senders; the figures are for docs/performance.md).
    assert size["rx_messages_per_s"]["median"] >= 0.8 * 256 * 66
    assert size["setpoints_per_s"]["median"] >= 0.5 * 256 * 50
    assert "256    256" in capsys.readouterr().out
