"""SIGINT / SIGTERM become a request to stop at the end of the step in flight."""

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


class StopRequest:
    """Set by the signal handlers; the training loop checks it after each env step."""

    def __init__(self) -> None:
        self.signal: signal.Signals | None = None

    def __bool__(self) -> bool:
        return self.signal is not None


@contextmanager
def stop_on_signals() -> Iterator[StopRequest]:
    """Within the block, SIGINT / SIGTERM set the request instead of raising (restored after).

    A second signal of the same kind raises KeyboardInterrupt / SystemExit at once, for a user who
    does not want to wait for the checkpoint.
    """
    request = StopRequest()
    previous = {sig: signal.getsignal(sig) for sig in EXIT_CODES}

    def handler(signum: int, frame: FrameType | None) -> None:
        if request.signal is not None:
            raise KeyboardInterrupt if signum == signal.SIGINT else SystemExit(EXIT_CODES[
                signal.Signals(signum)])
        request.signal = signal.Signals(signum)

    for sig in EXIT_CODES:
        signal.signal(sig, handler)
    try:
        yield request
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
