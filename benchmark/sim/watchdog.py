"""Guards for policies that run in this process: a per-decision time limit, and telling a
user's Ctrl-C from a ``KeyboardInterrupt`` a policy raised.

:class:`DecisionTimer`: a daemon thread watches a deadline that the episode loop sets before each
``act()`` call; when a call runs past it, the thread signals the main thread, whose handler raises
:class:`DecisionTimeout` inside the policy. Arming costs one clock read per decision, so the fast
path stays fast. Python code is interrupted between bytecodes; a policy stuck inside one long C
call is not, which is why untrusted code runs under :mod:`benchmark.harness.isolation` instead.

:class:`InterruptWatch`: while entered, the SIGINT handler notes a real interrupt before raising
``KeyboardInterrupt`` as before, so a ``KeyboardInterrupt`` without that note came from code (a
policy's ``raise``), which fails its episode only, while a Ctrl-C still stops the run.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable
from types import FrameType

_SIGNAL = signal.SIGUSR1


class DecisionTimeout(Exception):
    """A policy's decision ran past its time limit."""


class DecisionTimer:
    """Use as a context manager around an episode; :meth:`arm` before, :meth:`disarm` after."""

    def __init__(self, limit: float) -> None:
        self.limit = limit
        self.deadline = 0.0
        self._stop = threading.Event()
        self._main = threading.main_thread().ident
        self._thread: threading.Thread | None = None
        self._previous: object = None
        self.active = threading.current_thread() is threading.main_thread()

    def __enter__(self) -> DecisionTimer:
        if self.active:  # signals reach only the main thread; elsewhere there is no limit
            self._previous = signal.signal(_SIGNAL, self._expire)
            self._thread = threading.Thread(target=self._watch, daemon=True, name="decision-timer")
            self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.deadline = 0.0
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            signal.signal(_SIGNAL, self._previous)  # type: ignore[arg-type]

    def refuse_late(self, deadline: float) -> None:
        """An answer given after ``deadline`` counts as none: a policy that caught the timeout
        and answered anyway is stopped all the same."""
        if self.active and time.monotonic() > deadline:
            raise DecisionTimeout(f"no answer within {self.limit:g} s (it came late: stopped)")

    def arm(self) -> None:
        self.deadline = time.monotonic() + self.limit

    def disarm(self) -> None:
        self.deadline = 0.0

    def _watch(self) -> None:
        tick = min(0.05, self.limit / 4)
        fired = 0.0
        while not self._stop.wait(tick):
            deadline = self.deadline
            if deadline and deadline != fired and time.monotonic() > deadline:
                fired = deadline
                signal.pthread_kill(self._main, _SIGNAL)  # type: ignore[arg-type]

    def _expire(self, signum: int, frame: FrameType | None) -> None:
        # The decision may have ended between the check and the signal: then there is nothing
        # to stop, and raising would hit the simulator instead of the policy.
        if self.deadline and time.monotonic() > self.deadline:
            self.deadline = 0.0
            raise DecisionTimeout(f"no answer within {self.limit:g} s (stopped)")


class InterruptWatch:
    """Use as a context manager around an episode: :attr:`real` tells a user's Ctrl-C from a
    ``KeyboardInterrupt`` that a policy raised itself.

    In the main thread, SIGINT's handler is wrapped: a real SIGINT sets :attr:`real` as the
    handler it wraps raises (Python's default raises ``KeyboardInterrupt``), so the note is there
    before the exception reaches anyone. Where SIGINT is ignored (forked workers: their parent
    decides how a Ctrl-C ends) or kills the process, and in any other thread, no signal raises
    ``KeyboardInterrupt``, so every one seen there is code's. Entering and leaving costs two
    ``signal.signal`` calls, once per episode.
    """

    def __init__(self) -> None:
        self.real = False
        """A user's interrupt (SIGINT) arrived, and raised, while the watch was entered."""
        self._previous: Callable[[int, FrameType | None], object] | None = None

    def __enter__(self) -> InterruptWatch:
        self.real = False
        if threading.current_thread() is threading.main_thread():
            previous = signal.getsignal(signal.SIGINT)
            if callable(previous):
                self._previous = previous
                signal.signal(signal.SIGINT, self._note)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None

    def _note(self, signum: int, frame: FrameType | None) -> None:
        try:
            (self._previous or signal.default_int_handler)(signum, frame)
        except BaseException:
            self.real = True
            raise
