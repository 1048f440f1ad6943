"""SIGINT / SIGTERM: before training, a stop at once; during it, a request to stop at the end of
the step in flight; a second one while that request is pending, a stop at once.

Each ends `python -m pixel_fans.train` with one line that says which signal came and when, and
exit status 128 + the signal (130, 143).
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}


class RunInterrupted(Exception):
    """The run stopped on a signal after saving a checkpoint; `exit_code` is 128 + signal."""

    def __init__(self, message: str, exit_code: int) -> None:
        super().__init__(message)
        self.exit_code = exit_code


class StoppedAtOnce(Exception):
    """A signal that could not wait for a checkpoint: during set-up (`stop_at_once`) or a second
    one while the first one's was pending (`stop_on_signals`)."""

    def __init__(self, sig: signal.Signals, pending: bool) -> None:
        what = ("a second time: stopped at once, without a new checkpoint (the last one "
                "written is kept)") if pending else (
            "during set-up, before training started: nothing to resume; run the same command "
            "again")
        super().__init__(f"{sig.name} {what}")
        self.exit_code = EXIT_CODES[sig]


_SET_UP_SIGNALS: list[signal.Signals] = []
"""The signals `stop_at_once` received. Library code can swallow the exception a handler raises
(numpy's lazy attribute import turns it into an AttributeError and carries on, with
`numpy.matrix` then missing), so training does not start after one (`stop_on_signals`)."""


@contextmanager
def stop_at_once() -> Iterator[None]:
    """Within the block, SIGINT / SIGTERM raise `StoppedAtOnce` (restored after): so that a
    signal during set-up ends the command with its message, not a traceback or silence, even
    where the exception was swallowed (see `_SET_UP_SIGNALS`)."""
    def handler(signum: int, frame: FrameType | None) -> None:
        _SET_UP_SIGNALS.append(signal.Signals(signum))
        raise StoppedAtOnce(signal.Signals(signum), pending=False)

    _SET_UP_SIGNALS.clear()
    previous = {sig: signal.signal(sig, handler) for sig in EXIT_CODES}
    try:
        yield
    except Exception as error:
        if _SET_UP_SIGNALS and not isinstance(error, StoppedAtOnce):
            raise StoppedAtOnce(_SET_UP_SIGNALS[0], pending=False) from error
        raise
    finally:
        _SET_UP_SIGNALS.clear()
        for sig, old in previous.items():
            signal.signal(sig, old)


class StopRequest:
    """Set by the signal handlers; the training loop checks it after each env step."""

    def __init__(self) -> None:
        self.signal: signal.Signals | None = None

    def __bool__(self) -> bool:
        return self.signal is not None


@contextmanager
def stop_on_signals() -> Iterator[StopRequest]:
    """Within the block, SIGINT / SIGTERM set the request instead of raising (restored after).

    A second signal raises `StoppedAtOnce`, for a user who does not want to wait for the
    checkpoint.
    """
    if _SET_UP_SIGNALS:  # its StoppedAtOnce was swallowed on the way
        raise StoppedAtOnce(_SET_UP_SIGNALS[0], pending=False)
    request = StopRequest()
    previous = {sig: signal.getsignal(sig) for sig in EXIT_CODES}

    def handler(signum: int, frame: FrameType | None) -> None:
        if request.signal is not None:
            raise StoppedAtOnce(signal.Signals(signum), pending=True)
        request.signal = signal.Signals(signum)

    for sig in EXIT_CODES:
        signal.signal(sig, handler)
    try:
        yield request
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
