"""The FN-VAE updates of policy learning in a worker process (`overlap_model_updates` with
`update_process`, on the CPU).

A thread shares the interpreter's lock with acting and the SAC updates: every small torch op of
the model update waits for the main thread's Python and the other way round. A spawned process
has its own interpreter. The model's tensors live in shared memory (`FNVAE.share_memory`), so the
worker's optimiser steps are the main process's model at once, and syncing the acting copy reads
them after a join, as with a thread. The worker owns the optimiser and draws the model's noise from
its own global torch generator, started from the main process's, which acting never draws from:
the numbers are those of the thread. It ignores SIGINT and SIGTERM (the run stops it) and ends when
its pipe closes.
"""

from __future__ import annotations

import contextlib
import signal
import time
import traceback
from multiprocessing.connection import Connection
from typing import Any

import torch
import torch.multiprocessing  # its pickler sends tensors through shared memory

from pixel_fans.model.training import ModelUpdater


class WorkerFailed(RuntimeError):
    """The worker raised (its traceback is the message) or died."""


def _serve(updater: ModelUpdater, rng_state: torch.Tensor, threads: int,
           connection: Connection) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    torch.set_num_threads(threads)
    torch.set_rng_state(rng_state)
    while True:
        try:
            request, *arguments = connection.recv()
        except EOFError:
            return
        try:
            if request == "update":
                start = time.perf_counter()
                losses = updater.update(*arguments)
                reply: Any = ("ok", losses, updater.skipped_in_row, updater.skipped_total,
                              updater.updates, time.perf_counter() - start)
            elif request == "state":
                state = updater.state_dict()
                del state["model"]  # the main process holds it (shared memory)
                reply = ("ok", state, torch.get_rng_state())
            elif request == "scale_learning_rates":
                updater.scale_learning_rates(*arguments)
                reply = ("ok",)
            else:
                return
        except BaseException:
            reply = ("error", traceback.format_exc())
        connection.send(reply)


class UpdateWorker:
    """One worker process running `updater` (its model's tensors moved to shared memory; the
    optimiser goes over as it is now, its parameters the model's) from the main process's torch
    generator as it is now."""

    def __init__(self, updater: ModelUpdater) -> None:
        updater.model.share_memory()
        # spawned: a fork would copy a process that holds GL contexts and threads
        context = torch.multiprocessing.get_context("spawn")
        self._connection, theirs = context.Pipe()
        self._process = context.Process(
            target=_serve, name="fnvae-update", daemon=True,
            args=(updater, torch.get_rng_state(), torch.get_num_threads(), theirs))
        self._process.start()
        theirs.close()
        self._pending = False
        self._replied = False

    def start(self, batch: Any, carry: Any, burn_in: int) -> None:
        """Send one update; `result` waits for it."""
        assert not self._pending, "one update at a time"
        self._connection.send(("update", batch, carry, burn_in))
        self._pending = True

    @property
    def pending(self) -> bool:
        return self._pending

    def result(self) -> tuple[dict[str, float], int, int, int, float]:
        """The pending update's losses, skipped updates in a row and in all, updates made and
        seconds."""
        self._pending = False
        return self._reply()[1:]

    def state(self) -> tuple[dict[str, Any], torch.Tensor]:
        """The optimiser's state and counters (`ModelUpdater.state_dict` less the model) and the
        worker's torch generator state."""
        assert not self._pending, "join the update first"
        self._connection.send(("state",))
        return self._reply()[1:]

    def scale_learning_rates(self, factor: float) -> None:
        assert not self._pending, "join the update first"
        self._connection.send(("scale_learning_rates", factor))
        self._reply()

    def close(self) -> None:
        """End the worker (idempotent)."""
        if self._process.is_alive():
            with contextlib.suppress(BrokenPipeError, OSError):
                self._connection.send(("stop",))
            self._process.join(timeout=10)
            if self._process.is_alive():
                self._process.kill()
        self._connection.close()

    def _reply(self) -> tuple[Any, ...]:
        try:
            reply = self._connection.recv()
        except (EOFError, OSError) as error:
            self._process.join(timeout=10)
            hint = "" if self._replied else (
                "; a script that calls pixel_fans' run() must call it under "
                "`if __name__ == \"__main__\":` (the worker is spawned, which imports the script "
                "again), or set run.update_process to False")
            raise WorkerFailed(f"the FN-VAE update process ended (exit code "
                               f"{self._process.exitcode}){hint}") from error
        self._replied = True
        if reply[0] == "error":
            raise WorkerFailed(f"the FN-VAE update process raised:\n{reply[1]}")
        return tuple(reply)
