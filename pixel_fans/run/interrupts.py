"""SIGINT / SIGTERM: before training, an exit at once; during it, a request to stop at the end of
the step in flight; a second one while that request is pending, a stop at once.

Each ends `python -m pixel_fans.train` with one line that says which signal came and when, and
exit status 128 + the signal (130, 143).
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from types import FrameType

EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}


class RunInterrupted(Exception):
    """The run stopped on a signal after saving a checkpoint; `exit_code` is 128 + signal."""

    def __init__(self, message: str, exit_code: int) -> None:
        super().__init__(message)
        self.exit_code = exit_code


class StoppedAtOnce(Exception):
    """A second signal while the first one's stop was pending (`stop_on_signals`): no new
    checkpoint."""

    def __init__(self, sig: signal.Signals) -> None:
        super().__init__(f"{sig.name} a second time: stopped at once, without a new checkpoint "
                         "(the last one written is kept)")
        self.exit_code = EXIT_CODES[sig]


_SET_UP_STOP = ("during set-up, before training started: nothing to resume; run the same "
                "command again")


@contextmanager
def stop_at_once(program: str) -> Iterator[None]:
    """Within the block, SIGINT / SIGTERM end the process (handlers restored after): one line
    `<program>: SIGTERM during set-up, ...` on stderr and exit status 128 + the signal.

    The handler raises nothing. Set-up imports torch and the simulators and builds their objects:
    an exception raised into Python that C++ called (pybind11) aborts the process with a C++
    trace (torch's import did so), and library code swallows others (numpy's lazy attribute
    import turned one into an AttributeError and the run went on). Set-up holds nothing to save:
    the run folder has no checkpoint yet, its lock is a `flock` the process's end frees, and the
    update worker ends when its pipe closes.
    """
    def handler(signum: int, frame: FrameType | None) -> None:
        sig = signal.Signals(signum)
        with suppress(Exception):  # a write the signal interrupted cannot be flushed
            sys.stdout.flush()
            sys.stderr.flush()
        os.write(2, f"{program}: {sig.name} {_SET_UP_STOP}\n".encode())
        os._exit(EXIT_CODES[sig])

    previous = {sig: signal.signal(sig, handler) for sig in EXIT_CODES}
    try:
        yield
    finally:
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
    request = StopRequest()
    previous = {sig: signal.getsignal(sig) for sig in EXIT_CODES}

    def handler(signum: int, frame: FrameType | None) -> None:
        if request.signal is not None:
            raise StoppedAtOnce(signal.Signals(signum))
        request.signal = signal.Signals(signum)

    for sig in EXIT_CODES:
        signal.signal(sig, handler)
    try:
        yield request
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
