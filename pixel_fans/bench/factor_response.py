"""`python -m pixel_fans.bench.factor_response`: trained policies with one change factor held.

For each run (a run directory, or every run directory in a folder such as the `--out` of
`pixel_fans.bench.learning`), the deterministic policy of the newest checkpoint plays `--episodes`
episodes with the true factor `--factor` held at each of `--values`
(`NonStationaryEnv.hold_factors`). The script prints the mean return per value and, with
`--info KEY`, the mean of `info[KEY]` over each episode's steps from `--from-step` on; on
Half-Cheetah `--info x_velocity` says whether a policy still runs at the target speed against a
given wind. Then the mean per method over the runs.

What each method gets of the held factor: the Oracle reads it as its θ input; FANS-RL infers θ
from what it observes, its FN-VAE carry kept across the episodes at one value (as it is across
training episodes); SAC has the state alone. A policy that adapts holds its return across the
values; one that misreads θ shows it as a speed off the target on either side.

`--told U [U ...]` (Oracle runs only) decouples the two: the Oracle's θ input reads the factor as
each U while the env holds it at each of `--values`, one table per U. It says whether a policy
acts on the factor it meets or on the one it is told.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

from pixel_fans.agent.perception import Perception, change_point
from pixel_fans.envs.base import NonStationaryEnv
from pixel_fans.run.checkpoint import NoCheckpoint
from pixel_fans.run.evaluation import theta_vector, to_env_action
from pixel_fans.run.restore import LoadedRun, RunDirError, load, load_config


@dataclass(frozen=True)
class Response:
    """One run's results, per held value."""

    run: str
    method: str
    told: float | None
    """The factor's value in the Oracle's θ input (None: the held value itself)."""
    returns: dict[float, float]
    """Mean episode return."""
    info: dict[float, float]
    """Mean of `info[KEY]` from the chosen step on (empty without an info key)."""


def run_dirs(paths: list[Path]) -> list[Path]:
    """Each path that is a run directory, or the run directories directly inside it."""
    found: list[Path] = []
    for path in paths:
        if (path / "config.json").is_file():
            found.append(path)
            continue
        inside = sorted(p for p in path.glob("*") if (p / "config.json").is_file())
        if not inside:
            raise RunDirError(f"{path} is no run directory and holds none")
        found += inside
    return found


def runs_named_or_inside(paths: list[Path], methods: tuple[str, ...]) -> list[Path]:
    """Each path that is a run directory, whatever its method (the tool refuses it with its
    reason), then the runs of `methods` inside the other paths (folders of runs)."""
    named = [path for path in paths if (path / "config.json").is_file()]
    inside = run_dirs([path for path in paths if path not in named])
    return named + [run for run in inside if load_config(run).method in methods]


def runs_parser(module: str, description: str | None, runs_help: str) -> argparse.ArgumentParser:
    """The command line of a bench script over trained runs: `python -m MODULE RUNS...`."""
    parser = argparse.ArgumentParser(prog=f"python -m {module}", description=description)
    parser.add_argument("runs", nargs="+", type=Path, help=runs_help)
    return parser


def factor_response(run_dir: Path, factor: str, values: list[float], episodes: int,
                    info_key: str | None = None, from_step: int = 0,
                    told: float | None = None) -> Response:
    """The newest checkpoint of `run_dir` with `factor` held at each of `values` (and, for an
    Oracle run with `told`, read as `told` in its θ input)."""
    loaded = load(run_dir, device="cpu")
    config, spec = loaded.config, loaded.spec
    wrapped = loaded.make_env()
    try:
        env = wrapped.unwrapped
        if not isinstance(env, NonStationaryEnv):
            raise RunDirError(f"{run_dir} trained on {config.env.task}, which has no change "
                              "factors to hold")
        if factor not in spec.theta_names:
            raise RunDirError(f"{run_dir}: {config.env.task} has no factor {factor!r}; its "
                              f"factors are {', '.join(spec.theta_names)}")
        if told is not None and config.method != "oracle":
            raise RunDirError(f"{run_dir} is a {config.method} run; --told sets the "
                              "Oracle's θ input: pass oracle runs only")
        told_index = spec.theta_names.index(factor)
        perception = loaded.agent.new_perception()
        returns: dict[float, float] = {}
        info_means: dict[float, float] = {}
        for value in values:
            env.hold_factors({factor: value})
            perception.reset()
            totals, readings = zip(*(_episode(loaded, wrapped, perception, info_key, from_step,
                                              told_index, told)
                                     for _ in range(episodes)), strict=True)
            returns[value] = float(np.mean(totals))
            if info_key is not None:
                info_means[value] = float(np.mean(readings))
        return Response(run_dir.name, config.method, told, returns, info_means)
    finally:
        wrapped.close()


def _episode(loaded: LoadedRun, env: gym.Env, perception: Perception, info_key: str | None,
             from_step: int, told_index: int, told: float | None) -> tuple[float, float]:
    """One evaluation episode: its return and the mean of `info[info_key]` from `from_step`;
    with `told`, the policy's true θ reads `told` at `told_index`."""
    spec = loaded.spec
    assert isinstance(env.action_space, gym.spaces.Box)
    obs, info = env.reset()
    percept = perception.observe(obs, np.zeros(spec.action_dim), 0.0, True, True)
    total, readings, done = 0.0, [], False
    while not done:
        theta = theta_vector(spec, info)
        if told is not None:
            theta[told_index] = told
        action = loaded.agent.act(percept, theta, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(to_env_action(action,
                                                                          env.action_space))
        if info_key is not None:
            if info_key not in info:
                raise RunDirError(f"--info {info_key}: the env's info has no such key; it has "
                                  f"{', '.join(sorted(info))}")
            if env.unwrapped.episode_step > from_step:  # type: ignore[attr-defined]
                readings.append(float(info[info_key]))
        total += float(reward)
        done = terminated or truncated
        percept = perception.observe(obs, action, float(reward), False,
                                     change_point(spec, False, int(info["global_step"])))
    return total, float(np.mean(readings)) if readings else float("nan")


def table(responses: list[Response], values: list[float], info_key: str | None) -> str:
    """Rows per run, then the mean per method: `return` or `return / info` per value."""
    def cells(returns: list[dict[float, float]], info: list[dict[float, float]]) -> str:
        out = []
        for value in values:
            text = f"{statistics.mean(r[value] for r in returns):7.1f}"
            if info_key is not None:
                text += f" / {statistics.mean(i[value] for i in info):5.2f}"
            out.append(f"{text:>15}")
        return " ".join(out)

    width = max(len(r.run) for r in responses)
    head = "return" + (f" / {info_key}" if info_key else "") + ", per held value"
    if responses[0].told is not None:
        head += f", the Oracle's θ input set to {responses[0].told:g}"
    lines = [head, f"{'':{width}} " + " ".join(
        f"{value:>15g}" for value in values)]
    lines += [f"{r.run:{width}} {cells([r.returns], [r.info])}" for r in responses]
    methods: dict[str, list[Response]] = defaultdict(list)
    for response in responses:
        methods[response.method].append(response)
    if len(responses) > len(methods):
        for method, group in methods.items():
            means = cells([r.returns for r in group], [r.info for r in group])
            lines.append(f"{f'mean {method} ({len(group)})':{width}} {means}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = runs_parser("pixel_fans.bench.factor_response", __doc__,
                         "run directories, or folders of them (e.g. runs/learning)")
    parser.add_argument("--factor", required=True, help="true factor to hold, e.g. wind")
    parser.add_argument("--values", type=float, nargs="+", required=True,
                        help="values to hold it at")
    parser.add_argument("--episodes", type=int, default=3, help="episodes per value")
    parser.add_argument("--info", dest="info_key", help="info key to average, e.g. x_velocity")
    parser.add_argument("--from-step", type=int, default=0,
                        help="average --info over each episode's steps from this 0-based index on")
    parser.add_argument("--told", type=float, nargs="+",
                        help="Oracle runs only: values their θ input reads the factor as, each "
                             "against every held value (a table per value)")
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.from_step < 0:
        parser.error("--episodes must be >= 1 and --from-step >= 0")
    tables = []
    try:
        runs = run_dirs(args.runs)
        for told in args.told or [None]:
            responses = [factor_response(run, args.factor, args.values, args.episodes,
                                         args.info_key, args.from_step, told) for run in runs]
            tables.append(table(responses, args.values, args.info_key))
    except (RunDirError, NoCheckpoint) as error:
        print(f"pixel_fans.bench.factor_response: error: {error}", file=sys.stderr)
        return 2
    print("\n\n".join(tables))
    return 0


if __name__ == "__main__":
    sys.exit(main())
