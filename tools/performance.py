"""Regenerate docs/performance.md and its plots: ``python tools/performance.py``.

Runs ``gs bench all --json`` (and, with ``--flight``, the 256-vehicle headless flight), then
writes one PNG per benchmark (matplotlib, Agg) and the tables into docs/performance.md.
``--from-json FILE`` (and ``--flight-report FILE``) rebuild the page from earlier runs.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
PLOTS = DOCS / "performance"


def _load() -> str:
    with open("/proc/loadavg") as fh:
        return " ".join(fh.read().split()[:3])


def run_bench(path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "groundstation.cli", "bench", "all", "--json", str(path), "--force"]
    subprocess.run(cmd, check=True, env=env)


def run_flight(path: Path, drones: int = 256, duration: float = 60.0) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "groundstation.cli", "fly", "--headless", "--sitl", str(drones), "--pilot", "auto",
               "--duration", str(duration), "--course", "", "--report", str(path), "--force",
               "--sessions-dir", tmp]  # fmt: skip
        subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)


def _m(fig: dict[str, float], fmt: str = ".2f") -> str:
    return f"{fig['median']:{fmt}} [{fig['min']:{fmt}}-{fig['max']:{fmt}}]"


def _table(headers: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(headers) + " |", "|" + " --- |" * len(headers)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def plots(b: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    PLOTS.mkdir(parents=True, exist_ok=True)

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        fig.savefig(PLOTS / f"{name}.png", dpi=110)
        plt.close(fig)

    s = b["sitl"]["sizes"]
    n = [r["n"] for r in s]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.loglog(n, [r["rtf"]["median"] for r in s], "o-", label="SITL, full telemetry (lockstep)")
    ax.loglog(n, [1e6 / (250 * (r["physics_step_us"]["median"] + r["control_step_us"]["median"])) for r in s], "s--",
              label="SITL physics + control only")  # fmt: skip
    peer = b["sitl"].get("peer")
    if isinstance(peer, list) and peer:
        ax.loglog([p["n"] for p in peer], [p["rotorpy_rtf"]["median"] for p in peer], "^-", label="RotorPy (peer)")
    ax.axhline(1.0, color="grey", lw=0.8)
    ax.set(xlabel="vehicles", ylabel="real-time factor", title="gs bench sitl")
    ax.legend(fontsize=8)
    save(fig, "sitl")

    s = b["link"]["sizes"]
    fig, ax = plt.subplots(figsize=(6, 4))
    n = [r["n"] for r in s]
    series = [("rx_us_per_message", "per received message"), ("raw_parse_us", "raw pymavlink parse"),
              ("tx_us_per_setpoint", "per sent setpoint"), ("raw_encode_us", "raw pymavlink encode")]  # fmt: skip
    for key, label in series:
        ax.plot(n, [r[key]["median"] for r in s], "o-", label=label)
    ax.set(xlabel="vehicles", ylabel="CPU us", title="gs bench link", xscale="log")
    ax.legend(fontsize=8)
    save(fig, "link")

    s = b["control"]["sizes"]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.loglog([r["n"] for r in s], [r["tick_us"]["median"] / 1000 for r in s], "o-")
    ax.axhline(5.0, color="red", lw=0.8, ls="--", label="goal at 1024: 5 ms")
    ax.set(xlabel="agents", ylabel="ms per tick", title="gs bench control")
    ax.legend(fontsize=8)
    save(fig, "control")

    lat = b["latency"]
    fig, ax = plt.subplots(figsize=(6, 4))
    labels = [f"N={r['n']}" for r in lat["sizes"]] + ["loopback floor"]
    p50 = [r["last_p50_ms"]["median"] for r in lat["sizes"]] + [lat["floor"]["arrive_p50_ms"]["median"]]
    p99 = [r["last_p99_ms"]["median"] for r in lat["sizes"]] + [lat["floor"]["arrive_p99_ms"]["median"]]
    x = range(len(labels))
    ax.bar([k - 0.2 for k in x], p50, 0.4, label="p50")
    ax.bar([k + 0.2 for k in x], p99, 0.4, label="p99")
    ax.set_xticks(list(x), labels)
    ax.set(ylabel="ms, sample to last datagram", title="gs bench latency", yscale="log")
    ax.legend(fontsize=8)
    save(fig, "latency")

    runs = b["calibration"]["runs"]
    fig, ax = plt.subplots(figsize=(6, 4))
    for key, label in [("fit_default_s", "fit, default"), ("fit_paper_s", "fit, paper"), ("read_gz_s", "read .gz")]:
        pts = sorted((r["frames"], r[key]["median"]) for r in runs)
        ax.loglog([p[0] for p in pts], [p[1] for p in pts], "o-", label=label)
    ax.set(xlabel="frames in the recording", ylabel="s", title="gs bench calibration")
    ax.legend(fontsize=8)
    save(fig, "calibration")

    runs = b["filter"]["runs"]
    fig, ax = plt.subplots(figsize=(6, 4))
    for label in sorted({r["filter"] for r in runs}):
        pts = [r for r in runs if r["filter"] == label]
        ax.plot([r["lag_ms"]["median"] for r in pts], [r["jitter_mm"]["median"] for r in pts], "o-", label=label)
    ax.set(xlabel="lag, ms (sweeping)", ylabel="jitter, mm (still)", title="gs bench filter (60/90/120 Hz)")
    ax.legend(fontsize=8)
    save(fig, "filter")

    mem = b["memory"]["workloads"]
    fig, ax = plt.subplots(figsize=(6, 4))
    keys = list(mem)
    ax.bar(keys, [mem[k]["peak_mb"]["median"] for k in keys], label="peak RSS")
    ax.scatter(keys, [mem[k]["goal_mb"] for k in keys], color="red", marker="_", s=800, label="goal")
    ax.set(ylabel="MB", title="gs bench memory")
    ax.legend(fontsize=8)
    save(fig, "memory")


def page(data: dict[str, Any], flight: dict[str, Any] | None, load: str) -> str:
    b = data["benchmarks"]
    m = data["machine"]
    out = ["# Performance", "",
           "Regenerated by `python tools/performance.py` (which runs `gs bench all --json` and, with `--flight`, "
           "the 256-vehicle flight). Figures are medians with [min-max] over repeats, measured in one run on "
           f"this machine: {m['cores']} cores, {m['cpu']}, Python {m['python']}, numpy {m['numpy']}. "
           f"`gs bench all` took {data['wall_s']:.0f} s. Load average when the page was built: {load}.",
           ""]  # fmt: skip

    s = b["sitl"]
    rows = [[str(r["n"]), _m(r["rtf"]), f"{r['messages_per_s']:,.0f}", _m(r["physics_step_us"], ".0f"),
             _m(r["control_step_us"], ".0f")] for r in s["sizes"]]  # fmt: skip
    out += ["## SITL (`gs bench sitl`)", "", "Real-time factor in lockstep, every vehicle armed and hovering, all "
            "default streams out over loopback UDP; the physics and controller steps alone (one core).", "",
            _table(["N", "real-time factor", "messages/s", "physics us/step", "control us/step"], rows), "",
            f"A 60 s four-vehicle flight in lockstep: {_m(s['lockstep_60s_4_vehicles_wall_s'])} s wall.",
            ""]  # fmt: skip
    peer = s.get("peer")
    if isinstance(peer, list) and peer:
        rows = [[str(p["n"]), _m(p["rotorpy_rtf"], ".3f"), _m(p["rotorpy_us_per_vehicle_step"], ".0f"),
                 f"{p['sitl_physics_control_rtf']:.1f}", f"{p['sitl_full_rtf']:.2f}",
                 f"{p['sitl_physics_control_rtf'] / p['rotorpy_rtf']['median']:,.0f}x"] for p in peer]  # fmt: skip
        out += ["Peer: [RotorPy](https://pypi.org/project/rotorpy/) 3.0 (an optional extra, `pip install rotorpy`; "
                "the benchmark skips it when missing), N Crazyflie models hovering under its SE(3) controller, each "
                "stepped by `scipy.integrate.solve_ivp` at the SITL's 250 Hz physics rate. Its batched (torch) "
                "vehicle needs PyTorch, not installed here.", "",
                _table(["N", "RotorPy RTF", "RotorPy us/vehicle-step", "SITL physics+control RTF", "SITL full RTF",
                        "SITL / RotorPy (physics+control)"], rows), ""]  # fmt: skip
    elif peer:
        out += [f"Peer: {peer}", ""]
    out += ["![sitl](performance/sitl.png)", ""]

    s = b["link"]["sizes"]
    rows = [[str(r["n"]), _m(r["rx_us_per_message"], ".1f"), _m(r["raw_parse_us"], ".1f"),
             _m(r["tx_us_per_setpoint"], ".1f"), _m(r["raw_encode_us"], ".1f")] for r in s]  # fmt: skip
    out += ["## Link (`gs bench link`)", "", "CPU time per received telemetry message (parse, registry, telemetry, "
            "tlog) and per sent setpoint, N scripted vehicles on loopback at 66 messages/s each, setpoints at 50 Hz, "
            "beside raw pymavlink parse and encode (the floor) in the same run.", "",
            _table(["N", "us per received message", "raw pymavlink parse", "us per sent setpoint",
                    "raw pymavlink encode"], rows), "", "![link](performance/link.png)", ""]  # fmt: skip

    s = b["control"]["sizes"]
    out += ["## Control tick (`gs bench control`)", "", "KD-tree neighbours, Reynolds rules with spread control, "
            "velocity integration and the safety layer, N agents 2 m apart, one core.", "",
            _table(["N", *[str(r["n"]) for r in s]], [["ms per tick", *[f"{r['tick_us']['median'] / 1000:.2f}"
                                                                          for r in s]]]), "",
            "![control](performance/control.png)", ""]  # fmt: skip

    lat = b["latency"]
    rows = [[str(r["n"]), _m(r["first_p50_ms"], ".3f"), _m(r["first_p99_ms"], ".3f"), _m(r["last_p50_ms"], ".3f"),
             _m(r["last_p99_ms"], ".3f")] for r in lat["sizes"]]  # fmt: skip
    f = lat["floor"]
    rows.append(["loopback floor", _m(f["arrive_p50_ms"], ".3f"), _m(f["arrive_p99_ms"], ".3f"),
                 _m(f["recv_p50_ms"], ".3f"), _m(f["recv_p99_ms"], ".3f")])  # fmt: skip
    out += ["## Input to wire (`gs bench latency`)", "", "An operator sample taken just before a control tick (50 Hz, "
            "tlog on) to the setpoint datagrams' kernel arrival stamps (`SO_TIMESTAMPNS`) on the scripted vehicles' "
            "sockets: the first vehicle's and the last one's (the whole burst). Floor row: a bare loopback "
            "datagram, to its arrival stamp (first columns) and to `recv` returning (last columns). 256 vehicles are "
            "on two MAVLink networks of 128 (one network's system ids hold 254).", "",
            _table(["N", "first p50 ms", "first p99 ms", "last p50 ms", "last p99 ms"], rows), "",
            "![latency](performance/latency.png)", ""]  # fmt: skip

    runs = b["calibration"]["runs"]
    rows = [[f"{r['length_s']:.0f} s, {r['rate_hz']} Hz", f"{r['frames']:,}", _m(r["fit_default_s"], ".3f"),
             _m(r["fit_paper_s"], ".3f"), _m(r["read_gz_s"], ".3f")] for r in runs]  # fmt: skip
    out += ["## Calibration (`gs bench calibration`)", "", "Fit time after a session, two-hand recordings.", "",
            _table(["length, rate", "frames", "fit, default (s)", "fit, paper (s)", "read .jsonl.gz (s)"], rows), "",
            "![calibration](performance/calibration.png)", ""]  # fmt: skip

    runs = b["filter"]["runs"]
    rows = [[str(r["rate_hz"]), r["filter"], f"{r['jitter_mm']['median']:.2f}", f"{r['lag_ms']['median']:.1f}",
             f"{r['us_per_frame']['median']:.0f}"] for r in runs]  # fmt: skip
    out += ["## Hand filter (`gs bench filter`)", "",
            _table(["rate Hz", "filter", "jitter mm (still)", "lag ms (sweeping)", "us/frame"], rows), "",
            "![filter](performance/filter.png)", ""]  # fmt: skip

    mem = b["memory"]["workloads"]
    rows = [[w["label"], _m(w["peak_mb"], ".0f"), _m(w["before_workload_mb"], ".0f"), f"{w['goal_mb']:.0f}",
             "yes" if w["peak_mb"]["max"] < w["goal_mb"] else "no"] for w in mem.values()]  # fmt: skip
    out += ["## Memory (`gs bench memory`)", "", "Peak RSS (`VmHWM`) of a fresh process running the workload, "
            "beside the same process's peak before it.", "",
            _table(["workload", "peak RSS MB", "before the workload MB", "goal MB", "under goal"], rows), "",
            "![memory](performance/memory.png)", ""]  # fmt: skip

    if flight is not None:
        n = len(flight["vehicles"])
        received = [r for r in (flight.get("sitl_run") or {}).get("setpoint_rate_hz", []) if r is not None]
        truth = flight.get("sitl_collisions") or {}
        station = flight.get("station") or {}
        out += [f"## End to end: `gs fly --headless --sitl {n} --pilot auto --duration 60 --course ''`", "",
                f"The SITL in its own process on one core, gs on the other; {station.get('networks', 1)} MAVLink "
                "network(s), tlog on. Setpoint rates as the SITL counted them, per simulated second.", "",
                _table(["vehicles", "setpoint rate received min / median (Hz)", "loop rate Hz", "jitter p99 ms",
                        "input to wire p50 / p99 ms", "holds", "link-lost events", "SITL overruns",
                        "SITL drone-drone collisions", "min separation m", "gs peak RSS MB"],
                       [[str(n), f"{min(received):.1f} / {statistics.median(received):.1f}" if received else "n/a",
                         f"{flight['loop']['rate_hz']:.2f}", f"{flight['loop']['jitter_p99_ms']}",
                         f"{flight['latency_ms']['p50']} / {flight['latency_ms']['p99']}", str(flight["loop"]["holds"]),
                         str(sum(v["link_lost_events"] for v in flight["vehicles"])),
                         str((flight.get("sitl_run") or {}).get("overruns", "n/a")),
                         str(truth.get("drone_drone", "n/a")), str(flight.get("min_separation_m")),
                         str(station.get("peak_rss_mb", "n/a"))]]), ""]  # fmt: skip
    return "\n".join(out)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--from-json", type=Path, help="build from this `gs bench all --json` file instead of running it")
    p.add_argument("--flight", action="store_true", help="also fly 256 vehicles for 60 s and add the figures")
    p.add_argument("--flight-report", type=Path, help="add the figures of this `gs fly --report` file")
    args = p.parse_args()
    load = _load()
    if args.from_json is not None:
        path = args.from_json
    else:
        path = Path(tempfile.mkdtemp(prefix="gs-perf-")) / "bench.json"
        t0 = time.monotonic()
        run_bench(path)
        print(f"gs bench all: {time.monotonic() - t0:.0f} s", file=sys.stderr)
    flight_path = args.flight_report
    if args.flight:
        flight_path = path.with_name("flight.json")
        run_flight(flight_path)
    data = json.loads(path.read_text())
    flight = json.loads(flight_path.read_text()) if flight_path is not None else None
    plots(data["benchmarks"])
    (DOCS / "performance.md").write_text(page(data, flight, load) + "\n")
    print(f"wrote {DOCS / 'performance.md'} and {PLOTS}/*.png", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
