"""Table-driven bad input: malformed files and values through the real ``gs`` entry point.

Every row is one bad input (a recording, profile, world, course, fleet file or a command-line
value of one of the commands). Run in-process through ``groundstation.cli.main``, each must
end with exit code 2 and exactly one line on stderr naming the file, key or value, and no
traceback anywhere. Gamepad mappings have no command of their own yet: their rows go
through ``GamepadMapping.load``, which must raise its one-line ``MappingError``.
"""

from __future__ import annotations

import copy
import gzip
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import yaml

from groundstation import cli
from groundstation.calibration.profile import builtin_path

pytestmark = pytest.mark.timeout(60)

# ---- valid documents that the rows break in one place --------------------------------------
HEADER = {"format": "gs-recording", "version": 1, "source": "test", "units": "mm", "hand_frame": "leap",
          "dofs": ["x", "y", "z", "s"], "maneuvers": [{"name": "right", "dof": "x", "start": 0.0, "end": 1.0}],
          "meta": {}}  # fmt: skip
HAND = {"palm": [90.0, 210.0, 10.0], "quat": [1.0, 0.0, 0.0, 0.0],
        "tips": [[45.0, 205.0, -20.0], [68.0, 210.0, -78.0], [90.0, 210.0, -85.0], [110.0, 210.0, -78.0],
                 [130.0, 207.0, -60.0]], "confidence": 0.9}  # fmt: skip


def frame_line(t_s: float, **over: Any) -> dict[str, Any]:
    t = t_s
    f: dict[str, Any] = {
        "t": t,
        "target": [0.1 * t, 0.0, 0.0, 1.5],
        "hands": {"right": copy.deepcopy(HAND), "left": None},
    }
    f.update(over)
    return f


def recording(header: Any = None, frames: list[Any] | None = None, raw_lines: dict[int, str] | None = None) -> str:
    """A recording's text; ``raw_lines`` replaces lines (1-based) with text as is."""
    lines = [json.dumps(HEADER if header is None else header)]
    lines += [json.dumps(f) for f in (frames if frames is not None else [frame_line(0.1 * k) for k in range(12)])]
    for n, text in (raw_lines or {}).items():
        lines[n - 1] = text
    return "\n".join(lines) + "\n"


def hand(**over: Any) -> dict[str, Any]:
    h = copy.deepcopy(HAND)
    h.update(over)
    return h


EXAMPLE = yaml.safe_load(Path(str(builtin_path("example"))).read_text())


def profile(edit: Any) -> str:
    """The shipped example profile with ``edit(doc)`` applied, as YAML."""
    doc = copy.deepcopy(EXAMPLE)
    edit(doc)
    return yaml.safe_dump(doc, sort_keys=False)


def _set(path: str, value: Any) -> Any:
    def edit(doc: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        node = doc
        for p in parents:
            node = node[p]
        node[last] = value

    return edit


def _delete(path: str) -> Any:
    def edit(doc: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        node = doc
        for p in parents:
            node = node[p]
        del node[last]

    return edit


GATE = "{type: gate, name: g1, center: [0, 10, 3], width: 6, height: 4}"


def course(extra: str = "", obstacles: str = GATE) -> str:
    return f"name: bad\n{extra}obstacles:\n  - {obstacles}\n"


@dataclass
class Row:
    id: str
    argv: list[str]
    expect: str  # must appear in the stderr line ({d} is the row's folder)
    files: dict[str, str | bytes] = field(default_factory=dict)


def rec(id: str, expect: str, content: str | bytes, name: str = "r.jsonl") -> Row:
    return Row(f"recording-{id}", ["profile", "evaluate", "--profiles-dir", "{d}/profiles", "example", f"{{d}}/{name}"],
               expect, {name: content})  # fmt: skip


def prof(id: str, expect: str, content: str | bytes) -> Row:
    return Row(f"profile-{id}", ["profile", "show", "--profiles-dir", "{d}/profiles", "bad"], expect,
               {"profiles/bad.yaml": content})  # fmt: skip


def world(id: str, expect: str, content: str | bytes) -> Row:
    return Row(f"world-{id}", ["sitl", "--world", "{d}/w.yaml", "--duration", "0.1", "--quiet", "--gcs-local-base",
                               "0", "--api-local-base", "0"], expect, {"w.yaml": content})  # fmt: skip


def fleet(id: str, expect: str, content: str | bytes) -> Row:
    return Row(f"fleet-{id}", ["status", "--fleet", "{d}/f.yaml", "--seconds", "0.5", "--no-tlog"], expect,
               {"f.yaml": content})  # fmt: skip


def crs(id: str, expect: str, content: str | bytes, command: str = "demo") -> Row:
    argv = ["demo", "--course", "{d}/c.yaml"] if command == "demo" else \
        ["fly", "--headless", "--sitl", "1", "--course", "{d}/c.yaml", "--timeout", "5", "--no-tlog"]  # fmt: skip
    return Row(f"course-{command}-{id}", argv, expect, {"c.yaml": content})


def flag(command: str, id: str, expect: str, *args: str, files: dict[str, str | bytes] | None = None) -> Row:
    return Row(f"cli-{command}-{id}", [command, *args], expect, files or {})


SITL_QUICK = ["--duration", "0.1", "--quiet", "--gcs-local-base", "0", "--api-local-base", "0"]
CALIBRATE = ["calibrate", "--profile", "newop", "--profiles-dir", "{d}/profiles", "--headless", "--speed", "0"]

ROWS: list[Row] = [
    # ---- recordings (gs profile evaluate; a few through gs calibrate --from-recording) -------------
    Row(
        "recording-missing",
        ["profile", "evaluate", "--profiles-dir", "{d}/p", "example", "{d}/nope.jsonl"],
        "{d}/nope.jsonl",
    ),
    rec("empty", "r.jsonl:1: empty file", ""),
    rec("not-json", "r.jsonl:1: bad JSON", "this is not json\n"),
    rec("header-list", "r.jsonl:1: header: expected a JSON object", "[1, 2]\n"),
    rec("format", "format: expected 'gs-recording'", recording({**HEADER, "format": "other"})),
    rec("version", "version: expected 1, got 2", recording({**HEADER, "version": 2})),
    rec("units", "units: expected 'mm'", recording({**HEADER, "units": "inch"})),
    rec("hand-frame", "hand_frame", recording({**HEADER, "hand_frame": "opencv"})),
    rec("dofs-wrong", "dofs: expected", recording({**HEADER, "dofs": ["x", "y"]})),
    rec("dofs-number", "dofs", recording({**HEADER, "dofs": 5})),
    rec("maneuvers-dict", "maneuvers: expected a list", recording({**HEADER, "maneuvers": {"a": 1}})),
    rec("maneuver-dof", "maneuvers[0].dof", recording({**HEADER, "maneuvers": [{"dof": "w", "start": 0, "end": 1}]})),
    rec(
        "maneuver-backwards",
        "maneuvers[0]: end 1.0 is not after start 2.0",
        recording({**HEADER, "maneuvers": [{"dof": "x", "start": 2.0, "end": 1.0}]}),
    ),
    rec(
        "maneuver-start-text",
        "maneuvers[0].start",
        recording({**HEADER, "maneuvers": [{"dof": "x", "start": "zero", "end": 1.0}]}),
    ),
    rec("meta-list", "meta: expected an object", recording({**HEADER, "meta": [1]})),
    rec("frame-bad-json", "r.jsonl:3: bad JSON", recording(raw_lines={3: '{"t": 0.1, "hands": '})),
    rec("frame-list", "r.jsonl:2: frame: expected a JSON object", recording(raw_lines={2: "[0.1]"})),
    rec("frame-no-t", "r.jsonl:2: missing key 't'", recording(frames=[{"hands": {}}])),
    rec("t-text", "t: expected a finite number", recording(frames=[frame_line(0.0, t="soon")])),
    rec("t-nan", "t: expected a finite number", recording(raw_lines={2: '{"t": NaN, "hands": {}}'})),
    rec("t-infinite", "t: expected a finite number", recording(raw_lines={2: '{"t": 1e999, "hands": {}}'})),
    rec(
        "t-backwards",
        "r.jsonl:4: t goes backwards",
        recording(frames=[frame_line(0.0), frame_line(0.2), frame_line(0.1)]),
    ),
    rec("target-length", "target", recording(frames=[frame_line(0.0, target=[1, 2, 3])])),
    rec("target-nan", "target", recording(raw_lines={2: '{"t": 0, "target": [0, 0, NaN, 1], "hands": {}}'})),
    rec("no-hands", "missing key 'hands'", recording(frames=[{"t": 0.0, "target": None}])),
    rec("hands-list", "hands: expected an object", recording(frames=[frame_line(0.0, hands=[1])])),
    rec(
        "hand-text",
        "hands.right: expected an object or null",
        recording(frames=[frame_line(0.0, hands={"right": "open", "left": None})]),
    ),
    rec(
        "hand-no-palm",
        "hands.right: missing key 'palm'",
        recording(frames=[frame_line(0.0, hands={"right": {"quat": [1, 0, 0, 0], "tips": []}})]),
    ),
    rec("palm-length", "hands.right.palm", recording(frames=[frame_line(0.0, hands={"right": hand(palm=[1, 2])})])),
    rec(
        "quat-not-unit",
        "hands.right.quat: expected a unit quaternion",
        recording(frames=[frame_line(0.0, hands={"right": hand(quat=[2, 0, 0, 0])})]),
    ),
    rec(
        "quat-text", "hands.right.quat", recording(frames=[frame_line(0.0, hands={"right": hand(quat=["a", 0, 0, 0])})])
    ),
    rec(
        "tips-four",
        "hands.right.tips",
        recording(frames=[frame_line(0.0, hands={"right": hand(tips=[[0, 0, 0]] * 4)})]),
    ),
    rec(
        "confidence",
        "hands.left.confidence: expected a number in 0..1",
        recording(frames=[frame_line(0.0, hands={"right": None, "left": hand(confidence=2.0)})]),
    ),
    rec("not-gzip", "r.jsonl.gz", b"plain text, not gzip", name="r.jsonl.gz"),
    rec("gzip-truncated", "r.jsonl.gz", gzip.compress(recording().encode())[:40], name="r.jsonl.gz"),
    rec("binary", "r.jsonl", bytes(range(256)) * 4),
    rec("latin1", "r.jsonl", recording().replace("test", "t\xe9st").encode("latin-1")),
    Row(
        "recording-directory",
        ["profile", "evaluate", "--profiles-dir", "{d}/p", "example", "{d}/adir"],
        "{d}/adir",
        {"adir/x": ""},
    ),
    Row(
        "recording-calibrate-bad",
        [*CALIBRATE, "--from-recording", "{d}/r.jsonl"],
        "r.jsonl:2: t: expected a finite",
        {"r.jsonl": recording(frames=[frame_line(0.0, t=None)])},
    ),
    Row(
        "recording-calibrate-no-maneuvers",
        [*CALIBRATE, "--from-recording", "{d}/r.jsonl"],
        "r.jsonl",
        {"r.jsonl": recording({**HEADER, "maneuvers": []})},
    ),
    # ---- profiles (gs profile show; gs demo --profile) ------------------------------------------------------
    prof("not-yaml", "bad.yaml: not valid YAML", "dofs: [unclosed\n"),
    prof("empty", "bad.yaml", ""),
    prof("list", "bad.yaml", "- 1\n- 2\n"),
    prof("format", "bad.yaml", profile(_set("format", "other"))),
    prof("version", "bad.yaml", profile(_set("version", 9))),
    prof("no-dofs", "bad.yaml", profile(_delete("dofs"))),
    prof("dof-missing", "bad.yaml", profile(_delete("dofs.y"))),
    prof("mode", "bad.yaml", profile(_set("dofs.x.mode", "banana"))),
    prof("feature", "bad.yaml", profile(_set("dofs.x.features", ["right.palm.w"]))),
    prof("weights-length", "bad.yaml", profile(_set("dofs.x.weights", [0.1, 0.2]))),
    prof("weights-nan", "bad.yaml", profile(_set("dofs.x.weights", [float("nan")]))),
    prof("std-zero", "bad.yaml", profile(_set("dofs.x.std", [0.0]))),
    prof("std-text", "bad.yaml", profile(_set("dofs.x.std", "wide"))),
    prof("min-cutoff", "bad.yaml", profile(_set("filter.min_cutoff_hz", -1.0))),
    prof("neutral-tau", "bad.yaml", profile(_set("filter.neutral_tau_s", -1.0))),
    prof("rest-zone", "bad.yaml", profile(_set("filter.rest_zone", 0.9))),
    prof("filter-text", "bad.yaml", profile(_set("filter", "smooth"))),
    prof("binary", "bad.yaml", b"\xff\xfe\x00\x01garbage"),
    flag("profile", "name", "profile name '../x'", "show", "--profiles-dir", "{d}/profiles", "../x"),
    flag("profile", "not-found", "profile 'nobody'", "show", "--profiles-dir", "{d}/profiles", "nobody"),
    Row(
        "profile-list-bad",
        ["profile", "list", "--profiles-dir", "{d}/profiles"],
        "bad.yaml",
        {"profiles/bad.yaml": profile(_set("dofs.x.mode", "banana"))},
    ),
    Row(
        "profile-demo-bad",
        ["demo", "--profile", "bad", "--profiles-dir", "{d}/profiles"],
        "bad.yaml",
        {"profiles/bad.yaml": profile(_set("dofs.s.features", []))},
    ),
    # ---- worlds (gs sitl --world) ----------------------------------------------------------------------------
    Row("world-missing", ["sitl", "--world", "{d}/nope.yaml", *SITL_QUICK], "{d}/nope.yaml"),
    world("not-yaml", "w.yaml: not valid YAML", "obstacles: [\n"),
    world("list", "w.yaml: expected a mapping", "- a\n"),
    world("unknown-key", "unknown key 'walls'", "walls: []\n"),
    world("obstacles-dict", "'obstacles' must be a list", "obstacles: {a: 1}\n"),
    world("type", "obstacles[0].type", "obstacles: [{type: cone, center: [0, 0, 0]}]\n"),
    world("no-center", "obstacles[0].center", "obstacles: [{type: sphere, radius: 1}]\n"),
    world("center-two", "obstacles[0].center", "obstacles: [{type: sphere, center: [0, 0], radius: 1}]\n"),
    world("center-nan", "obstacles[0].center", "obstacles: [{type: sphere, center: [0, .nan, 0], radius: 1}]\n"),
    world("radius-negative", "obstacles[0].radius", "obstacles: [{type: sphere, center: [0, 0, 0], radius: -1}]\n"),
    world("size-zero", "obstacles[0].size", "obstacles: [{type: box, center: [0, 0, 0], size: [1, 0, 1]}]\n"),
    world("yaw-text", "obstacles[0].yaw", "obstacles: [{type: box, center: [0, 0, 0], size: [1, 1, 1], yaw: north}]\n"),
    world("gate-width", "obstacles[0].width", "obstacles: [{type: gate, center: [0, 0, 3], height: 2}]\n"),
    world(
        "extra-key", "obstacles[0].colour", "obstacles: [{type: sphere, center: [0, 0, 0], radius: 1, colour: red}]\n"
    ),
    world("binary", "w.yaml", b"\xff\xfe\x00\x01garbage"),
    # ---- courses (gs demo --course, gs fly --course) -------------------------------------------------------
    flag("demo", "course-missing", "nope.yaml: no such course file", "--course", "{d}/nope.yaml"),
    crs(
        "no-gate",
        "a course needs at least one obstacle of type gate",
        course(obstacles="{type: sphere, center: [0, 5, 3], radius: 1}"),
    ),
    crs("altitude", "'start_altitude_m' must be a number in [1, 50]", course("start_altitude_m: 500\n")),
    crs("altitude-text", "'start_altitude_m'", course("start_altitude_m: high\n")),
    crs("not-yaml", "c.yaml: not valid YAML", "obstacles: [\n"),
    crs(
        "gate-height", "obstacles[0].height", course(obstacles="{type: gate, center: [0, 10, 3], width: 6, height: 0}")
    ),
    crs("no-gate", "a course needs at least one obstacle of type gate", "name: x\nobstacles: []\n", command="fly"),
    crs("binary", "c.yaml", b"\xff\xfe\x00\x01garbage", command="fly"),
    # ---- fleet files (gs status --fleet) ---------------------------------------------------------------------
    Row("fleet-missing", ["status", "--fleet", "{d}/nope.yaml", "--seconds", "0.5"], "{d}/nope.yaml"),
    fleet("not-yaml", "f.yaml: not valid YAML", "connections: [\n"),
    fleet("list", "f.yaml: expected a mapping", "- udpin:0.0.0.0:14550\n"),
    fleet("unknown-key", "unknown key 'vehicles'", "vehicles: 4\n"),
    fleet("connections-empty", "'connections' must be a non-empty list", "connections: []\n"),
    fleet("connections-number", "'connections'", "connections: [14550]\n"),
    fleet("gcs-sysid", "'gcs.sysid'", "gcs: {sysid: 0}\n"),
    fleet("gcs-key", "'gcs'", "gcs: {name: me}\n"),
    fleet("origin-lat", "'swarm_origin[0]'", "swarm_origin: [95, 8, 488]\n"),
    fleet("origin-two", "'swarm_origin'", "swarm_origin: [47, 8]\n"),
    fleet("rate-text", "'stream_rate_hz'", "stream_rate_hz: fast\n"),
    fleet("lost-nan", "'lost_after_s'", "lost_after_s: .nan\n"),
    fleet("url", "bogus:1", "connections: ['bogus:1']\n"),
    fleet("binary", "f.yaml", b"\xff\xfe\x00\x01garbage"),
    # ---- command-line values -----------------------------------------------------------------------------
    Row("cli-gs-unknown-command", ["hover"], "unknown command 'hover'"),
    flag("fly", "no-terminal", "needs a terminal (--headless", "--sitl", "1"),
    flag("fly", "sitl-zero", "--sitl", "--headless", "--sitl", "0"),
    flag("fly", "sitl-text", "--sitl", "--headless", "--sitl", "four"),
    flag("fly", "no-source", "--sitl", "--headless"),
    flag("fly", "connect-no-drones", "--drones", "--headless", "--connect", "udpin:127.0.0.1:0"),
    flag("fly", "pilot", "--pilot", "--headless", "--sitl", "1", "--pilot", "human"),
    flag(
        "fly",
        "report-exists",
        "--report",
        "--headless",
        "--sitl",
        "1",
        "--report",
        "{d}/r.json",
        files={"r.json": "{}"},
    ),
    flag("fly", "course-name", "gates9: no such course file", "--headless", "--sitl", "1", "--course", "gates9"),
    flag(
        "calibrate",
        "profile-name",
        "profile name 'bad name!'",
        "--profile",
        "bad name!",
        "--profiles-dir",
        "{d}/profiles",
    ),
    flag("calibrate", "speed", "--speed", "--profile", "op", "--speed", "-1", "--profiles-dir", "{d}/profiles"),
    flag(
        "calibrate",
        "repeat",
        "--repeat-untrusted",
        "--profile",
        "op",
        "--repeat-untrusted",
        "9",
        "--profiles-dir",
        "{d}/profiles",
    ),
    flag(
        "calibrate",
        "order",
        "--order",
        "--profile",
        "op",
        "--order",
        "left,sideways",
        "--profiles-dir",
        "{d}/profiles",
        "--headless",
        "--speed",
        "0",
    ),
    flag(
        "calibrate",
        "input",
        "telepathy",
        "--profile",
        "op",
        "--input",
        "telepathy",
        "--profiles-dir",
        "{d}/profiles",
        "--headless",
        "--speed",
        "0",
    ),
    flag("calibrate", "seed", "--seed", "--profile", "op", "--seed", "x"),
    flag("calibrate", "method", "--method", "--profile", "op", "--method", "magic"),
    flag("calibrate", "no-profile", "--profile", "--headless"),
    flag(
        "calibrate",
        "exists",
        "newop.yaml: exists",
        "--profile",
        "newop",
        "--profiles-dir",
        "{d}/profiles",
        files={"profiles/newop.yaml": "x: 1\n"},
    ),
    flag("profile", "action", "invalid choice: 'delete'", "delete", "x"),
    flag("profile", "evaluate-args", "recording", "evaluate", "example"),
    flag("sitl", "drones-zero", "--drones", "--drones", "0", *SITL_QUICK),
    flag("sitl", "drones-many", "--drones", "--drones", "5000", *SITL_QUICK),
    flag("sitl", "port", "--gcs-port", "--gcs-port", "70000", *SITL_QUICK),
    flag("sitl", "port-zero", "--gcs-port", "--gcs-port", "0", *SITL_QUICK),
    flag("sitl", "speed", "--speed", "--speed", "0", *SITL_QUICK),
    flag("sitl", "duration", "--duration", *SITL_QUICK[2:], "--duration", "-1"),
    flag("sitl", "origin", "--origin", "--origin", "1,2", *SITL_QUICK),
    flag("sitl", "origin-range", "--origin", "--origin", "95,8,488", *SITL_QUICK),
    flag("sitl", "wind", "--wind", "--wind", "a,b,c", *SITL_QUICK),
    flag("sitl", "gusts", "--gusts", "--gusts", "-1", *SITL_QUICK),
    flag("sitl", "autopilot", "nuttx", "--autopilot", "nuttx", *SITL_QUICK),
    flag("sitl", "param", "--param", "--param", "NO_SUCH_PARAM=1", *SITL_QUICK),
    flag("sitl", "param-range", "--param", "--param", "MIS_TAKEOFF_ALT=99999", *SITL_QUICK),
    flag("sitl", "param-form", "--param", "--param", "MIS_TAKEOFF_ALT", *SITL_QUICK),
    flag("sitl", "airframe", "{d}/nope.yaml", "--airframe", "{d}/nope.yaml", *SITL_QUICK),
    flag(
        "sitl", "airframe-bad", "af.yaml", "--airframe", "{d}/af.yaml", *SITL_QUICK, files={"af.yaml": "mass_kg: -1\n"}
    ),
    flag("sitl", "signing-key", "--signing-key", "--signing-key", "", *SITL_QUICK),
    flag("sitl", "summary-exists", "--summary", "--summary", "{d}/s.json", *SITL_QUICK, files={"s.json": "{}"}),
    flag("sitl", "sysid-start", "--sysid-start", "--sysid-start", "300", *SITL_QUICK),
    flag("replay", "missing", "{d}/nope.tlog", "{d}/nope.tlog"),
    flag("replay", "empty", "e.tlog: no MAVLink messages", "{d}/e.tlog", files={"e.tlog": b""}),
    flag("replay", "garbage", "g.tlog: no MAVLink messages", "{d}/g.tlog", files={"g.tlog": bytes(range(256)) * 8}),
    flag("replay", "directory", "{d}/adir", "{d}/adir", files={"adir/x": ""}),
    flag("replay", "no-arg", "tlog"),
    flag("status", "seconds", "--seconds", "--seconds", "0", "--no-tlog"),
    flag("status", "seconds-nan", "--seconds", "--seconds", "nan", "--no-tlog"),
    flag("status", "sysid", "--gcs-sysid", "--gcs-sysid", "300", "--seconds", "0.5", "--no-tlog"),
    flag("status", "compid", "--gcs-compid", "--gcs-compid", "x", "--seconds", "0.5", "--no-tlog"),
    flag("status", "signing-key", "--signing-key", "--signing-key", "", "--seconds", "0.5", "--no-tlog"),
    flag("status", "signing-key-ascii", "--signing-key", "--signing-key", "clé", "--seconds", "0.5", "--no-tlog"),
    flag("status", "connect", "bogus", "--connect", "bogus", "--seconds", "0.5", "--no-tlog"),
    flag(
        "status",
        "connect-port",
        "udpin:127.0.0.1:99999",
        "--connect",
        "udpin:127.0.0.1:99999",
        "--seconds",
        "0.5",
        "--no-tlog",
    ),
    flag("bench", "which", "invalid choice: 'gpu'", "gpu"),
    flag("bench", "seconds", "--seconds", "link", "--seconds", "0"),
    flag("bench", "repeat", "--repeat", "link", "--repeat", "0"),
    flag("bench", "sizes", "--sizes", "sitl", "--sizes", "a,b"),
    flag("bench", "sizes-range", "--sizes", "sitl", "--sizes", "0,5000"),
    flag("bench", "json-exists", "--json", "link", "--json", "{d}/b.json", files={"b.json": "{}"}),
    flag("demo", "drones", "--drones", "--drones", "0"),
    flag("demo", "drones-many", "--drones", "--drones", "99"),
    flag("demo", "autopilot", "--autopilot", "--autopilot", "inav"),
    flag("demo", "seconds", "--seconds", "--seconds", "x"),
    flag("demo", "profile", "profile 'nobody'", "--profile", "nobody", "--profiles-dir", "{d}/profiles"),
    flag("fly", "sitl-speed", "--sitl-speed", "--headless", "--sitl", "1", "--sitl-speed", "-2"),
    flag("fly", "timeout", "--timeout", "--headless", "--sitl", "1", "--timeout", "-5"),
    flag("fly", "duration", "--duration", "--headless", "--sitl", "1", "--course", "", "--duration", "nan"),
    flag("fly", "autopilot", "banana", "--headless", "--sitl", "1", "--autopilot", "banana"),
    flag("fly", "seconds", "--seconds", "--sitl", "1", "--seconds", "-1"),
]


def _run(
    row: Row, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> tuple[int, str, str]:
    for name, content in row.files.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
    monkeypatch.chdir(tmp_path)  # no ./profiles of the repository, no stray files elsewhere
    argv = [a.replace("{d}", str(tmp_path)) for a in row.argv]
    try:
        code = cli.main(argv)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("row", ROWS, ids=[r.id for r in ROWS])
def test_bad_input_is_one_line_exit_2(row: Row, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                      monkeypatch: pytest.MonkeyPatch):  # fmt: skip
    code, out, err = _run(row, tmp_path, capsys, monkeypatch)
    assert "Traceback" not in err and "Traceback" not in out, err
    lines = err.splitlines()
    assert code == 2, (code, err)
    assert len(lines) == 1, err
    assert row.expect.replace("{d}", str(tmp_path)) in lines[0], lines[0]


def test_the_table_covers_every_file_type_and_command():
    kinds = {r.id.split("-")[0] for r in ROWS}
    commands = {r.argv[0] for r in ROWS}
    assert {"recording", "profile", "world", "course", "fleet", "cli"} <= kinds
    assert {"fly", "calibrate", "profile", "sitl", "replay", "status", "bench", "demo"} <= commands
    assert len(ROWS) >= 60 and len({r.id for r in ROWS}) == len(ROWS)


# ---- gamepad mappings: no command reads one yet, so the loader itself -------------------------
MAPPINGS = [
    ("not-yaml", "axes: [\n", "m.yaml"),
    ("list", "- 1\n", "m.yaml"),
    ("dof", "axes: {w: {axis: 0}}\nbuttons: {}\n", "axes.w"),
    ("axis", "axes: {x: {axis: -1}}\nbuttons: {}\n", "axes.x.axis"),
    ("deadzone", "axes: {x: {axis: 0, deadzone: 1.5}}\nbuttons: {}\n", "axes.x.deadzone"),
    ("scale", "axes: {x: {axis: 0, scale: 0}}\nbuttons: {}\n", "axes.x.scale"),
    ("command", "axes: {}\nbuttons: {launch: 0}\n", "buttons.launch"),
    ("button", "axes: {}\nbuttons: {hold: x}\n", "buttons.hold"),
    ("missing", None, "nope.yaml"),
    ("binary", b"\xff\xfe\x00garbage", "m.yaml"),
]


@pytest.mark.parametrize(("content", "expect"), [(c, e) for _, c, e in MAPPINGS], ids=[i for i, _, _ in MAPPINGS])
def test_bad_gamepad_mapping_is_one_line_naming_the_key(content: str | bytes | None, expect: str, tmp_path: Path):
    from groundstation.hands.sources.gamepad import GamepadMapping, MappingError

    path = tmp_path / ("nope.yaml" if content is None else "m.yaml")
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content)
    with pytest.raises(MappingError) as info:
        GamepadMapping.load(path)
    message = str(info.value)
    assert "\n" not in message and expect in message and str(path.name) in message, message


# ---- a few through a real process: what a user's shell sees -------------------------------
SUBPROCESS = ["world-binary", "fleet-binary", "recording-dofs-number", "cli-sitl-drones-zero", "profile-binary"]


@pytest.mark.parametrize("row_id", SUBPROCESS)
def test_bad_input_in_a_subprocess(row_id: str, tmp_path: Path):
    import os
    import subprocess
    import sys

    row = next(r for r in ROWS if r.id == row_id)
    for name, content in row.files.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(content if isinstance(content, bytes) else content.encode())
    argv = [a.replace("{d}", str(tmp_path)) for a in row.argv]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    out = subprocess.run([sys.executable, "-m", "groundstation.cli", *argv], capture_output=True, text=True,
                         cwd=tmp_path, env=env, timeout=60)  # fmt: skip
    assert "Traceback" not in out.stderr + out.stdout
    assert out.returncode == 2 and len(out.stderr.splitlines()) == 1, out.stderr
    assert row.expect.replace("{d}", str(tmp_path)) in out.stderr
