"""Overlapping FN-VAE updates (`AgentConfig.overlap_model_updates`): the update runs on its own
thread or in a worker process, acting reads a copy synced only at fixed points, so runs stay
exactly repeatable, and the process gives the thread's numbers."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch
from run_helpers import debug_config, metrics

from pixel_fans.run.loop import Trainer
from pixel_fans.seeding import seed_everything
from pixel_fans.train import run

SYMBOLIC = "half_cheetah_wind_aep"


def _same_weights(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    return all(torch.equal(x, y) for x, y in zip(a.state_dict().values(),
                                                   b.state_dict().values(), strict=True))


@contextlib.contextmanager
def _overlapping_trainer(tmp_path: Path) -> Iterator[Trainer]:
    """An initialised debug trainer with overlapping updates (the worker process on the CPU),
    one model update started; closed after."""
    config = debug_config(tmp_path, task=SYMBOLIC, pixels=False, overlap_model_updates=True)
    seed_everything(config.run.seed)
    (tmp_path / "run").mkdir()
    trainer = Trainer(config, tmp_path / "run", torch.device("cpu"))
    try:
        trainer.initialise()
        agent = trainer.agent
        assert agent.acting_model is not agent.model and agent.model is not None
        assert _same_weights(agent.acting_model, agent.model)  # synced as initialisation ends
        agent.start_model_update(trainer.replay, np.random.default_rng(0),
                                 config.run.sequence_length, config.run.model_batch, 0)
        yield trainer
    finally:
        trainer.close()


def test_acting_reads_the_model_as_of_the_last_sync(tmp_path: Path) -> None:
    with _overlapping_trainer(tmp_path) as trainer:
        agent = trainer.agent
        losses = agent.finish_model_update()
        assert "loss/total" in losses and agent.finish_model_update() == {}  # collected once
        assert not _same_weights(agent.acting_model, agent.model)  # one update behind
        agent.sync_acting_model()
        assert _same_weights(agent.acting_model, agent.model)


def test_without_overlap_acting_reads_the_model_itself_and_runs_repeat(tmp_path: Path) -> None:
    sequential = {"task": SYMBOLIC, "pixels": False, "run.overlap_model_updates": False}
    run(debug_config(tmp_path, "a", **sequential))
    run(debug_config(tmp_path, "b", **sequential))
    assert metrics(tmp_path / "a") == metrics(tmp_path / "b")
    overlapped = debug_config(tmp_path, "c", task=SYMBOLIC, pixels=False,
                              overlap_model_updates=True)
    run(overlapped)
    assert metrics(tmp_path / "c") != metrics(tmp_path / "a")  # acting one update behind
    seed_everything(0)
    trainer = Trainer(debug_config(tmp_path, "d", **sequential), tmp_path / "d",
                      torch.device("cpu"))
    try:
        assert trainer.agent.acting_model is trainer.agent.model
    finally:
        trainer.close()


def test_the_update_process_gives_the_threads_numbers_and_resumes_exactly(tmp_path: Path) -> None:
    overlapped = {"task": SYMBOLIC, "pixels": False, "run.overlap_model_updates": True,
                  "run.model_lr_decay": 0.9}  # the learning-rate schedule reaches the worker
    run(debug_config(tmp_path, "thread", **overlapped, **{"run.update_process": False}))
    run(debug_config(tmp_path, "process", **overlapped))
    assert metrics(tmp_path / "process") == metrics(tmp_path / "thread")
    run(debug_config(tmp_path, "halves", **overlapped), stop_after=60)
    run(debug_config(tmp_path, "halves", **overlapped, resume=str(tmp_path / "halves")))
    assert metrics(tmp_path / "halves") == metrics(tmp_path / "process")


def test_the_update_process_ends_with_the_run(tmp_path: Path) -> None:
    with _overlapping_trainer(tmp_path) as trainer:
        agent = trainer.agent
        worker = agent._worker
        assert worker is not None and worker._process.is_alive()
        assert "loss/total" in agent.finish_model_update()
    assert not worker._process.is_alive() and agent._worker is None
