"""A battery of synthetic subjects through a calibration method, scored against the truth.

For each subject: one calibration session (seed s, the default maneuver order) is recorded and
fitted as ``gs calibrate`` does it, repeating once the maneuvers of a DoF without a trustworthy
mapping (its default ``--repeat-untrusted 1``) and fitting again on everything; a second
recording of the same subject (another seed, another maneuver order) is held out. Per
DoF the score is whether the fitted mode matches the subject's strategy, whether the feature
family does (which hands, and palm position / palm rotation / fingers), and the held-out R^2
of ``gs profile evaluate``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from groundstation.calibration.cli import REPEAT_UNTRUSTED
from groundstation.calibration.fit import Options, fit
from groundstation.calibration.mapping import ProfileMapper, evaluate, maneuver_frames
from groundstation.calibration.model import DofModel
from groundstation.calibration.profile import FilterSettings, Profile
from groundstation.calibration.schedule import DEFAULT_ORDER, Schedule
from groundstation.hands.features import family
from groundstation.hands.frame import HandTrack
from groundstation.hands.recording import Recording
from groundstation.hands.sources.synthetic import Subject, SyntheticOperator, battery, record_session

DOFS = ("x", "y", "z", "s")
WEIGHT_SHARE = 0.25  # a selected variable counts toward the family if its weight is >= 25% of the largest


@dataclass(frozen=True)
class DofScore:
    subject: str
    method: str
    dof: str
    mode_ok: bool
    family_ok: bool
    r2_heldout: float
    predicted: str
    truth: str


def predicted_family(m: DofModel) -> tuple[frozenset[str], str]:
    """The hands the fit found taking part (or, for a paper fit, the hands of the variables
    carrying at least ``WEIGHT_SHARE`` of the largest weight), and the kind of the top variable."""
    if not m.features:
        return frozenset(), "none"
    contrib = np.abs(m.weights)
    hands: set[str] = set(m.hands)
    if not hands:
        for f, c in zip(m.features, contrib, strict=True):
            if c >= WEIGHT_SHARE * contrib.max():
                h = family(f)[0]
                hands |= {"right", "left"} if h == "both" else {h}
    return frozenset(hands), family(m.features[int(np.argmax(contrib))])[1]


def _fam_text(f: tuple[frozenset[str], str]) -> str:
    hands = "+".join(sorted(f[0])) or "-"
    return f"{hands} {f[1]}"


def calibrate(subject: Subject, method: str, seed: int = 1, options: Options | None = None,
              repeats: int = REPEAT_UNTRUSTED) -> tuple[dict[str, DofModel], Recording, float]:  # fmt: skip
    """The models ``gs calibrate`` saves for ``subject``: the session, then up to ``repeats``
    repeats of the maneuvers of untrusted DoFs (the same operator carrying on), each followed by
    a fit of everything recorded; and the recording, and the first fit's time."""
    op = SyntheticOperator(subject, seed)
    session = Schedule()
    rec = record_session(subject, session, seed, op)
    t0 = time.perf_counter()
    models = fit(rec, method, options)
    fit_s = time.perf_counter() - t0
    for _ in range(repeats):
        again = session.repeat([d for d, m in models.items() if not m.trusted], float(rec.track.t_s[-1]))
        if again is None:
            break
        more = record_session(subject, again, seed, op)
        rec = Recording(HandTrack.concat([rec.track, more.track]), np.vstack([rec.target, more.target]),
                        rec.maneuvers + more.maneuvers, rec.source, rec.meta)  # fmt: skip
        models = fit(rec, method, options)
    return models, rec, fit_s


def score_subject(subject: Subject, method: str, seed: int = 1,
                  options: Options | None = None) -> tuple[list[DofScore], float]:  # fmt: skip
    models, _, fit_s = calibrate(subject, method, seed, options)
    held = held_out(subject, seed)
    opt = options or Options()
    base = FilterSettings.for_method(method)
    filt = replace(base, neutral_tau_s=base.neutral_tau_s if opt.neutral_tracking else 0.0,
                   rest_zone=base.rest_zone if opt.rest_tracking else 0.0)  # fmt: skip
    ev = evaluate(Profile("study", models, method, filter=filt), held)
    out = []
    for dof in DOFS:
        st, m = subject.strategies[dof], models[dof]
        pf = predicted_family(m)
        out.append(DofScore(subject.name, method, dof, m.mode == st.mode and m.trusted, pf == st.family,
                            float(ev[dof]["r2"]), f"{m.mode[0].upper()} {_fam_text(pf)}",
                            f"{st.mode[0].upper()} {_fam_text(st.family)}"))  # fmt: skip
    return out, fit_s


def held_out(subject: Subject, seed: int = 1) -> Recording:
    """The second session a subject's calibration is scored on: another seed, another order."""
    order = tuple(np.random.default_rng(seed + 1000).permutation(DEFAULT_ORDER))
    return record_session(subject, Schedule(order), seed + 1)


@dataclass(frozen=True)
class Shortfall:
    """Where a DoF's held-out R^2 comes from: the same operator calibrated with each maneuver
    repeated exactly at their typical amplitude (``repeat_spread`` 0, every other nuisance and
    random draw the same) scored on the same held-out session, the output's scale against the
    target (least squares, 1 = right), and the share of the DoF's maneuver frames in the
    held-out session where the mapping had no value (its hands lost: the DoF holds)."""

    subject: str
    dof: str
    r2_heldout: float
    r2_exact_calibration: float
    scale: float
    untracked: float


def explain(subject: Subject, dof: str, seed: int = 1) -> Shortfall:
    held = held_out(subject, seed)
    models, _, _ = calibrate(subject, "default", seed)
    exact, _, _ = calibrate(subject.with_(repeat_spread=0.0), "default", seed)
    profile = Profile("study", models)
    ev = evaluate(profile, held)[dof]
    own = maneuver_frames(held, dof)
    values = ProfileMapper(profile).batch(held).get(dof)
    untracked = float(np.mean(~np.isfinite(values[own]))) if values is not None and own.any() else 1.0
    r2_exact = evaluate(Profile("exact", exact), held)[dof]["r2"]
    return Shortfall(subject.name, dof, float(ev["r2"]), float(r2_exact), float(ev["scale"]), untracked)


def run(subjects: list[Subject] | None = None, methods: tuple[str, ...] = ("default", "paper"),
        seed: int = 1, options: Options | None = None) -> tuple[list[DofScore], dict[str, list[float]]]:  # fmt: skip
    subjects = subjects or battery()
    scores: list[DofScore] = []
    times: dict[str, list[float]] = {m: [] for m in methods}
    for sub in subjects:
        for method in methods:
            s, dt = score_subject(sub, method, seed, options)
            scores += s
            times[method].append(dt)
    return scores, times


def summary(scores: list[DofScore], method: str) -> dict[str, float]:
    mine = [s for s in scores if s.method == method]
    r2 = np.array([s.r2_heldout for s in mine])
    r2 = np.where(np.isfinite(r2), r2, -np.inf)
    return {
        "dofs": len(mine),
        "mode_ok": sum(s.mode_ok for s in mine) / len(mine),
        "family_ok": sum(s.family_ok for s in mine) / len(mine),
        "both_ok": sum(s.mode_ok and s.family_ok for s in mine) / len(mine),
        "r2_median": float(np.median(r2)),
        "r2_min": float(r2.min()),
        "r2_ge_085": float(np.mean(r2 >= 0.85)),
    }
