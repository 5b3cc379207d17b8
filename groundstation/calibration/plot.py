"""``gs profile show --plot``: the target each maneuver showed against the profile's output."""

from __future__ import annotations

from pathlib import Path

from groundstation.calibration.mapping import predict_positions
from groundstation.calibration.profile import Profile
from groundstation.hands.recording import Recording

LABELS = {"x": "x right (m)", "y": "y forward (m)", "z": "z up (m)", "s": "spread (m)"}


def plot_profile(profile: Profile, rec: Recording, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pred = predict_positions(profile, rec)
    t = rec.track.t_s
    fig, axes = plt.subplots(4, 1, figsize=(11, 9), sharex=True)
    for j, (dof, ax) in enumerate(zip(("x", "y", "z", "s"), axes, strict=True)):
        m = profile.dofs[dof]
        ax.plot(t, rec.target[:, j], color="black", lw=1.2, label="target shown")
        ax.plot(t, pred[:, j], color="tab:orange" if m.mode == "velocity" else "tab:blue", lw=1.0,
                label=f"profile ({m.mode}{'' if m.trusted else ', untrusted'})")  # fmt: skip
        for man in rec.maneuvers:
            if man.dof == dof:
                ax.axvspan(man.start_s, man.end_s, color="0.92", zorder=0)
                ax.text((man.start_s + man.end_s) / 2, 1.0, man.name, transform=ax.get_xaxis_transform(),
                        ha="center", va="bottom", fontsize=8)  # fmt: skip
        ax.set_ylabel(LABELS[dof])
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"profile {profile.name}: target shown vs profile output, per maneuver", fontsize=10)
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    tmp.replace(path)
    return path
