"""The study file: defaults, the paper's questionnaire, and one-line errors naming file and key."""

from __future__ import annotations

from pathlib import Path

import pytest

from groundstation.study.cli import main as study_main
from groundstation.study.spec import StudyError, load_study

from .fixtures import STUDY_YAML, write_study


def test_loads_with_the_papers_defaults(tmp_path: Path):
    s = load_study(write_study(tmp_path))
    assert [p.id for p in s.participants] == ["P01", "P02"]
    assert [p.profile for p in s.participants] == ["P01", "P02"]  # profile defaults to the id
    assert [(c.id, c.input) for c in s.conditions] == [("H", "hand"), ("R", "gamepad")]
    assert s.runs_per_condition == 2 and s.order.rule == "balanced-blocks" and s.order.seed == 3
    assert s.output == tmp_path / "tiny"  # the study's name, beside the study file
    assert s.sitl_speed == 1.0 and s.timeout_s == 240.0 and s.autopilot == "px4"
    q = s.questionnaire
    assert [x.id for x in q] == ["Q1", "Q2", "Q3", "Q4", "Q5"]
    assert q[0].text == "Which interface did you prefer to control the position?"
    assert q[0].choices == ("remote", "hand", "no preference")
    assert q[3].choices == ("perfectly", "adequately", "somehow", "not at all")
    assert q[4].choices is None  # free text


def test_questionnaire_and_participants_are_configurable(tmp_path: Path):
    text = STUDY_YAML.replace("participants: [P01, P02]", "participants: [{id: S1, profile: alice}, 7]")
    text += "questionnaire:\n  - {id: A, text: Easy, choices: ['yes', 'no']}\n  - {id: B, text: Anything else}\n"
    text += "output: results/run-1\n"
    s = load_study(write_study(tmp_path, text))
    assert [(p.id, p.profile) for p in s.participants] == [("S1", "alice"), ("7", "7")]
    assert [(x.id, x.choices) for x in s.questionnaire] == [("A", ("yes", "no")), ("B", None)]
    assert s.output == tmp_path / "results" / "run-1"


BAD = [
    ("format: gs-study", "format: gs-profile", "format: expected 'gs-study'"),
    ("version: 1", "version: 2", "version: expected 1"),
    ("name: tiny", "name: 'a b'", "name: expected letters"),
    ("participants: [P01, P02]", "participants: []", "participants: expected a non-empty list"),
    ("participants: [P01, P02]", "participants: [P01, P01]", "participants[1]: participant 'P01' listed twice"),
    ("participants: [P01, P02]", "participants: [P01, 'x/y']", "participants[1]: expected an id"),
    ("participants: [P01, P02]", "participants: [P01, {profile: a}]", "participants[1].id: missing"),
    ("input: gamepad", "input: joystick", "conditions[1].input: expected one of hand, gamepad, keyboard, auto"),
    ("{id: R, input: gamepad, label: remote controller}", "{id: H, input: gamepad}", "conditions[1].id: condition"),
    ("{id: R, input: gamepad, label: remote controller}", "{input: gamepad}", "conditions[1].id: missing"),
    ("{id: R, input: gamepad, label: remote controller}", "{id: R, input: gamepad, colour: red}",
     "conditions[1].colour: unknown key"),
    ("runs_per_condition: 2", "runs_per_condition: 0", "runs_per_condition: expected a whole number in [1, 100]"),
    ("runs_per_condition: 2", "runs_per_condition: 2.5", "runs_per_condition: expected a whole number"),
    ("rule: balanced-blocks", "rule: random", "order.rule: expected one of balanced-blocks, alternating"),
    ("seed: 3", "seed: -1", "order.seed: expected a whole number"),
    ("drones: 4", "drones: 300", "drones: expected a whole number in [1, 254]"),
    ("drones: 4", "drones: 4\nautopilot: betaflight", "autopilot: expected px4, ardupilot"),
    ("drones: 4", "drones: 4\nsitl_speed: .nan", "sitl_speed: expected a number"),
    ("drones: 4", "drones: 4\nquestionnaire: [{id: Q1, text: Fine, choices: [yes]}]",
     "questionnaire[0].choices: expected a list of at least two answers"),
    ("drones: 4", "drones: 4\nquestionnaire: [{id: Q1, choices: [a, b]}]", "questionnaire[0].text: expected"),
    ("drones: 4", "drones: 4\nrunz: 5", "runz: unknown key"),
    ("course: gates4", "course: [1, 2]", "course: expected a non-empty text"),
    ("drones: 4", "drones: 4\nquestionnaire: [{id: Q1, text: Easy, choices: [yes, no]}]",
     "questionnaire[0].choices: expected a text, got true (quote yes/no"),
]  # fmt: skip


@pytest.mark.parametrize("old, new, expected", BAD)
def test_bad_study_file_is_one_line_naming_file_and_key(tmp_path: Path, old: str, new: str, expected: str,
                                                        capsys: pytest.CaptureFixture[str]):  # fmt: skip
    assert old in STUDY_YAML
    path = write_study(tmp_path, STUDY_YAML.replace(old, new, 1))
    with pytest.raises(StudyError) as e:
        load_study(path)
    assert str(e.value).startswith(f"{path}: ")
    assert expected in str(e.value)
    assert study_main(["order", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("gs study: error: ") and expected in err


def test_unreadable_and_invalid_yaml(tmp_path: Path):
    with pytest.raises(StudyError, match=r"nope\.yaml: cannot read"):
        load_study(tmp_path / "nope.yaml")
    path = write_study(tmp_path, "format: gs-study\nparticipants: [P01\n")
    with pytest.raises(StudyError, match=r"study\.yaml: not valid YAML at line"):
        load_study(path)


def test_the_readme_example_parses_and_orders_as_documented():
    import re

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    section = readme[readme.index("## Experiment sessions") :]
    block = re.search(r"```yaml\n(.*?)```", section, re.S)
    assert block is not None
    from groundstation.study.order import trial_order
    from groundstation.study.spec import parse_study

    s = parse_study(block.group(1), Path("/studies/study.yaml"))
    assert s.output == Path("/studies/hand-vs-remote") and s.participants[2].profile == "alice"
    assert " ".join(t.condition for t in trial_order(s, "P01")) == "H R H R R H R H R H"
    assert " ".join(t.condition for t in trial_order(s, "P02")) == "R H R H H R H R H R"
