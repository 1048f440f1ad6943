"""A finished (or checkpointed) run rebuilt from its directory, for tools that use its policy.

`load` gives the agent alone, as its newest readable checkpoint left it, with the env spec and
the run's resolved config (RUN_DIR/config.json); `LoadedRun.make_env` builds a fresh env of the
run's task, seeded as training's evaluation env was, its change schedule from episode 0, so a
rollout of one checkpoint repeats exactly. `run.loop.restore_trainer` rebuilds the whole run
(envs and replay too) for tools that read what the run stored.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch

from pixel_fans.agent import Agent
from pixel_fans.envs.spec import EnvSpec
from pixel_fans.run.checkpoint import ForeignCheck, load_latest, run_id_of
from pixel_fans.run.config import TrainConfig, agent_config, config_hash
from pixel_fans.run.setup import make_run_env, resolve_device


class RunDirError(ValueError):
    """The directory holds no run this version can rebuild (the message says why)."""


@dataclass
class LoadedRun:
    """A run's agent, restored, with what a tool needs to act with it."""

    agent: Agent
    spec: EnvSpec
    config: TrainConfig
    checkpoint: Path
    """The checkpoint the agent was restored from."""

    def make_env(self) -> gym.Env:
        """A fresh env of the run's task, seeded as training's evaluation env (the caller
        closes it)."""
        return make_run_env(self.config, "eval")[0]


def foreign_check(run_dir: Path, config: TrainConfig) -> ForeignCheck:
    """Why a checkpoint found in `run_dir` is not the run's of `config`: another run id than
    checkpoints/index.json names, another task or method, or a config that differs beyond what a
    resume may change (`config.NOT_HASHED`). Checkpoints made before identities pass."""
    run_id, own_hash = run_id_of(run_dir), config_hash(config)

    def foreign(state: Mapping[str, Any]) -> str | None:
        stored = state.get("identity")
        if not isinstance(stored, Mapping):
            return None
        expected = {"run_id": run_id, "task": config.env.task, "method": config.method}
        for name, value in expected.items():
            if value is not None and stored.get(name) != value:
                return f"its {name.replace('_', ' ')} is {stored.get(name)!r}, not {value!r}"
        try:
            theirs = config_hash(TrainConfig.from_json(str(state["config"])))
        except (KeyError, TypeError, ValueError):
            return "its config is unreadable"
        return None if theirs == own_hash else "it was trained with another config"

    return foreign


def load_config(run_dir: Path) -> TrainConfig:
    """The run's resolved config; RunDirError when RUN_DIR holds none."""
    path = run_dir / "config.json"
    if not path.is_file():
        raise RunDirError(f"{run_dir} holds no config.json: not a pixel_fans run directory")
    try:
        return TrainConfig.from_json(path.read_text())
    except ValueError as error:
        raise RunDirError(f"{run_dir}: {error}") from error


def load(run_dir: Path | str, device: str = "auto") -> LoadedRun:
    """The agent of `run_dir` from its newest readable checkpoint (see the module docstring).

    Raises RunDirError without config.json or for a checkpoint this version's model cannot
    load; `NoCheckpoint` without checkpoints.
    """
    run_dir = Path(run_dir)
    config = load_config(run_dir)
    state, checkpoint = load_latest(run_dir, foreign_check(run_dir, config))
    set_threads(config)
    env, spec = make_run_env(config, "eval")
    env.close()
    agent = Agent(spec, agent_config(config), resolve_device(device), config.run.seed)
    try:
        agent.load_state_dict(state)
    except (RuntimeError, KeyError) as error:
        raise misfit_error(run_dir, checkpoint, error) from error
    return LoadedRun(agent, spec, config, checkpoint)


DEFAULT_THREADS = torch.get_num_threads()
"""torch's own thread count in this process, read before any run sets one."""


def set_threads(config: TrainConfig) -> None:
    if config.run.threads > 0:
        torch.set_num_threads(config.run.threads)


@contextlib.contextmanager
def threads_for(count: int) -> Iterator[None]:
    """torch runs on `count` CPU threads inside the block (0: `DEFAULT_THREADS`), then on as
    many as before."""
    before = torch.get_num_threads()
    torch.set_num_threads(count or DEFAULT_THREADS)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def misfit_error(run_dir: Path, checkpoint: Path, error: Exception) -> RunDirError:
    """torch's load_state_dict failed on keys or shapes: the checkpoint is another version's."""
    reason = " ".join(str(error).split())[:240] or repr(error)
    return RunDirError(f"{checkpoint} does not fit the model this version builds from "
                       f"{run_dir / 'config.json'} ({reason}); use it with the version that "
                       "trained it")
