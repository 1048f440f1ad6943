"""Evaluation episodes with the deterministic policy, on a separate env instance.

The evaluation env first takes the training env's process state (episode index, global step,
factor RNG), so evaluation faces the change factors the agent is about to face; the training env
is not disturbed. A `gym:` env without a `state_dict()` of its own runs a process of its own,
seeded at its first reset (`envs/process.py`).

With a model, evaluation also says whether the inferred θ carries the true factors:
`eval/theta_corr/<factor>` is the largest |Pearson r| between any inferred θ dimension (θ^s and
θ^r) and that true factor over the evaluation's steps (the latent θ is identified only up to an
invertible map, so a sign or scale says nothing; a factor that did not vary is left out).
`write_theta_trace` keeps that best-matching dimension per step, mapped affinely onto the
factor's units, beside the truth: what `python -m pixel_fans.report` measures the adaptation
latency on.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import cast

import gymnasium as gym
import numpy as np

from pixel_fans.agent.perception import Percept, Perception, change_point
from pixel_fans.envs.process import share_process
from pixel_fans.envs.spec import EnvSpec
from pixel_fans.run.progress import GoalDistances, mean_metrics

THETA_TRACE = "theta_trace.csv"
"""The run folder's file of the newest evaluation's θ per step (`write_theta_trace`)."""

Policy = Callable[[Percept, np.ndarray], np.ndarray]
"""(percept, true θ) → action in [-1, 1]."""


class EvaluationStopped(Exception):
    """`evaluate`'s `stopped()` said so after a step: the evaluation was dropped unfinished."""


def theta_vector(spec: EnvSpec, info: dict) -> np.ndarray:
    """The true factors of `info["theta"]` in the spec's order (θ^s names, then θ^r)."""
    theta = info.get("theta", {})
    return np.array([theta[name] for name in spec.theta_names], np.float32)


def to_env_action(action: np.ndarray, space: gym.Space) -> np.ndarray:
    """[-1, 1] → the bounds of the env's Box action space (every task's, checked at set-up)."""
    box = cast(gym.spaces.Box, space)
    low, high = box.low, box.high
    return (low + (np.asarray(action) + 1.0) * 0.5 * (high - low)).astype(box.dtype)


@dataclass(frozen=True)
class Evaluation:
    """What one evaluation measured."""

    metrics: dict[str, float]
    """`eval/return` (mean), `eval/return_std`, `eval/success`, goal distances and
    `eval/theta_corr/<factor>` where they apply."""
    returns: list[float]
    """Per episode."""
    successes: list[bool] | None
    """Per episode; None for tasks that report no success."""
    theta_trace: ThetaTrace | None = None
    """Every step's inferred and true θ (None without a model or without true factors)."""


@dataclass(frozen=True)
class ThetaTrace:
    """θ over an evaluation's steps: rows are the steps at which the policy acted."""

    episode: np.ndarray
    """`(N,)` int: the evaluation episode (0, 1, ...)."""
    global_step: np.ndarray
    """`(N,)` int: the env's process step of the observation acted on."""
    inferred: np.ndarray
    """`(N, p + q)`: the inferred θ^s and θ^r means."""
    truths: np.ndarray
    """`(N, n)`: the true factors in the spec's order."""


def evaluate(env: gym.Env, train_env: gym.Env | None, spec: EnvSpec, perception: Perception,
             policy: Policy, episodes: int, video_path: Path | None = None,
             on_episode: Callable[[], None] | None = None,
             stopped: Callable[[], bool] | None = None) -> Evaluation:
    """Return (and success and goal distances where the task reports them, `progress.py`)
    over `episodes` episodes, on the process `train_env` is at (None: `env`'s own).
    `on_episode` is called after each one; where `stopped()` turns true after a step,
    `EvaluationStopped` is raised (a signal: the caller saves and stops)."""
    if train_env is not None:
        share_process(train_env, env)
    perception.reset()
    returns, successes, frames = [], [], []
    inferred, truths, goal_distances = [], [], []
    rows: list[tuple[int, int]] = []  # (episode, global step) of each θ row
    tracker = GoalDistances()
    assert isinstance(env.action_space, gym.spaces.Box)
    for episode in range(episodes):
        obs, info = env.reset()  # seeded at its first reset only, like the training env
        percept = perception.observe(obs, np.zeros(spec.action_dim), 0.0, True, True)
        total, success, done = 0.0, False, False
        while not done:
            truth = theta_vector(spec, info)
            if percept.theta_s is not None and percept.theta_r is not None:
                inferred.append(np.concatenate([percept.theta_s, percept.theta_r]))
                truths.append(truth)
                rows.append((episode, int(info.get("global_step", len(rows)))))
            action = policy(percept, truth)
            obs, reward, terminated, truncated, info = env.step(to_env_action(action,
                                                                              env.action_space))
            if video_path is not None and episode == 0:
                frames.append(env.render())
            total += float(reward)
            success |= bool(info.get("success", False))
            tracker.update(info)
            done = terminated or truncated
            percept = perception.observe(obs, action, float(reward), False,
                                         change_point(spec, False, int(info["global_step"])))
            if stopped is not None and stopped():
                raise EvaluationStopped
        returns.append(total)
        successes.append(success)
        goal_distances.append(tracker.metrics("eval"))
        tracker.reset()
        if on_episode is not None:
            on_episode()
    if video_path is not None and frames:
        from pixel_fans.run.video import save_video

        save_video(cast(list[np.ndarray], frames), video_path)  # rgb_array frames
    metrics = {"eval/return": float(np.mean(returns)), "eval/return_std": float(np.std(returns))}
    if "success" in info:
        metrics["eval/success"] = float(np.mean(successes))
    metrics.update(mean_metrics(goal_distances))
    trace = None
    if inferred:
        trace = ThetaTrace(np.array([e for e, _ in rows]), np.array([g for _, g in rows]),
                           np.stack(inferred), np.stack(truths))
        metrics.update(theta_correlations(spec, trace.inferred, trace.truths))
    return Evaluation(metrics, returns, successes if "success" in info else None, trace)


def theta_correlations(spec: EnvSpec, inferred: np.ndarray, truths: np.ndarray
                       ) -> dict[str, float]:
    """`eval/theta_corr/<factor>` (see the module docstring): inferred `(N, p + q)`, truths
    `(N, n)` in the spec's factor order."""
    # max - min, not std: a float32 std of a constant column can come out as 1e-7
    inferred, truths = np.asarray(inferred, np.float64), np.asarray(truths, np.float64)
    varying = inferred[:, np.ptp(inferred, axis=0) > 0]
    result = {}
    for index, name in enumerate(spec.theta_names):
        truth = truths[:, index]
        if np.ptp(truth) == 0 or varying.shape[1] == 0:
            continue
        r = np.corrcoef(np.column_stack([truth, varying]), rowvar=False)[0, 1:]
        result[f"eval/theta_corr/{name}"] = float(np.max(np.abs(r)))
    return result


def write_theta_trace(path: Path, spec: EnvSpec, trace: ThetaTrace) -> None:
    """`path` as CSV, a row per step: `episode`, `global_step`, then per true factor that varied
    `true/<factor>` and `fit/<factor>`, the inferred dimension with the largest |r| with it (as
    `eval/theta_corr`) mapped onto its units by a least-squares affine fit over the trace.
    Nothing is written where no factor varied."""
    inferred = np.asarray(trace.inferred, np.float64)
    varying = np.flatnonzero(np.ptp(inferred, axis=0) > 0)
    columns: dict[str, np.ndarray] = {}
    for index, name in enumerate(spec.theta_names):
        truth = np.asarray(trace.truths[:, index], np.float64)
        if np.ptp(truth) == 0 or varying.size == 0:
            continue
        r = np.atleast_2d(np.corrcoef(np.column_stack([truth, inferred[:, varying]]),
                                      rowvar=False))[0, 1:]
        best = inferred[:, varying[int(np.argmax(np.abs(r)))]]
        slope, intercept = np.polyfit(best, truth, 1)
        columns[f"true/{name}"] = truth
        columns[f"fit/{name}"] = slope * best + intercept
    if not columns:
        return
    lines = [",".join(["episode", "global_step", *columns])]
    for row in range(len(trace.episode)):
        values = [f"{columns[key][row]:.5g}" for key in columns]
        lines.append(",".join([str(trace.episode[row]), str(trace.global_step[row]), *values]))
    path.write_text("\n".join(lines) + "\n")


def pearson(x: np.ndarray, y: np.ndarray) -> float:
    """Pearson r of two 1-D samples (nan when either is constant)."""
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    if np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan")
    return float(np.corrcoef(x, y)[0, 1])
