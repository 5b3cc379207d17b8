"""COMMAND_LONG / COMMAND_INT as awaitable requests with typed errors.

A request waits for the COMMAND_ACK of the same command from the target (compid 1) addressed
to this station, times out, retries a bounded number of times with an increasing
confirmation (more times on a link that measurably loses packets), keeps waiting while the
vehicle reports IN_PROGRESS, and raises a typed error for anything but ACCEPTED. Requests for
the same command to the same vehicle are serialised.
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass

from groundstation.link.ids import label

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_IN_PROGRESS = 5
RESULT_NAMES = {
    0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED",
    5: "IN_PROGRESS", 6: "CANCELLED", 7: "COMMAND_LONG_ONLY", 8: "COMMAND_INT_ONLY",
    9: "COMMAND_UNSUPPORTED_MAV_FRAME", 10: "NOT_IN_CONTROL",
}  # fmt: skip


class LinkCommandError(Exception):
    """A request to a vehicle did not succeed."""

    def __init__(self, sysid: int, what: str, detail: str) -> None:
        super().__init__(f"vehicle {label(sysid)}: {what}: {detail}")
        self.sysid = sysid
        self.what = what


class CommandRejected(LinkCommandError):
    def __init__(self, sysid: int, what: str, result: int) -> None:
        super().__init__(sysid, what, RESULT_NAMES.get(result, f"result {result}"))
        self.result = result


class CommandTimeout(LinkCommandError):
    pass


class ModeNotConfirmed(LinkCommandError):
    pass


class UnknownVehicle(LinkCommandError):
    pass


class Superseded(LinkCommandError):
    """An operation begun before the operator's later stop (kill, land, RTL, hold) of the same
    vehicle: it is dropped at its next step, so that it cannot undo the stop."""


@dataclass(frozen=True)
class RetryPolicy:
    timeout_s: float = 0.5
    retries: int = 3
    in_progress_timeout_s: float = 3.0
    max_retries: int = 12
    give_up_chance: float = 1e-4

    def tries(self, loss: float) -> int:
        """How often to send a request on a link that loses ``loss`` of its packets.

        A try succeeds when the request and its answer both arrive; with the loss measured on
        the downlink taken for both directions, a try fails with q = 1 - (1 - loss)^2. Enough
        tries are made that all of them fail with a chance below ``give_up_chance`` (at 30 % loss
        q = 0.51, so 4 tries fail 7 % of the time and 13 tries 0.02 %), never fewer than
        ``retries + 1`` and never more than ``max_retries + 1``.
        """
        least, most = self.retries + 1, max(self.retries, self.max_retries) + 1
        q = 1.0 - (1.0 - min(max(loss, 0.0), 1.0)) ** 2
        if q <= 0.0:
            return least
        if q >= 1.0:
            return most
        return min(max(least, math.ceil(math.log(self.give_up_chance) / math.log(q))), most)


class PendingAck:
    """The future of one outstanding command, fed by the fleet's COMMAND_ACK handler."""

    def __init__(self) -> None:
        self.future: asyncio.Future[int] = asyncio.get_running_loop().create_future()
        self.in_progress = asyncio.Event()

    def ack(self, result: int) -> None:
        if result == MAV_RESULT_IN_PROGRESS:
            self.in_progress.set()
        elif not self.future.done():
            self.future.set_result(result)
