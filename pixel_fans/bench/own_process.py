"""`python -m pixel_fans.bench.own_process`: the trainer's defaults on a factored process of one's
own: by default `pixel_fans.examples.factored_process`, a plain gymnasium env written apart from
the generated processes; any `--env-module` whose `--task gym:ID` env has a `true_graph()` in
graph.json's layout.

It trains one run, `python -m pixel_fans.train --env-module MODULE --task gym:ID --run-dir OUT`
with no other flag (those given after `--` are added), as a user would, then prints the F1 of
each mask of the run's graph.json against the env's true graph (C^{θs→s} by the states any θ^s
dimension touches, as `bench.structure` scores it) and whether s^min is exact. A finished run
in OUT is only read again.
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

import gymnasium as gym
import numpy as np

from pixel_fans.bench.ci_baseline import mask_f1
from pixel_fans.bench.structure import GOAL_MEAN, SCORED_MASKS, SHOWN_MASKS
from pixel_fans.envs.graph_paths import reward_ancestors
from pixel_fans.envs.registry import GYM_PREFIX
from pixel_fans.model.graph import LearnedGraph
from pixel_fans.run.cli import parse_config
from pixel_fans.run.jobs import train_run

MODULE, TASK = "pixel_fans.examples.factored_process", "gym:FactoredProcess-v0"


def true_graph(module: str, task: str) -> dict[str, np.ndarray]:
    """The `true_graph()` of the env that `module` registers as `task` (gym:ID)."""
    importlib.import_module(module)
    env = gym.make(task.removeprefix(GYM_PREFIX))
    try:
        return env.unwrapped.true_graph()  # type: ignore[attr-defined]
    finally:
        env.close()


def score(run_dir: Path, truth: dict[str, np.ndarray]) -> dict[str, float]:
    """F1 per mask of `SHOWN_MASKS` of the run's graph.json against `truth`."""
    graph = LearnedGraph.load(run_dir / "graph.json")
    return {key: mask_f1(key, graph.masks[key].values, truth[key]) for key in SHOWN_MASKS}


def main(argv: list[str] | None = None) -> str:
    parser = argparse.ArgumentParser(prog="python -m pixel_fans.bench.own_process",
                                     description=__doc__)
    parser.add_argument("--env-module", default=MODULE, help="the module that registers --task")
    parser.add_argument("--task", default=TASK, help="gym:ID of an env with a true_graph()")
    parser.add_argument("--out", default="runs/own_process", help="the run dir")
    parser.add_argument("train", nargs="*", help="more train flags, after -- (default none)")
    args = parser.parse_args(argv)
    run_dir = Path(args.out)
    flags = ["--env-module", args.env_module, "--task", args.task, "--run-dir", str(run_dir),
             *args.train]
    steps = parse_config(flags).run.total_steps
    try:
        truth = true_graph(args.env_module, args.task)
    except (ImportError, gym.error.Error, AttributeError) as error:
        parser.error(f"{args.task} from --env-module {args.env_module}: {error}; the benchmark "
                     "needs a registered env with a true_graph() in graph.json's layout")
    train_run(run_dir, flags, steps, run_dir.parent / f"{run_dir.name}.log")
    f1 = score(run_dir, truth)
    learned = LearnedGraph.load(run_dir / "graph.json")
    exact = learned.s_min_indices == reward_ancestors(truth["s->s"], truth["s->r"])
    lines = [f"{args.task} (train flags: {' '.join(args.train) or 'none'}): F1 of the learned "
             "graph"]
    for key in SHOWN_MASKS:
        verdict = "" if key not in SCORED_MASKS else (
            "  goal met" if f1[key] >= GOAL_MEAN else "  goal not met")
        lines.append(f"  {key:11} {f1[key]:.2f}{verdict}")
    lines.append(f"  s_min exact {'yes' if exact else 'no'}")
    report = "\n".join(lines)
    print(report)
    return report


if __name__ == "__main__":
    main()
