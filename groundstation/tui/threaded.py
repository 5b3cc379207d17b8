"""Run a flight session on its own thread and event loop, beside the TUI's.

Textual paints the screen on its event loop; a repaint of a large terminal takes tens of
milliseconds of Python, which would delay a 50 Hz control tick sharing that loop (measured: the
loop woke 37 ms late at p99 with the flight screen at 120x40). So the fleet, the control loop
and the input sources run on a second loop in a thread, and the interpreter is asked to switch
threads every 0.5 ms instead of 5 ms, so a tick that wakes while the screen paints gets the
interpreter within about that. The session's state belongs to its own thread: the TUI runs
the session's coroutines there (:meth:`SessionThread.call`) and its plain methods too
(:meth:`SessionThread.run_sync`, waiting a few milliseconds for the loop to take them), so the
screen never reads a vehicle table or a stats list while the control loop writes it.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import sys
import threading
from collections.abc import Awaitable, Callable, Coroutine
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:
    from groundstation.tui.view import FlightView

T = TypeVar("T")
SWITCH_INTERVAL_S = 0.0005


class SessionThread:
    def __init__(self, name: str = "flight") -> None:
        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._previous_interval = sys.getswitchinterval()

    def _run(self) -> None:
        asyncio.set_event_loop(self.loop)
        self.loop.run_forever()

    def start(self) -> None:
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        self._thread.start()

    async def call(self, coro: Coroutine[Any, Any, T]) -> T:
        """Run ``coro`` on the session's loop; await its result from the caller's loop."""
        return await asyncio.wrap_future(asyncio.run_coroutine_threadsafe(coro, self.loop))

    def run_sync(self, fn: Callable[..., T], *args: Any, timeout_s: float = 2.0) -> T:
        """Call ``fn(*args)`` on the session's loop and wait for its result."""
        if threading.current_thread() is self._thread or not self._thread.is_alive():
            return fn(*args)
        done: concurrent.futures.Future[T] = concurrent.futures.Future()

        def run() -> None:
            try:
                done.set_result(fn(*args))
            except BaseException as e:  # handed to the caller
                done.set_exception(e)

        self.loop.call_soon_threadsafe(run)
        return done.result(timeout=timeout_s)

    def stop(self) -> None:
        if self._thread.is_alive():
            self.loop.call_soon_threadsafe(self.loop.stop)
            self._thread.join(timeout=5.0)
        sys.setswitchinterval(self._previous_interval)


class ThreadedSession:
    """The TUI's view of a session living on a :class:`SessionThread`."""

    def __init__(self, inner: Any, thread: SessionThread,
                 on_stop: Callable[[], Awaitable[None]] | None = None) -> None:  # fmt: skip
        self.inner = inner
        self.thread = thread
        self.on_stop = on_stop
        self._view: FlightView | None = None

    @property
    def source(self) -> str:
        return str(self.inner.source)

    def view(self) -> FlightView:
        try:
            self._view = self.thread.run_sync(self.inner.view)
        except TimeoutError:
            if self._view is None:
                raise
        return self._view  # the flight loop was busy beyond the timeout: the previous view stands

    def toggle_hold(self) -> bool:
        return bool(self.thread.run_sync(self.inner.toggle_hold))

    def switch_source(self, to: str | None = None) -> str:
        return str(self.thread.run_sync(self.inner.switch_source, to))

    def key(self, key: str, now: float) -> bool:
        return bool(self.thread.run_sync(self.inner.key, key, now))

    def alert(self, text: str) -> None:
        self.thread.run_sync(self.inner.alert, text)

    def calibration_source(self) -> Any:
        return self.thread.run_sync(self.inner.calibration_source)

    def use_profile(self, profile: Any) -> bool:
        return bool(self.thread.run_sync(self.inner.use_profile, profile))

    async def takeoff_all(self) -> None:
        await self.thread.call(self.inner.takeoff_all())

    async def land_all(self) -> None:
        await self.thread.call(self.inner.land_all())

    async def rtl_all(self) -> None:
        await self.thread.call(self.inner.rtl_all())

    async def kill_request(self) -> bool:
        return bool(await self.thread.call(self.inner.kill_request()))

    async def start(self) -> None:
        await self.thread.call(self.inner.start())

    async def stop(self) -> None:
        await self.thread.call(self.inner.stop())
        if self.on_stop is not None:
            await self.thread.call(self.on_stop())  # type: ignore[arg-type]
        self.thread.stop()
