"""`python -m pixel_fans.bench.sac_reference`: this project's SAC beside Stable-Baselines3's SAC.

Both learn a plain gymnasium task (default HalfCheetah-v5) for the same number of env steps with
the same hyper-parameters (D.4.2: 2×256 actor and twin critics, Adam 3e-4, batch 256, replay
50,000, γ 0.99, τ 0.005, automatic entropy with target −|A|, one gradient step per env step),
the same warm-up (`--random-steps` uniform random actions, then the policy acts and learns), and
the same final evaluation (`--eval-episodes` deterministic episodes); the script prints the mean
and standard deviation over seeds of each one's final return. Running it again reads the runs
that finished under `--out`.

Ours runs as `python -m pixel_fans.train --task gym:ID --method sac`: its random steps are one
initialisation episode (HalfCheetah's 1,000 steps; `--random-steps` must be a whole number of
episodes) and `--start-steps 0`. Known differences that remain: ours standardises the policy's
inputs with running statistics and starts SAC updates on the random episode's data, SB3 feeds
raw observations and starts updating at `learning_starts`.

Needs Stable-Baselines3, which the project does not depend on: `pip install -e '.[reference]'`
(the project's torch pin keeps pip from replacing torch).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import statistics
import subprocess
import sys
from pathlib import Path

from pixel_fans.bench.learning import learning_run, run_jobs

IMPLEMENTATIONS = ("pixel_fans", "sb3")


def reference_run(env_id: str, steps: int, random_steps: int, seed: int, episodes: int) -> float:
    """Stable-Baselines3 SAC with D.4.2's settings; the mean deterministic return after it."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import SAC
    from stable_baselines3.common.evaluation import evaluate_policy

    torch.set_num_threads(1)
    agent = SAC("MlpPolicy", gym.make(env_id), learning_rate=3e-4, buffer_size=50_000,
                learning_starts=random_steps, batch_size=256, tau=0.005, gamma=0.99,
                train_freq=1, gradient_steps=1, ent_coef="auto",
                policy_kwargs={"net_arch": [256, 256]}, seed=seed, device="cpu", verbose=0)
    agent.learn(total_timesteps=random_steps + steps)
    eval_env = gym.make(env_id)
    eval_env.reset(seed=seed + 10_000)
    returns, _ = evaluate_policy(agent, eval_env, n_eval_episodes=episodes, deterministic=True,
                                 return_episode_rewards=True)
    assert isinstance(returns, list)
    return statistics.mean(float(value) for value in returns)


def _sb3_result(log: Path) -> float | None:
    """The final return an SB3 run printed as its last line; None if it has not finished."""
    lines = log.read_text().strip().splitlines() if log.exists() else []
    try:
        return float(json.loads(lines[-1])["final_return"]) if lines else None
    except (ValueError, KeyError):
        return None


def train(job: tuple[str, int], args: argparse.Namespace) -> tuple[float, bool]:
    """One run's final return, and whether this call trained (False: read a finished run)."""
    implementation, seed = job
    out = Path(args.out)
    name = f"{implementation}-{seed}"
    if implementation != "sb3":
        run_dir = out / name
        return learning_run(run_dir, [
            "--task", f"gym:{args.env}",
            "--method", "sac", "--seed", str(seed), "--preset", "cpu",
            "--total-steps", str(args.steps),
            "--init-episodes", str(args.random_steps // args.episode_length),
            "--start-steps", "0", "--eval-every", "0", "--eval-episodes", str(args.eval_episodes),
            "--run-dir", str(run_dir), "--no-rerun"], args.steps, args.workers)
    log = out / f"{name}.log"
    finished = _sb3_result(log)
    if finished is not None:
        return finished, False
    out.mkdir(parents=True, exist_ok=True)
    with open(log, "w") as handle:
        subprocess.run([sys.executable, "-m", "pixel_fans.bench.sac_reference", "--env", args.env,
                        "--steps", str(args.steps), "--random-steps", str(args.random_steps),
                        "--eval-episodes", str(args.eval_episodes),
                        "--reference-seed", str(seed)],
                       stdout=handle, stderr=subprocess.STDOUT, check=True)
    value = _sb3_result(log)
    if value is None:
        raise RuntimeError(f"{log} ends without the run's final return")
    return value, True


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m pixel_fans.bench.sac_reference",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="HalfCheetah-v5", help="gymnasium id with Box spaces")
    parser.add_argument("--steps", type=int, default=20_000, help="env steps after the random ones")
    parser.add_argument("--random-steps", type=int, default=1_000,
                        help="uniform random actions first (a whole number of episodes)")
    parser.add_argument("--episode-length", type=int, default=1_000,
                        help="the env's episode length (HalfCheetah-v5: 1,000)")
    parser.add_argument("--seeds", type=int, default=2, help="seeds per implementation")
    parser.add_argument("--eval-episodes", type=int, default=5, help="final evaluation size")
    parser.add_argument("--workers", type=int, default=2, help="runs at a time")
    parser.add_argument("--out", default="runs/sac_reference", help="folder of runs and logs")
    parser.add_argument("--reference-seed", type=int, default=None,
                        help=argparse.SUPPRESS)  # internal: one SB3 run, printed as JSON
    args = parser.parse_args()
    if args.reference_seed is not None:
        value = reference_run(args.env, args.steps, args.random_steps, args.reference_seed,
                              args.eval_episodes)
        print(json.dumps({"final_return": value}), flush=True)
        return

    if args.random_steps < args.episode_length or args.random_steps % args.episode_length:
        raise SystemExit(f"--random-steps {args.random_steps} must be a positive multiple of "
                         f"the episode length {args.episode_length}")
    try:
        sb3_version = importlib.metadata.version("stable-baselines3")
    except importlib.metadata.PackageNotFoundError:
        raise SystemExit("Stable-Baselines3 is not installed: pip install -e '.[reference]'"
                         ) from None
    jobs = [(impl, seed) for seed in range(args.seeds) for impl in IMPLEMENTATIONS]
    results, timing = run_jobs(jobs, lambda job: train(job, args), args.workers, args.out)
    print(f"{args.env}: {args.random_steps} random + {args.steps} learning env steps, "
          f"{args.seeds} seeds, final return over {args.eval_episodes} deterministic episodes; "
          f"{timing}")
    print(f"{'SAC':24} {'final return':>13} {'± std':>8}  per seed")
    labels = {"pixel_fans": "pixel_fans", "sb3": f"Stable-Baselines3 {sb3_version}"}
    for impl in IMPLEMENTATIONS:
        values = [results[(impl, s)] for s in range(args.seeds)]
        spread = statistics.stdev(values) if len(values) > 1 else 0.0
        shown = " ".join(f"{v:.0f}" for v in values)
        print(f"{labels[impl]:24} {statistics.mean(values):13.0f} {spread:8.0f}  {shown}")
    summary = {"env": args.env, "steps": args.steps, "random_steps": args.random_steps,
               "sb3_version": sb3_version,
               "results": {f"{impl}-{s}": v for (impl, s), v in results.items()}}
    (Path(args.out) / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")


if __name__ == "__main__":
    main()
