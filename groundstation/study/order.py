"""The order of a participant's trials: pseudo-randomised, seeded, counter-balanced.

A participant flies ``runs_per_condition`` blocks; each block holds every condition once.

``balanced-blocks`` (the default). Participants are taken in the study file's order, in groups
of k! (k conditions; 2 for H and R). Within a group, for every block, the k! orderings of the
conditions are dealt out one per participant after a shuffle seeded by (seed, block, group).
So in every block of every complete group each condition sits at each position equally often
(counter-balanced), while one participant's sequence of blocks is pseudo-random (H R | R H |
R H | H R | ...). No condition ever runs more than twice in a row. Appending participants to
the study file never changes the orders of those already listed.

``alternating``. Conditions alternate in a fixed cycle (H R H R ...), the starting condition
rotating with the participant's place in the list (the first starts with H, the second with
R, ...); the seed is not used.

Runs are numbered per condition: a participant's H runs are H1..H5 in the order flown.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from groundstation.study.spec import Study


@dataclass(frozen=True)
class Trial:
    slot: int  # 1-based position in the participant's order
    condition: str
    run: int  # 1-based, per condition

    @property
    def name(self) -> str:
        """The trial's folder name: ``03-H-2`` is the third trial, the second H run."""
        return f"{self.slot:02d}-{self.condition}-{self.run}"


def block_orders(study: Study, index: int) -> list[tuple[str, ...]]:
    """The condition order of each block for the participant at ``index`` in the study file."""
    ids = tuple(c.id for c in study.conditions)
    k = len(ids)
    if study.order.rule == "alternating":
        return [ids[index % k :] + ids[: index % k]] * study.runs_per_condition
    perms = list(itertools.permutations(ids))
    group, member = divmod(index, len(perms))
    out = []
    for block in range(study.runs_per_condition):
        rng = np.random.default_rng([study.order.seed, block, group])
        dealt = rng.permutation(len(perms))
        out.append(perms[int(dealt[member])])
    return out


def trial_order(study: Study, participant: str) -> list[Trial]:
    index = next(i for i, p in enumerate(study.participants) if p.id == study.participant(participant).id)
    runs = dict.fromkeys((c.id for c in study.conditions), 0)
    trials: list[Trial] = []
    for block in block_orders(study, index):
        for cid in block:
            runs[cid] += 1
            trials.append(Trial(len(trials) + 1, cid, runs[cid]))
    return trials
