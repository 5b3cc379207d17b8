"""``gs bench latency`` runs and prints its table (figures are for docs/performance.md, not tests)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from groundstation.bench.cli import main


def test_latency_bench_prints_its_table(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out_json = tmp_path / "latency.json"
    assert main(["latency", "--sizes", "4", "--seconds", "1", "--repeat", "1", "--json", str(out_json)]) == 0
    lines = capsys.readouterr().out.splitlines()
    header = next(k for k, line in enumerate(lines) if line.split()[:2] == ["N", "first"])
    rows = [line.split() for line in lines[header + 2 :] if line.strip()]
    assert [r[0] for r in rows] == ["4", "floor"]
    data = json.loads(out_json.read_text())
    size = data["sizes"][0]
    assert data["benchmark"] == "latency" and size["n"] == 4
    # Datagrams arrive after the sample, the last no earlier than the first, the floor below both.
    assert 0 < size["first_p50_ms"]["median"] <= size["last_p50_ms"]["median"]
    assert 0 < data["floor"]["arrive_p50_ms"]["median"] < size["first_p50_ms"]["median"]


def test_all_refuses_sizes(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["all", "--sizes", "4"])
    assert "its own sizes" in capsys.readouterr().err
