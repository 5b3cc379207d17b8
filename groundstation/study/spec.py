"""The study file (``gs-study`` version 1, YAML): who flies, with which inputs, how often, in
which order, over which course, and what they are asked afterwards.

Loaded into frozen dataclasses and validated at load time; any problem is one
:class:`StudyError` naming the file and the key (``study.yaml: conditions[1].input: expected
one of hand, gamepad, keyboard, auto, got 'joystick'``). The keys are documented in the README
section "Experiment sessions".
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

FORMAT = "gs-study"
VERSION = 1
ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
CONDITION_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,15}$")
INPUTS = ("hand", "gamepad", "keyboard", "auto")
RULES = ("balanced-blocks", "alternating")

# The reference paper's questionnaire (its Table "Personal feedback questionnaire"). The paper
# gives the questions but not the answer options; these are the options its survey figure
# reports (remote / hand / no preference; "perfectly", "adequately", "somehow").
PAPER_QUESTIONNAIRE: tuple[dict[str, Any], ...] = (
    {"id": "Q1", "text": "Which interface did you prefer to control the position?",
     "choices": ["remote", "hand", "no preference"]},
    {"id": "Q2", "text": "Which interface did you prefer to control the expansion?",
     "choices": ["remote", "hand", "no preference"]},
    {"id": "Q3", "text": "Which interface did you prefer in general?",
     "choices": ["remote", "hand", "no preference"]},
    {"id": "Q4", "text": "Did the interface match the one you imagined during the calibration phase?",
     "choices": ["perfectly", "adequately", "somehow", "not at all"]},
    {"id": "Q5", "text": "Please give your personal feedback on the teleoperation experience", "choices": None},
)  # fmt: skip


class StudyError(ValueError):
    """A study file (or study folder) that cannot be used; the message names the file and key."""


@dataclass(frozen=True)
class SkillSpec:
    """A synthetic participant's skill (``groundstation.flight.operators.Skill``): reaction lag
    and motor noise on their first run, both shrinking by ``learning`` per further run."""

    lag_s: float = 0.35
    noise: float = 1.0
    learning: float = 0.0

    def at_run(self, run: int) -> tuple[float, float]:
        f = (1.0 - self.learning) ** max(run - 1, 0)
        return self.lag_s * f, self.noise * f


@dataclass(frozen=True)
class Participant:
    id: str
    profile: str  # the hand profile name for hand conditions (default: the participant id)
    synthetic: str | None = None  # a synthetic operator's strategy (a preset of hands.sources.synthetic)
    skill: SkillSpec = SkillSpec()


@dataclass(frozen=True)
class Condition:
    id: str  # short label used in the folder names and the report ("H", "R")
    input: str  # hand | gamepad | keyboard | auto
    label: str  # for the plots ("hand interface")


@dataclass(frozen=True)
class Question:
    id: str
    text: str
    choices: tuple[str, ...] | None  # None: free text


@dataclass(frozen=True)
class OrderRule:
    rule: str  # balanced-blocks | alternating
    seed: int


@dataclass(frozen=True)
class Study:
    name: str
    path: Path
    participants: tuple[Participant, ...]
    conditions: tuple[Condition, ...]
    runs_per_condition: int
    order: OrderRule
    course: str  # a built-in course name or a path (resolved against the study file's folder)
    drones: int
    autopilot: str
    sitl_speed: float
    timeout_s: float
    questionnaire: tuple[Question, ...]
    output: Path  # the study folder

    def participant(self, pid: str) -> Participant:
        for p in self.participants:
            if p.id == pid:
                return p
        known = ", ".join(p.id for p in self.participants)
        raise StudyError(f"{self.path}: participants: no participant {pid!r} (the study has {known})")

    def condition(self, cid: str) -> Condition:
        for c in self.conditions:
            if c.id == cid:
                return c
        raise StudyError(f"{self.path}: conditions: no condition {cid!r}")


class _Bad(Exception):
    pass


def _int(v: Any, key: str, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise _Bad(f"{key}: expected a whole number in [{lo}, {hi}], got {v!r}")
    return v


def _float(v: Any, key: str, lo: float, hi: float) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not lo <= v <= hi:
        raise _Bad(f"{key}: expected a number in [{lo:g}, {hi:g}], got {v!r}")
    return float(v)


def _text(v: Any, key: str) -> str:
    if isinstance(v, bool):
        raise _Bad(f"{key}: expected a text, got {str(v).lower()} (quote yes/no/on/off in YAML)")
    if not isinstance(v, str) or not v.strip():
        raise _Bad(f"{key}: expected a non-empty text, got {v!r}")
    return v.strip()


def _known_keys(obj: dict[str, Any], allowed: set[str], where: str) -> None:
    extra = sorted(set(obj) - allowed)
    if extra:
        raise _Bad(f"{where}{extra[0]}: unknown key (expected one of {', '.join(sorted(allowed))})")


def _participants(v: Any) -> tuple[Participant, ...]:
    if not isinstance(v, list) or not v:
        raise _Bad("participants: expected a non-empty list of ids or {id, profile} mappings")
    out: list[Participant] = []
    for k, item in enumerate(v):
        key = f"participants[{k}]"
        synthetic, skill = None, SkillSpec()
        if isinstance(item, str | int) and not isinstance(item, bool):
            pid, profile = str(item), str(item)
        elif isinstance(item, dict):
            _known_keys(item, {"id", "profile", "synthetic", "skill"}, f"{key}.")
            if "id" not in item:
                raise _Bad(f"{key}.id: missing")
            pid = str(item["id"])
            profile = str(item.get("profile", pid))
            if not ID_RE.match(profile):
                raise _Bad(f"{key}.profile: expected a profile name (letters, digits, '-', '_', '.'), got {profile!r}")
            synthetic = _synthetic(item.get("synthetic"), f"{key}.synthetic")
            skill = _skill(item.get("skill"), f"{key}.skill")
        else:
            raise _Bad(f"{key}: expected an id or a mapping with id, got {item!r}")
        if not ID_RE.match(pid):
            raise _Bad(f"{key}: expected an id of letters, digits, '-', '_' or '.', got {pid!r}")
        if any(p.id == pid for p in out):
            raise _Bad(f"{key}: participant {pid!r} listed twice")
        out.append(Participant(pid, profile, synthetic, skill))
    return tuple(out)


def _synthetic(v: Any, key: str) -> str | None:
    if v is None:
        return None
    from groundstation.hands.sources.synthetic import PRESETS

    if not isinstance(v, str) or v not in PRESETS:
        raise _Bad(f"{key}: expected a synthetic strategy, one of {', '.join(PRESETS)}, got {v!r}")
    return v


def _skill(v: Any, key: str) -> SkillSpec:
    if v is None:
        return SkillSpec()
    if not isinstance(v, dict):
        raise _Bad(f"{key}: expected a mapping with lag_s, noise and learning")
    _known_keys(v, {"lag_s", "noise", "learning"}, f"{key}.")
    d = SkillSpec()
    learning = _float(v.get("learning", d.learning), f"{key}.learning", 0.0, 0.95)
    return SkillSpec(_float(v.get("lag_s", d.lag_s), f"{key}.lag_s", 0.0, 2.0),
                     _float(v.get("noise", d.noise), f"{key}.noise", 0.0, 10.0), learning)  # fmt: skip


def _conditions(v: Any) -> tuple[Condition, ...]:
    if not isinstance(v, list) or len(v) < 2:
        raise _Bad("conditions: expected a list of at least two conditions ({id, input})")
    out: list[Condition] = []
    for k, item in enumerate(v):
        key = f"conditions[{k}]"
        if not isinstance(item, dict):
            raise _Bad(f"{key}: expected a mapping with id and input, got {item!r}")
        _known_keys(item, {"id", "input", "label"}, f"{key}.")
        for req in ("id", "input"):
            if req not in item:
                raise _Bad(f"{key}.{req}: missing")
        cid = item["id"]
        if not isinstance(cid, str) or not CONDITION_RE.match(cid):
            raise _Bad(f"{key}.id: expected a short label (a letter, then letters, digits, '_'), got {cid!r}")
        if any(c.id == cid for c in out):
            raise _Bad(f"{key}.id: condition {cid!r} listed twice")
        if item["input"] not in INPUTS:
            raise _Bad(f"{key}.input: expected one of {', '.join(INPUTS)}, got {item['input']!r}")
        label = _text(item.get("label", f"{cid} ({item['input']})"), f"{key}.label")
        out.append(Condition(cid, item["input"], label))
    return tuple(out)


def _order(v: Any) -> OrderRule:
    if v is None:
        return OrderRule("balanced-blocks", 0)
    if not isinstance(v, dict):
        raise _Bad("order: expected a mapping with rule and seed")
    _known_keys(v, {"rule", "seed"}, "order.")
    rule = v.get("rule", "balanced-blocks")
    if rule not in RULES:
        raise _Bad(f"order.rule: expected one of {', '.join(RULES)}, got {rule!r}")
    return OrderRule(rule, _int(v.get("seed", 0), "order.seed", 0, 2**32 - 1))


def _questionnaire(v: Any) -> tuple[Question, ...]:
    items = list(PAPER_QUESTIONNAIRE) if v is None else v
    if not isinstance(items, list):
        raise _Bad("questionnaire: expected a list of questions ({id, text, choices})")
    out: list[Question] = []
    for k, item in enumerate(items):
        key = f"questionnaire[{k}]"
        if not isinstance(item, dict):
            raise _Bad(f"{key}: expected a mapping with id, text and choices")
        _known_keys(item, {"id", "text", "choices"}, f"{key}.")
        if "id" not in item:
            raise _Bad(f"{key}.id: missing")
        qid = item["id"]
        if not isinstance(qid, str) or not CONDITION_RE.match(qid):
            raise _Bad(f"{key}.id: expected a short label such as Q1, got {qid!r}")
        if any(q.id == qid for q in out):
            raise _Bad(f"{key}.id: question {qid!r} listed twice")
        text = _text(item.get("text"), f"{key}.text")
        choices = item.get("choices")
        if choices is not None:
            if not isinstance(choices, list) or len(choices) < 2:
                raise _Bad(f"{key}.choices: expected a list of at least two answers, or null for free text")
            choices = [_text(c, f"{key}.choices") for c in choices]
            if len(set(choices)) != len(choices):
                raise _Bad(f"{key}.choices: an answer is listed twice")
        out.append(Question(qid, text, None if choices is None else tuple(choices)))
    return tuple(out)


TOP_KEYS = {"format", "version", "name", "participants", "conditions", "runs_per_condition", "order", "course",
            "drones", "autopilot", "sitl_speed", "timeout_s", "questionnaire", "output"}  # fmt: skip


def study_from_dict(obj: Any, path: Path) -> Study:
    if not isinstance(obj, dict):
        raise _Bad("expected a YAML mapping")
    _known_keys(obj, TOP_KEYS, "")
    if obj.get("format") != FORMAT:
        raise _Bad(f"format: expected {FORMAT!r}, got {obj.get('format')!r}")
    if obj.get("version") != VERSION:
        raise _Bad(f"version: expected {VERSION}, got {obj.get('version')!r}")
    for req in ("name", "participants", "conditions"):
        if req not in obj:
            raise _Bad(f"{req}: missing")
    name = obj["name"]
    if not isinstance(name, str) or not ID_RE.match(name):
        raise _Bad(f"name: expected letters, digits, '-', '_' or '.', got {name!r}")
    autopilot = obj.get("autopilot", "px4")
    if not isinstance(autopilot, str) or not set(autopilot.split(",")) <= {"px4", "ardupilot"}:
        raise _Bad(f"autopilot: expected px4, ardupilot or a comma list of them, got {autopilot!r}")
    course = _text(obj.get("course", "gates4"), "course")
    output = obj.get("output")
    out_dir = path.parent / (name if output is None else _text(output, "output"))
    return Study(
        name=name, path=path,
        participants=_participants(obj["participants"]),
        conditions=_conditions(obj["conditions"]),
        runs_per_condition=_int(obj.get("runs_per_condition", 5), "runs_per_condition", 1, 100),
        order=_order(obj.get("order")),
        course=course,
        drones=_int(obj.get("drones", 4), "drones", 1, 254),
        autopilot=autopilot,
        sitl_speed=_float(obj.get("sitl_speed", 1.0), "sitl_speed", 0.1, 100.0),
        timeout_s=_float(obj.get("timeout_s", 240.0), "timeout_s", 1.0, 3600.0),
        questionnaire=_questionnaire(obj.get("questionnaire")),
        output=out_dir,
    )  # fmt: skip


def parse_study(text: str, path: Path) -> Study:
    try:
        obj = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise StudyError(f"{path}: not valid YAML{where}") from None
    try:
        return study_from_dict(obj, path)
    except _Bad as e:
        raise StudyError(f"{path}: {e}") from None


def load_study(path: str | Path) -> Study:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise StudyError(f"{path}: cannot read: {e.strerror or e}") from None
    return parse_study(text, path)


def course_argument(study: Study) -> str:
    """What ``gs fly --course`` gets: a built-in name as is, a file relative to the study file."""
    from groundstation.course.course import BUILTIN

    if study.course in BUILTIN:
        return study.course
    p = Path(study.course)
    return str(p if p.is_absolute() else study.path.parent / p)
