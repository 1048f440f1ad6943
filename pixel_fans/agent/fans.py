"""The agent: FANS-RL, with SAC and the Oracle as configurations of it (`AgentConfig.method`).

It owns every learned part of a run and nothing of the env or the loop: the FN-VAE (FANS-RL, and
every method on pixels, where the baselines read the same latent state), its optimiser, the
perception that filters the env's observations through it, the policy inputs and SAC. The run
layer drives it (`run/loop.py`): `observe` each new observation, `act` on what it returned,
`update_model` and `update_policy` from a replay, and `state_dict` / `load_state_dict` for
checkpoints. Tools that only act load it with `pixel_fans.run.restore.load`.

The policy exists once `start_policy` has fitted the input standardisation on the model
initialisation's episodes (`agent/inputs.py`); before that `act` refuses.

With `overlap_model_updates` an FN-VAE update of policy learning runs on its own thread
(`start_model_update` … `finish_model_update`) beside the acting and SAC updates of the steps
after it: torch releases the GIL in its kernels, so a second core does the model's work. With
`update_process` (on the CPU) it runs in a worker process instead (`agent/update_worker.py`),
whose Python does not wait for the main thread's; `close` ends it. Acting
then reads a copy of the model (`acting_model`), brought up to date only at `sync_acting_model`,
which the loop calls at fixed steps: what the agent does never depends on thread timing, and a
resumed run repeats an uninterrupted one exactly.
"""

from __future__ import annotations

import copy
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import torch

from pixel_fans.agent.inputs import PolicyInputs, Standardizer
from pixel_fans.agent.perception import Percept, Perception
from pixel_fans.agent.relabel import relabel_replay
from pixel_fans.agent.replay import ReplayBuffer
from pixel_fans.agent.sac import SAC, SACBatch, SACConfig
from pixel_fans.agent.update_worker import UpdateWorker
from pixel_fans.envs.spec import EnvSpec
from pixel_fans.model import FNVAE, FNVAEConfig
from pixel_fans.model.training import ModelUpdater, chain_carry, to_model_batch
from pixel_fans.seeding import derive_seed

AGENT_PARTS = ("model", "sac", "inputs", "perception", "acting_model", "model_losses")
"""The keys of `Agent.state_dict()` (top-level keys of a checkpoint; format 2 had the first
four)."""

Method = Literal["fans", "sac", "oracle"]


@dataclass(frozen=True)
class PolicyConfig:
    """What the policy sees (FANS-RL's choices beside SAC's)."""

    compact: bool = True
    """FANS-RL's policy sees s^min and θ^min (False: all of s and θ, the no-compact ablation)."""
    input_clip: float = 10.0
    """Clip the policy's standardised states (and the Oracle's true θ) to ±this many standard
    deviations of the initialisation data (0: off). Random episodes span a narrow range that
    learned gaits leave by up to 40 (a tipped-over cheetah), where critics diverged unclipped
    (docs/paper_map.md, departure 16)."""


@dataclass(frozen=True)
class AgentConfig:
    """What the agent is: its method and the settings of its parts."""

    method: Method
    """fans (FANS-RL), sac (no θ, the same observation) or oracle (SAC given the true θ)."""
    model: FNVAEConfig
    """The FN-VAE's sizes, loss weights and mask settings (used where the agent has a model)."""
    sac: SACConfig
    """SAC's hyper-parameters."""
    policy: PolicyConfig
    """The policy's inputs."""
    overlap_model_updates: bool = False
    """Run policy learning's FN-VAE updates on their own thread, acting on a copy of the model
    synced at `sync_acting_model` (see the module docstring)."""
    update_process: bool = False
    """With `overlap_model_updates` on the CPU: in a worker process, not a thread
    (`agent/update_worker.py`)."""
    model_bf16: bool = False
    """FN-VAE losses under bf16 autocast (`ModelUpdater.bf16`)."""

    def uses_model(self, spec: EnvSpec) -> bool:
        """FANS-RL always has an FN-VAE; the baselines only on pixels, for the latent state."""
        return self.method == "fans" or spec.pixels


class PolicyNotStarted(RuntimeError):
    """`act` or `update_policy` before `start_policy` (or `load_state_dict`)."""


class Agent:
    """One method's learned parts for one env spec (see the module docstring)."""

    def __init__(self, spec: EnvSpec, config: AgentConfig, device: torch.device,
                 seed: int) -> None:
        self.spec, self.config, self.device, self.seed = spec, config, device, seed
        self.model = (FNVAE(spec, config.model).to(device) if config.uses_model(spec)
                      else None)
        self.updater = (ModelUpdater(self.model, config.model_bf16) if self.model is not None
                        else None)
        self.acting_model = (copy.deepcopy(self.model)
                             if self.model is not None and config.overlap_model_updates
                             else self.model)
        """The model acting reads: `model` itself, or with overlapping updates its copy."""
        self._update_thread: threading.Thread | None = None
        self._worker: UpdateWorker | None = None  # started at the first update it runs
        self._update_error: BaseException | None = None
        self._model_losses: dict[str, float] | None = None  # of the last update, uncollected
        self._update_seconds = 0.0  # in joined model updates since `take_update_seconds`
        self._joined_seconds = 0.0  # of the update last run, until it is joined
        self.perception = self.new_perception()
        self.inputs: PolicyInputs | None = None
        self.sac: SAC | None = None

    # --- perception and acting -------------------------------------------------------------

    def new_perception(self) -> Perception:
        """A fresh filter over one env's observations (evaluation envs get their own)."""
        return Perception(self.acting_model, self.spec, self.device)

    def observe(self, obs: np.ndarray, prev_action: np.ndarray, prev_reward: float,
                is_first: bool, change: bool) -> Percept:
        """The training env's newest observation through the agent's own perception."""
        return self.perception.observe(obs, prev_action, prev_reward, is_first, change)

    def act(self, percept: Percept, theta_true: np.ndarray, deterministic: bool) -> np.ndarray:
        """An action in [-1, 1]^m for one percept (`theta_true` reaches only the Oracle)."""
        inputs, sac = self._policy()
        row = inputs(percept.state[None], _row(percept.theta_s), _row(percept.theta_r),
                     theta_true[None])
        return sac.act(row, deterministic=deterministic)[0].cpu().numpy()

    def replay_buffer(self, capacity: int) -> ReplayBuffer:
        """A replay for this agent: with a model it also stores the θ (and pixel latent
        states) acted on."""
        dims = self.model.dims if self.model is not None else None
        return ReplayBuffer.for_spec(
            self.spec, capacity=capacity,
            theta_s_dim=dims.theta_s_dim if dims else None,
            theta_r_dim=dims.theta_r_dim if dims else None,
            latent_dim=dims.state_dim if dims and self.spec.pixels else None)

    # --- learning ------------------------------------------------------------------------

    def start_policy(self, states: np.ndarray, truths: np.ndarray) -> None:
        """Fit the policy inputs on the initialisation episodes' states `(N, ·)` and true θ
        `(N, ·)` and build SAC."""
        config, policy, d = self.config, self.config.policy, states.shape[1]
        state_index: tuple[int, ...] = tuple(range(d))
        theta_s_index: tuple[int, ...] = ()
        theta_r_index: tuple[int, ...] = ()
        if config.method == "fans":
            assert self.model is not None
            graph = self.model.graph()
            theta_s_index = tuple(range(self.model.dims.theta_s_dim))
            theta_r_index = tuple(range(self.model.dims.theta_r_dim))
            if policy.compact:
                state_index = tuple(graph.s_min_indices) or state_index
                theta_s_index = tuple(graph.theta_s_min_indices)
                theta_r_index = tuple(graph.theta_r_min_indices)
        self.inputs = PolicyInputs(config.method, state_index, theta_s_index, theta_r_index,
                                   Standardizer.fit(states), Standardizer.fit(truths),
                                   policy.input_clip)
        self.sac = SAC(self.inputs.input_dim, self.spec.action_dim, config.sac, self.device,
                       seed=derive_seed(self.seed, "sac"))

    def update_model(self, replay: ReplayBuffer, rng: np.random.Generator,
                     sequence_length: int, batch_size: int, burn_in: int) -> dict[str, float]:
        """One FN-VAE update on `batch_size` windows of `replay`, each from the θ chain acting
        carried into it and after `burn_in` slots of burn-in (fewer where the replay is
        short)."""
        assert self.updater is not None, "this agent has no model"
        assert self._worker is None, "the update worker owns the optimiser"
        return self.updater.update(*self._model_batch(replay, rng, sequence_length, batch_size,
                                                      burn_in))

    def start_model_update(self, replay: ReplayBuffer, rng: np.random.Generator,
                           sequence_length: int, batch_size: int, burn_in: int) -> None:
        """`update_model` on a batch sampled now, run on its own thread (or in the worker
        process) with `overlap_model_updates`, else at once; `finish_model_update` collects its
        losses."""
        assert self.updater is not None and self.model is not None, "this agent has no model"
        self.join_model_update()
        batch = self._model_batch(replay, rng, sequence_length, batch_size, burn_in)
        if self._in_process:
            if self._worker is None:
                self._worker = UpdateWorker(self.updater)
            self._worker.start(*batch)
            return

        def work() -> None:
            start = time.perf_counter()
            try:
                self._model_losses = self.updater.update(*batch)  # type: ignore[union-attr]
            except BaseException as error:  # re-raised in the caller's thread at the join
                self._update_error = error
            self._joined_seconds = time.perf_counter() - start  # counted at the join

        if not self.config.overlap_model_updates:
            work()
            self.join_model_update()
            return

        self._update_thread = threading.Thread(target=work, name="fnvae-update", daemon=True)
        self._update_thread.start()

    def join_model_update(self) -> None:
        """Wait for the update in flight (re-raising what it raised); its losses stay for
        `finish_model_update`."""
        if self._update_thread is not None:
            self._update_thread.join()
            self._update_thread = None
        if self._worker is not None and self._worker.pending:
            assert self.updater is not None
            updater = self.updater
            (self._model_losses, updater.skipped_in_row, updater.skipped_total, updater.updates,
             self._joined_seconds) = self._worker.result()
        self._update_seconds += self._joined_seconds
        self._joined_seconds = 0.0
        if self._update_error is not None:
            error, self._update_error = self._update_error, None
            raise error

    def finish_model_update(self) -> dict[str, float]:
        """The losses of the last started update once it is done (empty if none is left)."""
        self.join_model_update()
        losses, self._model_losses = self._model_losses or {}, None
        return losses

    def take_update_seconds(self) -> float:
        """Seconds spent in the updates of `start_model_update` joined since the last call (on
        their thread or not)."""
        seconds, self._update_seconds = self._update_seconds, 0.0
        return seconds

    def sync_acting_model(self) -> None:
        """Acting reads the model as trained so far (a no-op without overlapping updates;
        waits for the update in flight)."""
        if self.acting_model is not self.model and self.model is not None:
            assert self.acting_model is not None
            self.join_model_update()
            self.acting_model.load_state_dict(self.model.state_dict())
            if bool(self.model.masks.frozen):
                self.acting_model.freeze_graph()

    def _model_batch(self, replay: ReplayBuffer, rng: np.random.Generator, sequence_length: int,
                     batch_size: int, burn_in: int) -> tuple[Any, Any, int]:
        assert self.model is not None
        length = min(sequence_length, len(replay))
        burn_in = min(burn_in, len(replay) - length)
        config = self.model.config
        mates = 0 if self.spec.pixels else config.segment_mates
        sample = replay.sample_sequences(batch_size, length, rng, burn_in, mates,
                                         config.mate_radius)
        return (to_model_batch(sample, self.device), chain_carry(self.model, sample, self.device),
                burn_in)

    def update_policy(self, replay: ReplayBuffer, rng: np.random.Generator) -> dict[str, float]:
        """One SAC update on a batch of `replay`'s transitions."""
        inputs, sac = self._policy()
        batch = replay.sample_transitions(self.config.sac.batch_size, rng)
        key = "latent_state" if self.spec.pixels else "obs"

        def built(prefix: str) -> np.ndarray:
            return inputs(batch[f"{prefix}{key}"], batch.get(f"{prefix}theta_s"),
                          batch.get(f"{prefix}theta_r"), batch[f"{prefix}theta_true"])

        return sac.update(SACBatch(built(""), batch["action"], batch["reward"], built("next_"),
                                   batch["terminated"]))

    def relabel(self, replay: ReplayBuffer) -> None:
        """Re-infer the θ (and pixel latent states) of every kept slot of `replay` with the
        model acting reads (`agent/relabel.py`)."""
        assert self.acting_model is not None, "this agent has no model"
        relabel_replay(self.acting_model, replay, self.device)

    def skipped_in_row(self) -> dict[str, tuple[int, int]]:
        """`{part: (non-finite updates skipped in a row, in all)}` for the model and SAC."""
        parts: dict[str, ModelUpdater | SAC | None] = {"model": self.updater, "SAC": self.sac}
        return {name: (part.skipped_in_row, part.skipped_total)
                for name, part in parts.items() if part is not None}

    # --- checkpoints -----------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Every learned part (`AGENT_PARTS`), the perception's carry, the acting copy and the
        losses of an update not yet collected included (the update in flight is waited for)."""
        inputs, sac = self._policy()
        self.join_model_update()
        acting = (self.acting_model.state_dict()
                  if self.acting_model is not None and self.acting_model is not self.model
                  else None)
        model = self.updater.state_dict() if self.updater is not None else None
        if self._worker is not None and model is not None:  # the optimiser lives there
            model.update(self._worker.state()[0])
        return {"model": model,
                "sac": sac.state_dict(), "inputs": inputs.state_dict(),
                "perception": self.perception.state_dict(), "acting_model": acting,
                "model_losses": self._model_losses}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore `state_dict()`'s parts; the graph is fixed, as after initialisation."""
        self.close()  # a worker restarts from the restored state at its next update
        if self.updater is not None and self.model is not None:
            self.updater.load_state_dict(state["model"])
            self.model.freeze_graph()
            if self.acting_model is not self.model and self.acting_model is not None:
                acting = state.get("acting_model")  # absent: saved without overlapping updates
                self.acting_model.load_state_dict(acting if acting is not None
                                                  else self.model.state_dict())
                self.acting_model.freeze_graph()
        losses = state.get("model_losses")
        self._model_losses = dict(losses) if losses is not None else None
        self.inputs = PolicyInputs.from_state(state["inputs"],
                                               self.config.policy.input_clip)
        self.sac = SAC(self.inputs.input_dim, self.spec.action_dim, self.config.sac, self.device)
        self.sac.load_state_dict(state["sac"])
        self.perception.load_state_dict(state["perception"])

    def scale_model_learning_rates(self, factor: float) -> None:
        """Every FN-VAE learning rate ← its initial one × `factor`, between updates."""
        assert self.updater is not None, "this agent has no model"
        self.join_model_update()
        self.updater.scale_learning_rates(factor)
        if self._worker is not None:
            self._worker.scale_learning_rates(factor)

    def torch_rng_state(self) -> torch.Tensor:
        """The global torch generator the model's updates draw from (the worker's, once it
        runs them), for checkpoints."""
        self.join_model_update()
        return self._worker.state()[1] if self._worker is not None else torch.get_rng_state()

    def close(self) -> None:
        """Wait for the update in flight and end the update worker, if any (idempotent)."""
        self.join_model_update()
        if self._worker is not None:
            self._worker.close()
            self._worker = None

    @property
    def _in_process(self) -> bool:
        return (self.config.overlap_model_updates and self.config.update_process
                and self.device.type == "cpu")

    def _policy(self) -> tuple[PolicyInputs, SAC]:
        if self.inputs is None or self.sac is None:
            raise PolicyNotStarted("the policy does not exist before start_policy() or "
                                   "load_state_dict()")
        return self.inputs, self.sac


def _row(values: np.ndarray | None) -> np.ndarray | None:
    return None if values is None else values[None]
