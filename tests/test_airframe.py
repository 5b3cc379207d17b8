"""Airframe files: the bundled default is complete and sourced; bad files name file and key."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from sitl.airframe import load_airframe, parse_airframe
from sitl.errors import ConfigError


def _default_data() -> dict:
    from importlib import resources

    return yaml.safe_load(resources.files("sitl").joinpath("airframes/quad_x_1kg.yaml").read_text())


def test_default_airframe_is_a_1kg_quad_with_sources():
    af = load_airframe()
    assert af.mass_kg == pytest.approx(1.0)
    assert 0.3 < af.hover_thrust_frac < 0.6  # thrust-to-weight between 1.7 and 3.3
    data = _default_data()
    for key, entry in data.items():
        if key == "name":
            continue
        assert entry["unit"] and entry["source"].strip(), key


@pytest.mark.parametrize(
    "mutate, expected",
    [
        (lambda d: d.pop("mass"), "missing key 'mass'"),
        (lambda d: d["mass"].update(unit="g"), "key 'mass' has unit 'g', expected 'kg'"),
        (lambda d: d["mass"].update(value="heavy"), "key 'mass' must be a finite number"),
        (lambda d: d["mass"].update(value=-1), "key 'mass' = -1 is outside"),
        (lambda d: d["arm_length"].pop("source"), "key 'arm_length' needs a 'source'"),
        (lambda d: d.update(wings={"value": 2}), "unknown key 'wings'"),
        (lambda d: d["motor_max_thrust"].update(value=2.0), "four motors cannot lift"),
        (lambda d: d["battery_ocv_soc"].update(value=[0.0, 0.5]), "differ in length"),
    ],
)
def test_malformed_airframes(mutate, expected, tmp_path: Path):
    data = copy.deepcopy(_default_data())
    mutate(data)
    path = tmp_path / "frame.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as err:
        load_airframe(path)
    assert str(err.value).startswith(f"{path}: ") and expected in str(err.value)


def test_parse_rejects_non_mapping():
    with pytest.raises(ConfigError, match="expected a mapping"):
        parse_airframe([1, 2], "x.yaml")
