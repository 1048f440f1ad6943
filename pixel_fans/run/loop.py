"""The FANS-RL training loop (Alg. A2) and its baselines, resumable from checkpoints.

1. Model initialisation: `init_episodes` random episodes; the FN-VAE learns on them for
   `init_updates` updates with the masks free (updateG on), then the masks are fixed and s^min,
   θ^min read from the learned graph (written as graph.json).
2. Policy learning, `total_steps` env steps: each step the agent (`agent/fans.py`) acts on its
   policy inputs (`agent/inputs.py`), the step goes into replay with the θ the agent used, the
   FN-VAE takes an update with the masks fixed every `model_every` steps, and SAC takes one.

The loop owns the envs, the replay, the clocks (checkpoints, evaluations, logging) and the
logger; the agent owns every learned part. A signal is honoured within a step or a model update
in every phase (`initialise`, `learn`, evaluation).

Checkpoints are written at the first episode end after every `checkpoint_every` policy steps (so a
resumed run continues exactly where an uninterrupted one would be) and at exit, also on SIGINT /
SIGTERM (then mid-episode: the resumed run starts a fresh episode). The one written after the
final evaluation is marked finished: resuming it needs a larger `total_steps`, and the run then
trains on from where it stopped (its metrics.jsonl keeps the earlier `final/` row; the last one
is the run's).
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import warnings
from collections.abc import Collection, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pixel_fans.agent import Agent, Percept, ReplayBuffer, change_point
from pixel_fans.envs.process import load_process_state, process_state
from pixel_fans.envs.schedules import restore_rng, rng_state
from pixel_fans.model.training import to_model_batch
from pixel_fans.run.checkpoint import (
    RunIdentity,
    checkpoint_paths,
    load_latest,
    new_run_id,
    run_id_of,
    save_checkpoint,
)
from pixel_fans.run.config import TrainConfig, agent_config, config_hash, save_config
from pixel_fans.run.evaluation import (
    THETA_TRACE,
    EvaluationStopped,
    evaluate,
    theta_vector,
    to_env_action,
    write_theta_trace,
)
from pixel_fans.run.interrupts import EXIT_CODES, RunInterrupted, StopRequest, stop_on_signals
from pixel_fans.run.lock import RunFolderBusy, RunFolderLock
from pixel_fans.run.logger import RunLogger, SinkFactory, combined
from pixel_fans.run.progress import GoalDistances, PhaseProgress
from pixel_fans.run.provenance import record_provenance
from pixel_fans.run.restore import (
    foreign_check,
    load_config,
    misfit_error,
    set_threads,
    threads_for,
)
from pixel_fans.run.setup import (
    UsageError,
    check_fits,
    check_folder,
    check_rendering,
    check_resume_budget,
    check_values,
    make_run_env,
    prepare_run,
    resolve_device,
    resolve_pixels,
)
from pixel_fans.run.tensorboard import TensorBoardSink
from pixel_fans.run.timing import PartTimes
from pixel_fans.seeding import derive_seed, seed_everything

RELABELS = 10
"""Times the model initialisation relabels its random episodes with the θ it infers."""
MAX_SKIPPED_UPDATES = 20
"""Non-finite model (or SAC) updates in a row after which the run stops (the last checkpoint is
kept)."""


def _stop_initialisation(stop: StopRequest | None, doing: str) -> None:
    """Raise `RunInterrupted` where a signal came during the initialisation."""
    if stop:
        assert stop.signal is not None
        raise RunInterrupted(
            f"{stop.signal.name} while {doing}: stopped before the first checkpoint (it is "
            "written when the model initialisation ends), so there is nothing to resume; run "
            "the same command again to start over", EXIT_CODES[stop.signal])


class TrainingDiverged(RuntimeError):
    """`MAX_SKIPPED_UPDATES` non-finite updates in a row: the run stopped (one line, exit 3)."""


class Trainer:
    """One training run (see the module docstring); `run()` drives it."""

    def __init__(self, config: TrainConfig, run_dir: Path, device: torch.device) -> None:
        self.config, self.run_dir, self.device = config, run_dir, device
        self.env, self.spec = make_run_env(config, "env")
        self.eval_env, _ = make_run_env(config, "eval")
        self.agent = Agent(self.spec, agent_config(config), device, config.run.seed)
        self.model = self.agent.model  # the agent's FN-VAE (None without one), read throughout
        self.replay = self.agent.replay_buffer(config.run.replay_size)
        self.eval_perception = self.agent.new_perception()
        self.rng = np.random.default_rng(derive_seed(config.run.seed, "trainer"))
        self.identity = RunIdentity(run_id_of(run_dir) or new_run_id(), config.env.task,
                                    config.method, config_hash(config))
        """What this run's checkpoints carry (a new run id unless the folder names one)."""
        self.step = 0
        self.policy_steps = 0
        self.episodes = 0
        self.next_checkpoint = config.run.checkpoint_every
        self.next_eval = config.run.eval_every or config.run.total_steps
        self.latest: dict[str, float] = {}
        self.last_eval: dict[str, float] = {}
        self.last_eval_step = -1
        self.logger: RunLogger | None = None
        self.distances = GoalDistances()
        self.times = PartTimes()

    # --- the two phases --------------------------------------------------------------------

    def _reset_env(self) -> tuple[np.ndarray, dict[str, Any]]:
        """The next episode; the env seeded itself at its first reset (`make_env`'s seed), so
        its process runs on across episodes, as gymnasium recommends."""
        return self.env.reset()

    def initialise(self, stop: StopRequest | None = None) -> None:
        """Alg. A2 lines 3-6: random episodes, the model learned on them, the graph fixed.

        A signal (`stop`) ends it within a step or a model update: `RunInterrupted`, with no
        checkpoint (none exists before initialisation ends)."""
        config, spec = self.config, self.spec
        episodes: list[list[tuple[np.ndarray, np.ndarray, float, bool, bool, dict]]] = []
        scratch = self.agent.replay_buffer(
            max(config.run.init_episodes * (spec.episode_length + 1), 2))
        # placeholders for the θ (and pixel states) the fitted model labels them with
        blank: dict[str, np.ndarray | None] = dict(theta_s=None, theta_r=None, latent_state=None)
        if self.model is not None:
            dims = self.model.dims
            blank.update(theta_s=np.zeros(dims.theta_s_dim, np.float32),
                         theta_r=np.zeros(dims.theta_r_dim, np.float32))
            if spec.pixels:
                blank["latent_state"] = np.zeros(dims.state_dim, np.float32)
        progress = self._phase("random episodes", config.run.init_episodes, "episodes")
        for _ in range(config.run.init_episodes):
            obs, info = self._reset_env()
            rows: list[tuple[np.ndarray, np.ndarray, float, bool, bool, dict]] = []
            done, first = False, True
            while not done:
                action = self.rng.uniform(-1.0, 1.0, spec.action_dim).astype(np.float32)
                next_obs, reward, terminated, truncated, next_info = self.env.step(
                    to_env_action(action, self.env.action_space))
                rows.append((obs, action, float(reward), terminated, truncated, info))
                scratch.add(obs, action, float(reward), is_first=first, terminated=terminated,
                            truncated=truncated, theta_true=theta_vector(spec, info),
                            change_point=change_point(spec, first, int(info["global_step"])),
                            theta_s=blank["theta_s"], theta_r=blank["theta_r"],
                            latent_state=blank["latent_state"])
                self.step += 1
                done, first = terminated or truncated, False
                obs, info = next_obs, next_info
                _stop_initialisation(stop, "collecting random episodes")
            scratch.add_final(obs, theta_true=theta_vector(spec, info),
                              change_point=change_point(spec, False, int(info["global_step"])),
                              theta_s=blank["theta_s"], theta_r=blank["theta_r"],
                              latent_state=blank["latent_state"])
            rows.append((obs, np.zeros(spec.action_dim, np.float32), 0.0, False, False, info))
            episodes.append(rows)
            self.episodes += 1
            progress.advance()
        progress.close()
        if self.model is not None:
            self._fit_model(scratch, stop)
        self._fill_replay(episodes)

    def _phase(self, label: str, total: int, unit: str) -> PhaseProgress:
        """A phase's progress on the run's stderr (silent without a logger, as in benchmarks)."""
        if self.logger is not None:
            return self.logger.phase(label, total, unit)
        return PhaseProgress(label, total, unit, None)

    def _fit_model(self, scratch: ReplayBuffer, stop: StopRequest | None = None) -> None:
        """Alg. A2 line 5. The random episodes carry no θ yet: `RELABELS` times, evenly over the
        updates, the model being fitted labels them with its own θ chain, so that its windows
        start from a θ_{m-1} as acting's steps do (`model_training`)."""
        assert self.model is not None
        config = self.config
        length = min(config.run.sequence_length, len(scratch))
        sample = scratch.sample_sequences(max(config.run.model_batch, 8), length, self.rng)
        self.model.fit_normalization(to_model_batch(sample, self.device))
        relabel_every = max(config.run.init_updates // RELABELS, 1)
        progress = self._phase("model initialisation", config.run.init_updates, "updates")
        with threads_for(config.run.init_threads):  # nothing else runs beside the model here
            for update in range(config.run.init_updates):
                self.model.anneal(update)
                if update % relabel_every == 0:
                    self.agent.sync_acting_model()  # relabelling reads the model acting reads
                    self.agent.relabel(scratch)
                values = self._model_update(scratch)
                if (update + 1) % max(config.run.init_updates // 5, 1) == 0:
                    self._log({f"init/{key}": value for key, value in values.items()})
                progress.advance()
                _stop_initialisation(stop, "fitting the model")
        progress.close()
        self.model.freeze_graph()
        self.agent.sync_acting_model()
        graph = self.model.graph()
        graph.save(self.run_dir / "graph.json")
        if self.logger is not None:
            self.logger.log_graph(self.step, self.episodes, graph.to_json())

    def _fill_replay(self, episodes: list[list[tuple]]) -> None:
        """Put the initial episodes into replay with the θ the trained model infers for them."""
        spec, states, truths = self.spec, [], []
        self.agent.perception.reset()
        for rows in episodes:
            previous_action, previous_reward = np.zeros(spec.action_dim, np.float32), 0.0
            for index, (obs, action, reward, terminated, truncated, info) in enumerate(rows):
                first = index == 0
                change = change_point(spec, first, int(info["global_step"]))
                percept = self.agent.observe(obs, previous_action, previous_reward, first, change)
                states.append(percept.state)
                truths.append(theta_vector(spec, info))
                stored = self._stored(percept, info, change)
                if index == len(rows) - 1:
                    self.replay.add_final(obs, **stored)
                else:
                    self.replay.add(obs, action, reward, is_first=first, terminated=terminated,
                                    truncated=truncated, **stored)
                previous_action, previous_reward = action, reward
        self.agent.start_policy(np.stack(states), np.stack(truths))

    def _stored(self, percept: Percept, info: dict, change: bool) -> dict[str, Any]:
        latent = percept.state if self.spec.pixels else None
        return dict(theta_true=theta_vector(self.spec, info), change_point=change,
                    theta_s=percept.theta_s, theta_r=percept.theta_r, latent_state=latent)

    # --- policy learning ---------------------------------------------------------------------

    def _model_update(self, replay: ReplayBuffer) -> dict[str, float]:
        config = self.config
        values = self.agent.update_model(replay, self.rng, config.run.sequence_length,
                                         config.run.model_batch, config.run.model_burn_in)
        self._check_skipped()
        return values

    def _model_period(self) -> None:
        """This step's FN-VAE update (Alg. A2: every `model_every` steps): acting brought up to
        date with the previous one, the next one started. With overlapping updates it runs
        beside the next steps and its losses are collected at the next period
        (`agent/fans.py`); else it runs at once."""
        run, agent = self.config.run, self.agent
        self._collect_model_losses()
        agent.sync_acting_model()
        agent.start_model_update(self.replay, self.rng, run.sequence_length, run.model_batch,
                                 run.model_burn_in)
        if not agent.config.overlap_model_updates:
            self._collect_model_losses()

    def _collect_model_losses(self) -> None:
        self.latest.update(self.agent.finish_model_update())
        self._check_skipped()

    def _sac_update(self) -> dict[str, float]:
        values = self.agent.update_policy(self.replay, self.rng)
        self._check_skipped()
        return values

    def _check_skipped(self) -> None:
        """Stop with `TrainingDiverged` once the model or SAC skipped too many in a row."""
        counts = self.agent.skipped_in_row()
        for name, (in_row, _) in counts.items():
            if in_row < MAX_SKIPPED_UPDATES:
                continue
            self._log({f"{key.lower()}/skipped_updates": float(total)
                       for key, (_, total) in counts.items()})
            kept = checkpoint_paths(self.run_dir)
            where = (f"the last good checkpoint {kept[0]} is kept" if kept
                     else "no checkpoint had been written yet")
            raise TrainingDiverged(
                f"stopped at step {self.step}: {MAX_SKIPPED_UPDATES} {name} updates in a row "
                f"had non-finite losses or gradients (skipped); {where}; check the rewards and "
                "observations for huge or non-finite values")

    def learn(self, stop: StopRequest, stop_after: int | None) -> None:
        """Alg. A2 lines 8-27, until `total_steps` policy steps (or a stop)."""
        config, spec, times = self.config, self.spec, self.times
        obs, info = self._reset_env()
        percept = self.agent.observe(obs, np.zeros(spec.action_dim), 0.0, True, True)
        first, episode_return, episode_success, length = True, 0.0, False, 0
        change = True
        if self.logger is not None:
            self.logger.steps_per_second(self.policy_steps)  # the rate's starting point
        times.report()  # from here on
        while self.policy_steps < config.run.total_steps:
            theta_true = theta_vector(spec, info)
            with times.measure("act"):
                if self.policy_steps < config.run.start_steps:
                    action = self.rng.uniform(-1.0, 1.0, spec.action_dim).astype(np.float32)
                else:
                    action = self.agent.act(percept, theta_true, deterministic=False)
            with times.measure("env"):  # the simulator, and the renderer on pixels
                next_obs, reward, terminated, truncated, next_info = self.env.step(
                    to_env_action(action, self.env.action_space))
            reward = float(reward)
            with times.measure("replay_add"):
                self.replay.add(obs, action, reward, is_first=first, terminated=terminated,
                                truncated=truncated, **self._stored(percept, info, change))
            times.step()
            self.step += 1
            self.policy_steps += 1
            episode_return += reward
            episode_success |= bool(next_info.get("success", False))
            self.distances.update(next_info)
            length += 1
            done = terminated or truncated
            next_change = change_point(spec, False, int(next_info["global_step"]))
            with times.measure("perceive"):  # the FN-VAE's filter: θ (and pixel states)
                next_percept = self.agent.observe(next_obs, action, reward, False, next_change)
            if done:
                self.replay.add_final(next_obs, **self._stored(next_percept, next_info,
                                                               next_change))
            if self.model is not None and self.policy_steps % config.run.model_every == 0:
                with times.measure("model_wait"):  # sampling, syncing, waiting for the thread
                    self._model_period()
            with times.measure("sac"):  # its batch sampled from replay, and its update
                self.latest.update(self._sac_update())
            with times.measure("log"):
                if self.policy_steps % config.run.rerun_every == 0:
                    # o_t with its reconstruction, and the prediction of o_{t+1} from (s_t, a_t)
                    self._log_views(obs, action, percept, info)
                if self.policy_steps % config.run.log_every == 0:
                    times.add("model_thread", self.agent.take_update_seconds())
                    self._log({**self.latest, **times.report()})
                    assert self.logger is not None
                    self.logger.progress(self.policy_steps, "train")
            if done and self.logger is not None:  # θ against the truth at every episode's end
                self.logger.log_theta(self.step, self.episodes, percept, info)
            obs, info, percept, change = next_obs, next_info, next_percept, next_change
            first = False
            if done:
                self._end_episode(episode_return, episode_success, length, next_info)
                if self.agent.updater is not None and config.run.model_lr_decay < 1:
                    self.agent.scale_model_learning_rates(
                        config.run.model_lr_decay ** (self.episodes - config.run.init_episodes))
                episode_return, episode_success, length = 0.0, False, 0
                if self.policy_steps >= self.next_eval:
                    with times.measure("evaluate"):
                        self._evaluate(stop)
                if self.policy_steps >= self.next_checkpoint or (
                        stop_after is not None and self.policy_steps >= stop_after):
                    while self.next_checkpoint <= self.policy_steps:
                        self.next_checkpoint += config.run.checkpoint_every
                    with times.measure("checkpoint"):
                        self.save(mid_episode=False)
                    if stop_after is not None and self.policy_steps >= stop_after:
                        return
                if self.policy_steps >= config.run.total_steps:
                    break
                obs, info = self._reset_env()
                first, change = True, True
                percept = self.agent.observe(obs, np.zeros(spec.action_dim), 0.0, True, True)
            if stop:
                self.save(mid_episode=not done)
                assert stop.signal is not None
                name = stop.signal.name
                raise RunInterrupted(
                    f"{name}: checkpoint written at step {self.step}; continue with "
                    f"--resume {self.run_dir}", EXIT_CODES[stop.signal])

    def _end_episode(self, episode_return: float, success: bool, length: int,
                     info: dict) -> None:
        self.episodes += 1
        values = {"train/episode_return": episode_return, "train/episode_length": float(length)}
        if "success" in info:
            values["train/success"] = float(success)
        if info.get("sim_unstable"):
            values["train/sim_unstable"] = 1.0
            warnings.warn("the simulator became unstable (non-finite state or reward): the "
                          "episode ended early and training goes on; each such episode is "
                          "logged as train/sim_unstable in metrics.jsonl", RuntimeWarning,
                          stacklevel=2)  # one fixed text, so Python shows it once per run
        for name, value in info.get("theta", {}).items():
            values[f"theta_true/{name}"] = float(value)
        values.update(self.distances.metrics("train"))
        self.distances.reset()
        self._log(values)

    def _evaluate(self, stop: StopRequest | None = None) -> bool:
        """An evaluation phase, logged; False where a signal (`stop`) cut it short (nothing is
        logged, and the next evaluation is still due)."""
        config = self.config
        due = self.next_eval
        while self.next_eval <= self.policy_steps:
            self.next_eval += config.run.eval_every or config.run.total_steps
        video = None
        if config.run.save_video:
            video = self.run_dir / "videos" / f"eval_step_{self.step:09d}.mp4"
            video.parent.mkdir(exist_ok=True)
        progress = self._phase("evaluation", config.run.eval_episodes, "episodes")
        try:
            evaluation = evaluate(self.eval_env, self.env, self.spec, self.eval_perception,
                                  lambda percept, theta: self.agent.act(percept, theta, True),
                                  config.run.eval_episodes, video, progress.advance,
                                  (lambda: bool(stop)) if stop is not None else None)
        except EvaluationStopped:
            self.next_eval = due
            return False
        finally:
            progress.close()
        metrics = evaluation.metrics
        if evaluation.theta_trace is not None:  # the newest evaluation's; the final one stays
            write_theta_trace(self.run_dir / THETA_TRACE, self.spec, evaluation.theta_trace)
        self.last_eval, self.last_eval_step = metrics, self.policy_steps
        self._log(metrics)
        return True

    # --- logging and checkpoints ---------------------------------------------------------------

    def _log(self, values: dict[str, float]) -> None:
        if self.logger is not None:
            self.logger.log(self.step, values, self.episodes)

    def _log_views(self, obs: np.ndarray, action: np.ndarray, percept: Percept,
                   info: dict) -> None:
        if self.logger is not None:
            self.logger.log_step(self.step, self.episodes, obs, action, percept, info)

    def payload(self, mid_episode: bool, finished: bool = False) -> dict[str, Any]:
        return {
            "config": self.config.to_json(),
            "step": self.step, "policy_steps": self.policy_steps, "episodes": self.episodes,
            "next_checkpoint": self.next_checkpoint,
            "next_eval": self.next_eval, "mid_episode": mid_episode, "finished": finished,
            **self.agent.state_dict(),
            "replay": self.replay.state_dict(),
            "env": process_state(self.env),
            "rng": rng_state(self.rng), "torch_rng": self.agent.torch_rng_state(),
            "latest": dict(self.latest), "last_eval": dict(self.last_eval),
            "last_eval_step": self.last_eval_step,
            # so that a resumed run's recording file continues this one (viz/recording_files.py)
            "recording_id": self.logger.recording_id if self.logger is not None else None,
        }

    def save(self, mid_episode: bool, finished: bool = False) -> Path:
        """A checkpoint; `finished` marks the one written after the final evaluation."""
        return save_checkpoint(self.run_dir, self.step, self.payload(mid_episode, finished),
                               self.config.run.keep_checkpoints, self.identity)

    def restore(self, state: dict[str, Any]) -> None:
        for name in ("step", "policy_steps", "episodes", "next_checkpoint",
                     "next_eval"):
            setattr(self, name, int(state[name]))
        self.agent.load_state_dict(state)
        self.replay.load_state_dict(state["replay"])
        if state["env"] is not None:
            load_process_state(self.env, state["env"])
        self.rng = restore_rng(state["rng"])
        torch.set_rng_state(state["torch_rng"])
        self.latest = {key: float(value) for key, value in state["latest"].items()}
        self.last_eval = {key: float(value) for key, value in state["last_eval"].items()}
        self.last_eval_step = int(state["last_eval_step"])

    def close(self) -> None:
        with contextlib.suppress(Exception):  # the run is ending: only end the update
            self.agent.close()
        if self.logger is not None:
            self.logger.close()
        self.env.close()
        self.eval_env.close()


def restore_trainer(run_dir: Path, device: str = "auto") -> tuple[Trainer, Path]:
    """A `Trainer` restored from the newest readable checkpoint of `run_dir`, and that checkpoint.

    The trainer's evaluation env and perception stay fresh. The caller closes the trainer.
    Raises as `load` does.
    """
    config = load_config(run_dir)
    state, checkpoint = load_latest(run_dir, foreign_check(run_dir, config))
    set_threads(config)
    trainer = Trainer(config, run_dir, resolve_device(device))
    try:
        trainer.restore(state)
    except (RuntimeError, KeyError) as error:
        trainer.close()
        raise misfit_error(run_dir, checkpoint, error) from error
    return trainer, checkpoint


def run(config: TrainConfig, *, stop_after: int | None = None,
        resume_overrides: Collection[str] = (),
        sink_factory: SinkFactory | None = None,
        command: Sequence[str] | None = None) -> dict[str, float]:
    """Train as `config` says; returns the final summary (also printed and logged).

    sink_factory: builds the run's recorder beside metrics.jsonl (`pixel_fans.train.run` passes
    the Rerun one; None: metrics.jsonl alone).
    command: the command line that started it, for RUN_DIR/provenance.jsonl.
    stop_after: stop cleanly at the first episode end after this many policy steps, with a
    checkpoint (for resume tests), as if the run had been interrupted there.
    resume_overrides: with `config.run.resume`, the fields (of `RESUME_OVERRIDES`) taken from
    `config` rather than the saved config, which is rewritten with them; a larger
    `total_steps` trains a finished run on.
    """
    config, run_dir, resuming = prepare_run(config, resume_overrides)
    check_values(config, resolve_pixels(config))
    device = resolve_device(config.run.device)
    if config.run.threads > 0:
        torch.set_num_threads(config.run.threads)
    seed_everything(config.run.seed)
    try:
        trainer = Trainer(config, run_dir, device)
    except MemoryError as error:  # numpy refuses arrays beyond the address space at once
        raise UsageError(f"the run does not fit in memory ({error}); lower --replay-size or "
                         "--image-size") from error
    with contextlib.ExitStack() as signals:
        lock: RunFolderLock | None = None
        try:
            check_fits(config, trainer.spec, trainer.replay.nbytes)
            check_rendering(trainer.spec)
            try:  # taken before anything is written, and the folder checked again under it
                lock = RunFolderLock(run_dir)
            except (RunFolderBusy, OSError) as error:
                raise UsageError(str(error)) from error
            check_folder(run_dir, fresh=not resuming)
            state = None
            if resuming:
                state, path = load_latest(run_dir, foreign_check(run_dir, config))
                stored_id = (state.get("identity") or {}).get("run_id")
                if stored_id:  # checkpoints/index.json lost: the run's id is in its checkpoints
                    trainer.identity = dataclasses.replace(trainer.identity, run_id=stored_id)
                check_resume_budget(config, run_dir, state)
                if resume_overrides:
                    save_config(config, run_dir)
                if state.get("mid_episode"):
                    warnings.warn(f"{path.name} was written mid-episode: that episode restarts",
                                  stacklevel=2)
            else:
                save_config(config, run_dir)
            record_provenance(run_dir, command, resumed=resuming)
            sinks = [sink_factory(config, trainer.spec, run_dir, trainer.agent.acting_model,
                                  state.get("recording_id") if state else None)
                     if sink_factory else None,
                     TensorBoardSink(run_dir) if config.run.tensorboard else None]
            trainer.logger = RunLogger(run_dir, config.run.total_steps, combined(sinks),
                                       append=resuming)
            options = f" [{config.env.task_options}]" if config.env.task_options else ""
            print(f"pixel_fans: {config.env.task}{options} "
                  f"({'pixels' if trainer.spec.pixels else 'symbolic'}), "
                  f"method {config.method}, preset {config.preset}, device {device}, "
                  f"{config.run.init_episodes} init episodes + {config.run.total_steps} steps, "
                  f"run dir {run_dir}", flush=True)
            # entered here and left after trainer.close(): a signal while the run
            # closes is a second one of `stop_on_signals`, not one of set-up
            stop = signals.enter_context(stop_on_signals())
            if state is not None:
                trainer.restore(state)
            else:
                trainer.initialise(stop)
                trainer.save(mid_episode=False)
            trainer.learn(stop, stop_after)
            if stop_after is not None and trainer.policy_steps < config.run.total_steps:
                return dict(trainer.last_eval)
            if trainer.last_eval_step != trainer.policy_steps and not trainer._evaluate(stop):
                trainer.save(mid_episode=False)
                assert stop.signal is not None
                raise RunInterrupted(
                    f"{stop.signal.name} during the final evaluation: checkpoint written at "
                    f"step {trainer.step}; continue with --resume {run_dir}",
                    EXIT_CODES[stop.signal])
            trainer.save(mid_episode=False, finished=True)
            if trainer.model is not None:
                trainer.model.graph().save(run_dir / "graph.json")
            summary = dict(trainer.last_eval)
            trainer._log({"final/" + key.split("/", 1)[1]: value
                          for key, value in summary.items()})
            shown = ", ".join(f"{key} {value:.3f}" for key, value in summary.items())
            print(f"pixel_fans: done, {trainer.step} env steps; {shown}; run dir {run_dir}",
                  flush=True)
            return summary
        except OSError as error:
            if error.errno not in UNWRITABLE:
                raise
            raise UsageError(unwritable_message(run_dir, error)) from error
        finally:
            trainer.close()
            if lock is not None:
                lock.release()


UNWRITABLE = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EACCES, errno.EPERM)
"""Errors of a run folder that stops taking writes mid-run (a full disk, a lost mount)."""


def unwritable_message(run_dir: Path, error: OSError) -> str:
    """What a run stopped by an unwritable folder left, and how to go on."""
    where = f"{error.filename}" if error.filename else str(run_dir)
    kept = checkpoint_paths(run_dir)
    then = (f"its last checkpoint {kept[0].name} is kept: free space and continue with "
            f"--resume {run_dir}") if kept else (
        "it had no checkpoint yet: free space and run the same command again")
    return f"cannot write {where} ({error.strerror or error}); {then}"


__all__ = ["RunInterrupted", "Trainer", "TrainingDiverged", "run"]
