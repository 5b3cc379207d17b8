"""Regenerate the shipped example profile from a synthetic subject.

The example (``groundstation/calibration/profiles/example.yaml``) is the profile ``gs demo``
flies with: the paper's most common strategy (right-hand position control, right-hand grasp for
the spread), fitted by the default method from one calibration session of a synthetic operator.
Run: ``python tools/make_example_profile.py``.
"""

from __future__ import annotations

from pathlib import Path

from groundstation.calibration.fit import fit
from groundstation.calibration.profile import Profile, save_profile
from groundstation.calibration.schedule import Schedule
from groundstation.hands.sources.synthetic import preset, record_session

OUT = Path(__file__).resolve().parent.parent / "groundstation" / "calibration" / "profiles" / "example.yaml"


def main() -> None:
    subject = preset("common", "mild", rate_hz=60.0)
    rec = record_session(subject, Schedule(), seed=0)
    profile = Profile(
        "example", fit(rec), "default", created="2026-12-13T00:00:00Z",
        recording=None, meta={"source": "synthetic", "subject": subject.name, "seed": 0, "frames": len(rec)},
    )  # fmt: skip
    save_profile(profile, OUT, force=True)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
