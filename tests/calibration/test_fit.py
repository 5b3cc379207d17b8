"""The calibration fit: the paper's rules, the ridge/BIC step, and recovery of known strategies."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.linear_model import Ridge

from groundstation.calibration.dataset import build
from groundstation.calibration.fit import GRID_HZ, estimate_lag, fit, select_tau
from groundstation.calibration.mapping import ProfileMapper, evaluate, predict_positions
from groundstation.calibration.model import ridge_bic
from groundstation.calibration.profile import Profile
from groundstation.calibration.schedule import DEFAULT_ORDER, Schedule, ScheduleConfig
from groundstation.calibration.study import predicted_family
from groundstation.hands.sources.synthetic import PRESETS, Strategy, Subject, preset, record_session

SHUFFLED = ("contract", "up", "back", "right", "expand", "down", "left", "forward")


def test_tau_selection_is_the_papers_rule():
    assert list(select_tau(np.array([0.2, 0.5, 0.3]))) == [1, 2]  # 0.5 + 0.3 = 0.8 >= 0.7
    assert list(select_tau(np.array([0.7, 0.2, 0.1]))) == [0]  # exactly reaches tau
    assert list(select_tau(np.array([0.25, 0.25, 0.25, 0.25]))) == [0, 1, 2]
    assert list(select_tau(np.array([2.0, 1.0, 1.0]))) == [0, 1]  # normalised first


def test_ridge_bic_matches_sklearn_at_the_chosen_lambda_and_counts_df_from_the_svd():
    rng = np.random.default_rng(0)
    Z = rng.normal(size=(400, 5))
    y = Z @ np.array([1.0, -0.5, 0.0, 0.0, 0.2]) + rng.normal(scale=0.3, size=400) + 2.0
    for lam in (0.0, 3.0, 50.0):
        coef, intercept, chosen, df = ridge_bic(Z, y, grid=np.array([lam]))
        ref = Ridge(alpha=lam).fit(Z, y)
        assert chosen == lam
        assert np.allclose(coef, ref.coef_, atol=1e-8) and intercept == pytest.approx(ref.intercept_, abs=1e-8)
        d = np.linalg.svd(Z - Z.mean(0), compute_uv=False)
        assert df == pytest.approx(float(np.sum(d**2 / (d**2 + lam))))
    # Pure noise columns: BIC prefers shrinking hard (df well below the 5 columns).
    _, _, lam, df = ridge_bic(Z, rng.normal(size=400), n_eff=50)
    assert lam > 0 and df < 2.0


@pytest.mark.parametrize("name", ["common", "rotation-velocity", "two-hand-position", "asymmetric", "right-velocity"])
def test_default_method_recovers_mode_family_and_predicts_a_held_out_session(name: str):
    subject = preset(name, "mild", rate_hz=60.0)
    models = fit(record_session(subject, Schedule(), seed=1))
    held = record_session(subject, Schedule(SHUFFLED), seed=2)
    scores = evaluate(Profile("t", models), held)
    for dof, st in subject.strategies.items():
        m = models[dof]
        assert m.trusted, (dof, m.warnings)
        assert m.mode == st.mode, (dof, m.features)
        assert predicted_family(m) == st.family, (dof, m.features, m.hands)
        assert scores[dof]["r2"] >= 0.85, (dof, scores[dof])


def test_both_palms_carry_a_dof_that_each_hand_alone_mixes_with_the_spread():
    # Two-hand position control with a wide gap for the spread: each palm's x also moves +-100 mm
    # in the spread maneuvers, so neither hand alone predicts x (held-out R^2 0.26 at this gain),
    # while the palms' midpoint cancels the gap. The fit must take both hands, not the best one.
    strategies = dict(PRESETS["two-hand-position"])
    strategies["s"] = Strategy("palm_gap", "position", ("right", "left"), gain=200.0)
    models = fit(record_session(Subject("wide-gap", strategies), Schedule(), seed=3))
    x = models["x"]
    assert x.trusted and x.mode == "position"
    assert x.features[0] == "both.palm.x" and x.hands == ["left", "right"]
    assert x.quality["r2_cv"] >= 0.9
    # The rule needs both hands to follow the DoF: a one-handed operator keeps one hand.
    left = fit(record_session(preset("left-hand"), Schedule(), seed=3))
    assert all(left[d].hands == ["left"] for d in "xyzs"), {d: left[d].features for d in "xyzs"}


def test_the_lag_of_the_operator_is_found():
    for lag in (0.15, 0.45):
        subject = preset("common").with_(lag_s=lag)
        ds = build(record_session(subject, Schedule(), seed=4), GRID_HZ)
        C = np.hstack([ds.X, ds.integrals()])
        usable = ~np.isnan(C).all(axis=0)
        assert estimate_lag(ds, C[:, usable]) == pytest.approx(lag, abs=1.5 / GRID_HZ)


def test_same_strategy_at_any_rate_and_schedule():
    short = ScheduleConfig(rest_s=0.5, move_s=2.5, hold_s=1.0, lead_in_s=1.0)
    results = []
    for rate in (30.0, 120.0):
        subject = preset("rotation-velocity", rate_hz=rate).with_(jitter_s=0.004)
        models = fit(record_session(subject, Schedule(SHUFFLED, short), seed=5))
        results.append({d: (m.mode, predicted_family(m)) for d, m in models.items()})
    assert results[0] == results[1]
    assert {d: r[0] for d, r in results[0].items()} == {d: s.mode for d, s in PRESETS["rotation-velocity"].items()}


def test_a_dof_nobody_controls_is_reported_untrusted_not_fitted_silently():
    strategies = dict(PRESETS["common"])
    del strategies["s"]  # the operator ignores the spread maneuvers
    models = fit(record_session(Subject("ignores-spread", strategies), Schedule(), seed=6))
    assert not models["s"].trusted and "repeat the s maneuvers" in models["s"].warnings[0]
    assert all(models[d].trusted for d in "xyz")
    # An untrusted DoF commands nothing at runtime.
    mapper = ProfileMapper(Profile("t", models))
    assert "s" not in mapper.models


@pytest.mark.parametrize("method", ["default", "paper"])
def test_hands_lost_half_the_time_make_every_dof_untrusted_not_a_crash(method: str):
    subject = preset("common").with_(dropout_per_s=2.0, dropout_s=0.4)  # about half the frames
    models = fit(record_session(subject, Schedule(), seed=6), method)
    assert all(not m.trusted and "no hand variable was tracked in 80%" in m.warnings[0] for m in models.values())
    assert ProfileMapper(Profile("t", models)).models == {}


def test_a_schedule_without_some_dofs_fits_the_rest():
    models = fit(record_session(preset("common"), Schedule(("right", "left", "up", "down")), seed=7))
    assert models["x"].trusted and models["z"].trusted
    assert not models["y"].trusted and models["y"].warnings == ["no maneuver moved this DoF"]


def test_velocity_subject_through_its_profile_drives_the_rate_it_intended():
    subject = preset("right-velocity", rate_hz=60.0)
    models = fit(record_session(subject, Schedule(), seed=8))
    schedule = Schedule(SHUFFLED)
    held = record_session(subject, schedule, seed=9)
    profile = Profile("t", models)
    mapper = ProfileMapper(profile)
    rates = mapper.batch(held)
    t = held.track.t_s
    _, intended = schedule.target(t - subject.lag_s)
    for j, dof in enumerate("xyzs"):
        ok = np.isfinite(rates[dof]) & (np.abs(intended[:, j]) > 0.1 * np.abs(intended[:, j]).max())
        gain = float(np.sum(rates[dof][ok] * intended[ok, j]) / np.sum(intended[ok, j] ** 2))
        assert 0.85 <= gain <= 1.15, (dof, gain)


def test_position_subject_through_its_profile_reaches_the_positions_it_intended():
    subject = preset("two-hand-position", rate_hz=60.0)
    models = fit(record_session(subject, Schedule(), seed=10))
    schedule = Schedule(SHUFFLED)
    held = record_session(subject, schedule, seed=11)
    pred = predict_positions(Profile("t", models), held)
    intended, _ = schedule.target(held.track.t_s - subject.lag_s)
    rest = schedule.rest()
    for j, dof in enumerate("xyzs"):
        d_int, d_pred = intended[:, j] - rest[j], pred[:, j] - rest[j]
        moving = np.abs(d_int) > 0.1 * np.abs(d_int).max()
        gain = float(np.sum(d_pred[moving] * d_int[moving]) / np.sum(d_int[moving] ** 2))
        assert 0.85 <= gain <= 1.15, (dof, gain)


def test_paper_method_runs_and_shows_its_integral_bias():
    # A pure position-control subject: the literal pipeline's SNR^2 weighting still ranks smooth
    # integrals first for some DoF (the fragility the default method removes).
    subject = preset("common", rate_hz=60.0)
    rec = record_session(subject, Schedule(), seed=1)
    paper = fit(rec, "paper")
    assert set(paper) == {"x", "y", "z", "s"}
    for m in paper.values():
        assert m.features and all(f.startswith("int:") == (m.mode == "velocity") for f in m.features)
    top = [m.ranking[0][0] for m in paper.values()]
    assert any(name.startswith("int:") for name in top)
    assert all(m.mode == "position" for m in fit(rec).values())


def test_unknown_method_is_refused():
    with pytest.raises(ValueError, match="unknown method"):
        fit(record_session(preset("common"), Schedule(DEFAULT_ORDER[:2]), seed=0), "magic")


def test_strategy_validation():
    with pytest.raises(ValueError, match="both hands"):
        Strategy("palm_gap", "position", ("right",))
