"""Profiles: round trip, validation that names the file and key, no overwrite, where they are found."""

from __future__ import annotations

import copy
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from groundstation.calibration import profile as prof
from groundstation.calibration.fit import fit
from groundstation.calibration.schedule import Schedule
from groundstation.hands.sources.synthetic import preset, record_session


@pytest.fixture(scope="module")
def models():
    return fit(record_session(preset("asymmetric"), Schedule(), seed=1))


def test_round_trip(tmp_path: Path, models):
    p = prof.Profile("alice", models, recording="recordings/a.jsonl.gz")
    path = prof.save_profile(p, tmp_path / "alice.yaml")
    back = prof.load_profile(path)
    assert back.name == "alice" and back.recording == "recordings/a.jsonl.gz" and back.method == "default"
    for d in "xyzs":
        a, b = models[d], back.dofs[d]
        assert (a.mode, a.features, a.trusted, a.hands) == (b.mode, b.features, b.trusted, b.hands)
        assert np.allclose(a.weights, b.weights, atol=1e-8) and np.allclose(a.std, b.std, atol=1e-8)
        if a.mode == "velocity":
            assert np.allclose(a.neutral, b.neutral, atol=1e-5) and np.allclose(a.deadband, b.deadband, atol=1e-5)
        assert set(a.fallback) == set(b.fallback)
        for h, f in a.fallback.items():
            g = b.fallback[h]
            assert (f.mode, f.features, f.hands) == (g.mode, g.features, g.hands) and g.fallback == {}
            assert np.allclose(f.weights, g.weights, atol=1e-8) and f.intercept == pytest.approx(g.intercept)
    # The gap between the palms, right hand weighted: the right hand alone can carry it.
    assert list(back.dofs["s"].fallback) == ["right"]
    assert {m.mode for m in back.dofs.values()} == {"position", "velocity"}
    assert [p.name for p in tmp_path.iterdir()] == ["alice.yaml"]  # no temporary file left
    assert path.stat().st_mode & 0o644 == 0o644


def test_never_overwritten_without_force(tmp_path: Path, models):
    path = prof.save_profile(prof.Profile("a", models), tmp_path / "a.yaml")
    text = path.read_text()
    with pytest.raises(FileExistsError, match="--force"):
        prof.save_profile(prof.Profile("a", models, method="paper"), path)
    assert path.read_text() == text
    prof.save_profile(prof.Profile("a", models, method="paper"), path, force=True)
    assert prof.load_profile(path).method == "paper"


def _broken(doc: dict, where: str, value: object) -> dict:
    keys = where.split(".")
    node = doc
    for k in keys[:-1]:
        node = node[k]
    if value is KeyError:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return doc


BAD = [
    ("format", "format", "other", "format: expected 'gs-profile'"),
    ("version", "version", 3, "version: expected 1"),
    ("name", "name", "a b", "name: expected"),
    ("dof missing", "dofs.z", KeyError, "dofs.z: missing"),
    ("mode", "dofs.x.mode", "joystick", "dofs.x.mode: expected position or velocity"),
    ("weights length", "dofs.x.weights", [1.0, 2.0, 3.0, 4.0, 5.0], "dofs.x.weights: expected a list of"),
    ("unknown feature", "dofs.z.features", ["right.palm.w"], "dofs.z.features: unknown feature 'right.palm.w'"),
    ("int in position", "dofs.z.features", ["int:right.palm.y"], "in a position DoF"),
    ("std", "dofs.z.std", [0.0], "dofs.z.std: expected a positive number"),
    ("nan", "dofs.z.intercept", float("nan"), "dofs.z.intercept: expected a finite number"),
    ("neutral", "dofs.x.neutral", KeyError, "dofs.x.neutral: missing"),
    ("hands", "dofs.x.hands", ["middle"], "dofs.x.hands"),
    ("filter", "filter.min_cutoff_hz", -1, "filter.min_cutoff_hz: expected a positive number"),
    ("extra dof", "dofs.w", {}, "dofs.w: unknown DoF"),
    ("fallback hand", "dofs.s.fallback", {"thumb": {}}, "dofs.s.fallback: expected a mapping of right and/or left"),
    (
        "fallback mode",
        "dofs.s.fallback.right.mode",
        "velocity",
        "dofs.s.fallback.right.features: 'right.palm.x' in a velocity DoF",
    ),
    ("fallback other hand", "dofs.s.fallback.right.features", ["left.palm.x", "left.palm.z"], "not a right-hand"),
    ("fallback weights", "dofs.s.fallback.right.weights", [1.0], "dofs.s.fallback.right.weights: expected a list"),
]


@pytest.mark.parametrize(("case", "where", "value", "message"), BAD, ids=[b[0] for b in BAD])
def test_validation_names_file_and_key(tmp_path: Path, models, case, where, value, message):
    good = prof.save_profile(prof.Profile("a", models), tmp_path / "good.yaml")
    doc = yaml.safe_load(good.read_text())
    assert doc["dofs"]["x"]["mode"] == "velocity" and doc["dofs"]["z"]["mode"] == "position"
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(_broken(doc, where, value)))
    with pytest.raises(prof.ProfileError) as err:
        prof.load_profile(bad)
    assert str(err.value).startswith(f"{bad}: ") and message in str(err.value) and "\n" not in str(err.value)


def test_a_fallback_must_share_its_dofs_mode_and_has_none_of_its_own(tmp_path: Path, models):
    doc = yaml.safe_load(prof.save_profile(prof.Profile("a", models), tmp_path / "good.yaml").read_text())
    assert doc["dofs"]["s"]["mode"] == "position" and doc["dofs"]["x"]["features"] == ["int:right.palm.roll"]
    cases = [
        # a valid right-hand velocity mapping (x's) as the fallback of the position DoF s
        ({**doc["dofs"]["x"], "fallback": None}, "dofs.s.fallback.right.mode: expected position (the DoF's mode)"),
        ({**doc["dofs"]["s"]["fallback"]["right"], "fallback": {}}, "dofs.s.fallback.right.fallback: a fallback"),
    ]
    for fallback, message in cases:
        bad = copy.deepcopy(doc)
        bad["dofs"]["s"]["fallback"]["right"] = fallback
        path = tmp_path / "bad.yaml"
        path.write_text(yaml.safe_dump(bad))
        with pytest.raises(prof.ProfileError, match=re.escape(message)):
            prof.load_profile(path)


def test_not_yaml_names_the_line(tmp_path: Path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: gs-profile\ndofs: [\n")
    with pytest.raises(prof.ProfileError, match=r"bad.yaml: not valid YAML at line \d"):
        prof.load_profile(bad)


def test_profiles_dir_is_local_when_it_exists_else_user_data(tmp_path: Path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    assert prof.default_profiles_dir() == tmp_path / "xdg" / "gs" / "profiles"
    (tmp_path / "profiles").mkdir()
    assert prof.default_profiles_dir() == Path("profiles")
    assert prof.recordings_dir(Path("profiles")) == Path("recordings")
    assert prof.profiles_dir("elsewhere") == Path("elsewhere")


def test_the_shipped_example_is_valid_and_found_everywhere(tmp_path: Path):
    path = prof.find_profile("example", tmp_path)
    example = prof.load_profile(path)
    assert all(m.trusted for m in example.dofs.values())
    assert {d: m.mode for d, m in example.dofs.items()} == dict.fromkeys("xyzs", "position")
    assert [n for n, _ in prof.list_profiles(tmp_path)] == ["example"]
    with pytest.raises(prof.ProfileError, match=r"no .*nobody\.yaml"):
        prof.find_profile("nobody", tmp_path)
