"""The study report's figures, after the reference paper's results figure (its Fig. "Performance
evaluation of groups using the remote controller (R) and the hand interface (H)"):

- ``time_per_run.png`` (A): time to complete the course against the run index, mean ± sd per
  condition, each participant's runs as dots.
- ``gate_times.png`` (B): time per gate segment, boxes per condition for the first and the
  last run, with the Kruskal–Wallis p of each.
- ``collisions_per_run.png`` (C): collisions per run, the group's total per condition.
- ``results.png``: the three panels side by side.

Needs matplotlib (the ``plot`` extra); drawn with the Agg backend, no display.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from groundstation.study.files import write_atomic
from groundstation.study.report import Summary, TrialResult
from groundstation.study.spec import Study

COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def _colour(s: Summary, cid: str) -> str:
    return COLOURS[s.conditions.index(cid) % len(COLOURS)]


def draw_time(ax: Any, s: Summary, results: list[TrialResult], study: Study) -> None:
    runs = np.arange(1, s.runs + 1)
    width = 0.16 / max(len(s.conditions) - 1, 1)  # conditions side by side, not on top of each other
    for j, cid in enumerate(s.conditions):
        off = (j - (len(s.conditions) - 1) / 2) * width
        mean = np.array([s.cells[(cid, int(r))].time.mean for r in runs])
        sd = np.nan_to_num(np.array([s.cells[(cid, int(r))].time.sd for r in runs]))
        label = study.condition(cid).label
        ax.errorbar(runs + off, mean, yerr=sd, color=_colour(s, cid), marker="o", capsize=4, lw=1.5, label=label)
        pts = [(r.run + off, r.time_s) for r in results if r.condition == cid and r.time_s is not None]
        if pts:
            x, y = zip(*pts, strict=True)
            ax.scatter(x, y, color=_colour(s, cid), alpha=0.35, s=14, zorder=1)
    ax.set_xticks(runs)
    ax.set_xlabel("run")
    ax.set_ylabel("time to complete (s)")
    ax.set_title("A  time per run")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)


def draw_gates(ax: Any, s: Summary, results: list[TrialResult], study: Study) -> None:
    first_last = sorted({1, s.runs})
    series = [(cid, run) for run in first_last for cid in s.conditions]
    width = 0.8 / max(len(series), 1)
    top = 0.0
    for g in range(s.gates):
        for j, (cid, run) in enumerate(series):
            vals = [r.segments_s[g] for r in results if r.condition == cid and r.run == run
                    and g < len(r.segments_s) and r.segments_s[g] is not None]  # fmt: skip
            if not vals:
                continue
            top = max(top, max(v for v in vals if v is not None))
            pos = g + 1 + (j - (len(series) - 1) / 2) * width
            box = ax.boxplot([vals], positions=[pos], widths=width * 0.85, patch_artist=True, manage_ticks=False)
            box["boxes"][0].set_facecolor(_colour(s, cid))
            box["boxes"][0].set_alpha(0.35 if run == 1 and s.runs > 1 else 0.8)
    for g in range(s.gates):
        ps = ", ".join(f"p{run}={s.tests[run].segments[g]:.2f}" for run in first_last
                       if s.tests[run].segments[g] is not None)  # fmt: skip
        if ps:
            ax.text(g + 1, 0.98, ps, transform=ax.get_xaxis_transform(), ha="center", va="top", fontsize=7)
    for cid, run in series:
        ax.bar([0], [0], color=_colour(s, cid), alpha=0.35 if run == 1 and s.runs > 1 else 0.8,
               label=f"{cid}, run {run}")  # fmt: skip
    ax.set_xticks(range(1, s.gates + 1))
    ax.set_xticklabels([f"gate {g + 1}" for g in range(s.gates)])
    ax.set_xlim(0.4, s.gates + 0.6)
    ax.set_ylim(0, max(top, 1.0) * 1.18)  # room for the p-values
    ax.set_ylabel("segment time (s)")
    ax.set_title(f"B  time per gate, run 1 and run {s.runs}")
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3, axis="y")


def draw_collisions(ax: Any, s: Summary, results: list[TrialResult], study: Study) -> None:
    runs = np.arange(1, s.runs + 1)
    width = 0.8 / max(len(s.conditions), 1)
    for j, cid in enumerate(s.conditions):
        off = (j - (len(s.conditions) - 1) / 2) * width
        totals = [s.cells[(cid, int(r))].collisions_total for r in runs]
        ax.bar(runs + off, totals, width * 0.9, color=_colour(s, cid), label=study.condition(cid).label)
    ax.set_xticks(runs)
    ax.set_xlabel("run")
    ax.set_ylabel("collisions (all participants)")
    ax.set_title("C  collisions per run")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")


Drawer = Callable[[Any, Summary, list[TrialResult], Study], None]
PANELS: tuple[tuple[str, Drawer], ...] = (
    ("time_per_run.png", draw_time),
    ("gate_times.png", draw_gates),
    ("collisions_per_run.png", draw_collisions),
)


def _save(fig: Any, path: Path) -> Path:
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=100)
    finally:
        plt.close(fig)
    write_atomic(path, buf.getvalue())
    return path


def plot_all(s: Summary, results: list[TrialResult], study: Study, out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, draw in PANELS:
        fig, ax = plt.subplots(figsize=(6, 4.2))
        draw(ax, s, results, study)
        fig.tight_layout()
        written.append(_save(fig, out / name))
    fig, axes = plt.subplots(1, 3, figsize=(17, 4.6))
    for ax, (_, draw) in zip(axes, PANELS, strict=True):
        draw(ax, s, results, study)
    fig.suptitle(f"study {study.name}: {s.participants} participant(s)", fontsize=10)
    fig.tight_layout()
    written.append(_save(fig, out / "results.png"))
    return written
