"""The trial order: seeded, every condition in every block, counter-balanced across participants."""

from __future__ import annotations

import dataclasses
import itertools
from collections import Counter
from pathlib import Path

from groundstation.study.order import trial_order
from groundstation.study.spec import Participant, Study, load_study

from .fixtures import write_study


def _study(tmp: Path, conditions: int = 2, participants: int = 4, runs: int = 5, seed: int = 7,
           rule: str = "balanced-blocks") -> Study:  # fmt: skip
    inputs = ["hand", "gamepad", "keyboard", "auto"]
    conds = "".join(f"  - {{id: C{k}, input: {inputs[k]}}}\n" for k in range(conditions))
    pids = ", ".join(f"P{k}" for k in range(participants))
    text = (f"format: gs-study\nversion: 1\nname: s\nparticipants: [{pids}]\n"
            f"conditions:\n{conds}runs_per_condition: {runs}\norder: {{rule: {rule}, seed: {seed}}}\n")  # fmt: skip
    return load_study(write_study(tmp, text))


def _seq(study: Study, pid: str) -> list[str]:
    return [t.condition for t in trial_order(study, pid)]


def test_each_block_holds_each_condition_once_and_runs_count_per_condition(tmp_path: Path):
    s = _study(tmp_path, conditions=3, participants=6, runs=4)
    for p in s.participants:
        order = trial_order(s, p.id)
        assert [t.slot for t in order] == list(range(1, 13))
        for b in range(4):
            assert sorted(t.condition for t in order[3 * b : 3 * b + 3]) == ["C0", "C1", "C2"]
        for c in ("C0", "C1", "C2"):
            assert [t.run for t in order if t.condition == c] == [1, 2, 3, 4]
        # never more than two of a kind in a row
        assert max(len(list(g)) for _, g in itertools.groupby(t.condition for t in order)) <= 2
    assert trial_order(s, "P0")[4].name == f"05-{trial_order(s, 'P0')[4].condition}-2"


def test_counter_balanced_within_each_group_of_k_factorial_participants(tmp_path: Path):
    for k, n in ((2, 4), (3, 12)):
        s = _study(tmp_path, conditions=k, participants=n, runs=5)
        seqs = [_seq(s, p.id) for p in s.participants]
        group = len(list(itertools.permutations(range(k))))
        for g0 in range(0, n, group):
            members = seqs[g0 : g0 + group]
            for slot in range(k * 5):
                # each condition sits at each trial position equally often in the group
                assert set(Counter(seq[slot] for seq in members).values()) == {group // k}, (k, g0, slot)


def test_seeded_and_pseudo_random(tmp_path: Path):
    a = _study(tmp_path, seed=7)
    again = _study(tmp_path, seed=7)
    assert [_seq(a, p.id) for p in a.participants] == [_seq(again, p.id) for p in a.participants]
    seqs = {tuple(_seq(_study(tmp_path, seed=s), "P0")) for s in range(20)}
    assert len(seqs) > 10  # the seed changes the order (2^5 = 32 possible)
    # within one participant the blocks are not a fixed alternation
    assert tuple(_seq(a, "P0")[0:2]) != tuple(_seq(a, "P0")[4:6])


def test_appending_participants_keeps_earlier_orders(tmp_path: Path):
    s = _study(tmp_path, participants=3)
    more = dataclasses.replace(s, participants=(*s.participants, Participant("late", "late")))
    assert [_seq(s, p.id) for p in s.participants] == [_seq(more, p.id) for p in s.participants]


def test_alternating_rule_rotates_the_first_condition(tmp_path: Path):
    s = _study(tmp_path, participants=3, runs=3, rule="alternating")
    assert _seq(s, "P0") == ["C0", "C1"] * 3
    assert _seq(s, "P1") == ["C1", "C0"] * 3
    assert _seq(s, "P2") == ["C0", "C1"] * 3


def test_known_order_for_seed_7(tmp_path: Path):
    # Pinned, so that a change to the rule shows up: a study in progress depends on it.
    s = _study(tmp_path, participants=2, seed=7)
    names = [" ".join(t.name for t in trial_order(s, p)) for p in ("P0", "P1")]
    assert names == ["01-C0-1 02-C1-1 03-C0-2 04-C1-2 05-C1-3 06-C0-3 07-C1-4 08-C0-4 09-C1-5 10-C0-5",
                     "01-C1-1 02-C0-1 03-C1-2 04-C0-2 05-C0-3 06-C1-3 07-C0-4 08-C1-4 09-C0-5 10-C1-5"]  # fmt: skip
