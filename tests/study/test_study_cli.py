"""``gs study`` on the command line: wired into gs, fast help, answers, one-line refusals."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.cli import USAGE
from groundstation.cli import main as gs_main

from .fixtures import write_study


def test_gs_lists_and_dispatches_study(capsys: pytest.CaptureFixture[str]):
    assert "\n  study      " in USAGE
    with pytest.raises(SystemExit) as e:
        gs_main(["study", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert all(a in out for a in ("run", "order", "answer", "report"))


def test_study_help_imports_nothing_heavy():
    code = (
        "import sys, contextlib, io\n"
        "from groundstation.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try:\n"
        "        main(['study', '--help'])\n"
        "    except SystemExit:\n"
        "        pass\n"
        "print(sorted(m for m in ('numpy', 'scipy', 'matplotlib', 'yaml') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_order_and_answer(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    path = write_study(tmp_path)
    assert gs_main(["study", "order", str(path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split(":")[0] for ln in lines] == ["P01", "P02"]
    assert sorted(lines[0].split(": ")[1].split()) == ["H1", "H2", "R1", "R2"]
    args = ["study", "answer", str(path), "--participant", "P02", "Q1=hand", "Q2=remote", "Q3=no preference",
            "Q4=adequately", "Q5=the sensor lost my hand twice"]  # fmt: skip
    assert gs_main(args) == 0
    saved = json.loads((tmp_path / "tiny" / "participants" / "P02" / "answers.json").read_text())
    assert saved["format"] == "gs-study-answers" and saved["answers"]["Q5"] == "the sensor lost my hand twice"
    capsys.readouterr()
    assert gs_main(args) == 2  # answered already
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "has answered already (use --force to replace)" in err
    assert gs_main([*args[:-1], "Q5=changed my mind", "--force"]) == 0


@pytest.mark.parametrize("argv, expected", [
    (["run", "{study}", "--participant", "P01"], "P01's hand trials need a hand tracker (--input leap, camera"),
    (["run", "{study}", "--participant", "P01", "--input", "keyboard"], "hand tracker (--input leap, camera or "
                                                                        "replay:FILE, got 'keyboard')"),
    (["run", "{study}", "--participant", "P01", "--input", "replay:{study}"], "study.yaml"),
    (["run", "{keys}", "--participant", "P01"], "the study app needs a terminal (--headless flies"),
    (["run", "{keys}", "--participant", "P01", "--trials", "1"], "--trials: for --headless runs"),
    (["run", "{study}", "--participant", "P01", "--headless", "--input", "leap"], "--input: for the study app"),
    (["run", "{study}", "--participant", "P01", "--headless", "--trials", "0"], "--trials: expected at least 1"),
    (["run", "{study}", "--participant", "P09", "--headless"], "no participant 'P09'"),
    (["answer", "{study}", "--participant", "P01", "Q1"], "expected Q1=hand"),
    (["answer", "{study}", "--participant", "P01", "Q1=car"], "questionnaire Q1: expected one of remote, hand"),
    (["run", "{bad_course}", "--participant", "P01", "--headless"], "no such course file"),
])  # fmt: skip
def test_refusals_are_one_line(tmp_path: Path, argv: list[str], expected: str, capsys: pytest.CaptureFixture[str]):
    files = {"study": str(write_study(tmp_path))}
    text = (tmp_path / "study.yaml").read_text().replace("course: gates4", "course: nowhere.yaml")
    files["bad_course"] = str(write_study(tmp_path, text, "bad.yaml"))
    keys = (tmp_path / "study.yaml").read_text().replace("input: hand", "input: keyboard")
    files["keys"] = str(write_study(tmp_path, keys, "keys.yaml"))
    with pytest.raises(SystemExit) as e:
        code = gs_main(["study", *(a.format(**files) for a in argv)])
        raise SystemExit(code)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expected in err, err
    assert not list(tmp_path.rglob("trial.json")) and not list(tmp_path.rglob("answers.json"))  # nothing started
