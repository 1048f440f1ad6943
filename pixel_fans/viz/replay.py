"""`python -m pixel_fans.viz --replay RUN_DIR`: roll a trained checkpoint out and record it.

The agent is loaded by `pixel_fans.run.restore.load`, and the rollout uses a fresh env, seeded as
training's evaluation env, and a fresh FN-VAE carry, so a replay of one checkpoint repeats
exactly. The deterministic policy acts, as in
evaluation.

Every `every`-th step is recorded with `log_step_views`, as training records it: the observed
frame, the reconstruction of it, the one-step prediction of the next frame given the action the
policy takes there, inferred θ against `info["theta"]`, and for Sawyer tasks the goal and the
end effector. Timelines: `step` counts replay steps from 0, `episode` replay episodes from 0.
Each episode's return (and success) goes to `eval/return` (`eval/success`), the learned graph
and masks once at the start, so the default blueprint shows them where training shows its own.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

from pixel_fans.agent.perception import change_point
from pixel_fans.envs.base import NonStationaryEnv
from pixel_fans.run.config import with_values
from pixel_fans.run.evaluation import theta_vector, to_env_action
from pixel_fans.run.restore import LoadedRun, RunDirError, load
from pixel_fans.seeding import derive_seed
from pixel_fans.viz.model_views import build_recorder, log_step_views
from pixel_fans.viz.recorder import RerunRecorder

REPLAY_NAME = "replay.rrd"
DEFAULT_EPISODES = 3


class ReplayError(RunDirError):
    """The replay's arguments are wrong, or its run cannot be rebuilt (the message says why)."""


@dataclass(frozen=True)
class ReplayResult:
    """What `replay` recorded: where, from which checkpoint, and how the policy did."""

    path: Path
    checkpoint: Path
    steps: int
    """Replay steps taken (all episodes)."""
    logged: int
    """Steps recorded with frames and θ (every `every`-th step)."""
    returns: list[float]
    successes: list[bool] | None
    """Per episode; None for tasks that report no success."""


def replay(run_dir: Path, episodes: int = DEFAULT_EPISODES, out: Path | None = None,
           every: int = 1, device: str = "auto") -> ReplayResult:
    """Roll the newest checkpoint of `run_dir` out for `episodes` episodes into `out`.

    out: the .rrd to write (default RUN_DIR/replay.rrd); where it exists, `build_recorder` picks
    the next free `STEM.N.rrd` (an earlier recording is never truncated) and the result's `path`
    says which. Raises ReplayError for bad arguments, a directory without config.json or a
    checkpoint this version's model cannot load (a RunDirError, as `load` raises it);
    `NoCheckpoint` without checkpoints.
    """
    if episodes < 1 or every < 1:
        raise ReplayError(f"episodes and every must be >= 1, got {episodes} and {every}")
    out = Path(out) if out is not None else Path(run_dir) / REPLAY_NAME
    if out.suffix != ".rrd":
        raise ReplayError(f"--out {out}: the recording must be a .rrd file")
    loaded = load(Path(run_dir), device)
    model = loaded.agent.model
    sinks = with_values(loaded.config, {"run.rerun": True, "run.rerun_save": str(out),
                                        "run.rerun_spawn": False, "run.rerun_connect": None})
    recorder = build_recorder(sinks, loaded.spec, run_dir, model)
    assert recorder is not None  # run.rerun is on
    env = loaded.make_env()
    try:
        with recorder:
            if model is not None:
                recorder.set_time(0, 0)
                recorder.log_graph(model.graph().to_json())
            assert recorder.save_path is not None
            return _roll_out(loaded, env, recorder, episodes, every, recorder.save_path)
    finally:
        env.close()


def _roll_out(loaded: LoadedRun, env: gym.Env, recorder: RerunRecorder, episodes: int,
              every: int, out: Path) -> ReplayResult:
    """The episodes themselves (the recorder's sinks are open, the agent restored)."""
    agent, spec, perception = loaded.agent, loaded.spec, loaded.agent.new_perception()
    fresh = isinstance(env.unwrapped, NonStationaryEnv)
    assert isinstance(env.action_space, gym.spaces.Box), env.action_space
    step, logged = 0, 0
    returns: list[float] = []
    successes: list[bool] = []
    for episode in range(episodes):
        obs, info = env.reset() if fresh else env.reset(
            seed=derive_seed(loaded.config.run.seed, f"replay-{episode}"))
        percept = perception.observe(obs, np.zeros(spec.action_dim), 0.0, True, True)
        total, success, done = 0.0, False, False
        while not done:
            action = agent.act(percept, theta_vector(spec, info), deterministic=True)
            if step % every == 0:
                recorder.set_time(step, episode)
                log_step_views(recorder, agent.model, spec, obs, action, percept, info)
                logged += 1
            obs, reward, terminated, truncated, info = env.step(
                to_env_action(action, env.action_space))
            total += float(reward)
            success |= bool(info.get("success", False))
            done = terminated or truncated
            step += 1
            percept = perception.observe(obs, action, float(reward), False,
                                         change_point(spec, False, int(info["global_step"])))
        recorder.set_time(step, episode)
        values = {"eval/return": total}
        if "success" in info:
            values["eval/success"] = float(success)
        recorder.log_scalars(values)
        returns.append(total)
        successes.append(success)
    has_success = "success" in info
    return ReplayResult(out, loaded.checkpoint, step, logged, returns,
                        successes if has_success else None)
