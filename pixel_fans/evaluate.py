"""`python -m pixel_fans.evaluate RUN_DIR`: evaluate a saved run's policy and print JSON.

The agent of the run's newest checkpoint (`pixel_fans.load`) plays `--episodes` episodes with
the deterministic policy on a fresh env of the run's task, seeded as training's evaluation env,
its change schedule from episode 0. `--task-options KEY=VALUE,...` are laid over the run's own
(e.g. `wind_scale=3` to try a Half-Cheetah policy in stronger wind). The JSON on stdout holds
the returns per episode and their mean and std, the success per episode and its rate where the
task reports success, the goal distances, and `theta_corr` (per true factor, the best |Pearson r|
of an inferred θ dimension over the steps; FANS-RL and pixel runs). Bad input prints one line on
stderr and exits with 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

USAGE_ERROR = 2
PROG = "python -m pixel_fans.evaluate"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG, description="Evaluate a saved run's deterministic policy; print JSON.")
    parser.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a training run's folder")
    parser.add_argument("--episodes", type=int, default=None,
                        help="evaluation episodes (default: the run's --eval-episodes)")
    parser.add_argument("--task-options", default=None, metavar="KEY=VALUE[,KEY=VALUE...]",
                        help="task options laid over the run's own")
    parser.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"))
    return parser


def merged_options(saved: str | None, given: str | None) -> str | None:
    """`KEY=VALUE,...` of the run with the given keys replacing its own."""
    pairs: dict[str, str] = {}
    for text in (saved, given):
        for item in (text or "").split(","):
            if item.strip():
                key, _, value = item.partition("=")
                pairs[key.strip()] = value.strip()
    return ",".join(f"{key}={value}" for key, value in pairs.items()) or None


def evaluate_run(run_dir: Path, episodes: int | None = None, task_options: str | None = None,
                 device: str = "auto") -> dict[str, Any]:
    """The JSON-ready result of evaluating `run_dir` (see the module docstring)."""
    from pixel_fans.run.config import with_values
    from pixel_fans.run.evaluation import evaluate
    from pixel_fans.run.restore import load
    from pixel_fans.run.setup import make_run_env

    loaded = load(run_dir, device)
    config = with_values(loaded.config, {"env.task_options": merged_options(
        loaded.config.env.task_options, task_options)})
    count = loaded.config.run.eval_episodes if episodes is None else episodes
    if count < 1:
        raise ValueError(f"--episodes {count}: evaluate at least one episode")
    env, _ = make_run_env(config, "eval")
    try:
        result = evaluate(env, None, loaded.spec, loaded.agent.new_perception(),
                          lambda percept, theta: loaded.agent.act(percept, theta, True), count)
    finally:
        env.close()
    metrics = result.metrics
    summary: dict[str, Any] = {
        "run_dir": str(run_dir), "checkpoint": str(loaded.checkpoint), "task": config.env.task,
        "task_options": config.env.task_options, "method": config.method, "episodes": count,
        "returns": result.returns, "return_mean": metrics["eval/return"],
        "return_std": metrics["eval/return_std"],
        "successes": result.successes,
        "success_rate": metrics.get("eval/success"),
        "theta_corr": {key.rsplit("/", 1)[1]: value for key, value in metrics.items()
                       if key.startswith("eval/theta_corr/")},
    }
    summary.update({key.split("/", 1)[1]: value for key, value in metrics.items()
                    if key.endswith(("_to_goal_final", "_to_goal_min"))})
    return summary


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from pixel_fans.envs.rendering import RenderingUnavailable
    from pixel_fans.run.checkpoint import NoCheckpoint, UnsafeCheckpoint
    from pixel_fans.run.restore import RunDirError

    try:
        summary = evaluate_run(args.run_dir, args.episodes, args.task_options, args.device)
    except (RunDirError, NoCheckpoint, UnsafeCheckpoint, RenderingUnavailable,
            ValueError) as error:  # UsageError (bad task options, device) is a ValueError
        print(f"pixel_fans.evaluate: error: {error}", file=sys.stderr, flush=True)
        return USAGE_ERROR
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
