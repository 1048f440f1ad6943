"""`python -m pixel_fans.bench.model`: the pixel FN-VAE on Sawyer-Peg frames, on the CPU.

Collects random-policy episodes of Sawyer-Peg pixels, trains the FN-VAE alone for a fixed number
of updates and prints three figures the README records (issue 3, "Done when"):

1. reconstruction PSNR of the newest frame on held-out episodes (pixels in [0, 1]), before and
   after training, so the figure has its own untrained anchor;
2. the Pearson correlation, per goal coordinate, of the inferred θ^r (filtered posterior mean at
   an episode's last step, best latent dimension by |r|) with the true goal over episodes;
3. the forward+backward time of one batch (32 sequences × 10 steps): eager fp32, bf16 autocast
   (with --bf16: emulated and far slower on CPUs without avx512_bf16 / AMX),
   and torch.compile (fp32 and bf16) where it compiles.

Every figure comes from the real env, renderer and model; `--seed` fixes collection, the model's
initialisation, batch sampling and the timing batch.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import queue as queue_module
import statistics
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
import torch

from pixel_fans.agent.replay import ReplayBuffer
from pixel_fans.envs import make_env
from pixel_fans.envs.spec import EnvSpec
from pixel_fans.model import FNVAE, FNVAEConfig
from pixel_fans.model.objective import fnvae_loss
from pixel_fans.model.training import ModelUpdater, to_model_batch
from pixel_fans.run.evaluation import to_env_action

Batch = dict[str, torch.Tensor]


@dataclass
class Episodes:
    """Random-policy episodes, E of them, each T steps (o_t before a_t; the final o_T dropped)."""

    obs: np.ndarray
    """`(E, T, k, H, W, 3)` uint8 stacked frames, newest frame last."""
    action: np.ndarray
    """`(E, T, m)` float32 actions in [-1, 1]."""
    reward: np.ndarray
    """`(E, T)` float32 rewards."""
    goal: np.ndarray
    """`(E, n)` float32 true θ^r (the goal) of each episode."""
    goal_names: tuple[str, ...]


def collect(task: str, episodes: int, image_size: int, frame_stack: int, seed: int,
            replay: ReplayBuffer | None = None) -> tuple[Episodes, EnvSpec]:
    """Run `episodes` random-policy episodes; also write them into `replay` when given."""
    env, spec = make_env(task, pixels=True, image_size=image_size, frame_stack=frame_stack,
                         seed=seed)
    rng = np.random.default_rng(seed)
    names = spec.theta_r_names
    obs_all, act_all, rew_all, goals = [], [], [], []
    try:
        for _ in range(episodes):
            obs, info = env.reset()
            goal = np.array([info["theta"][name] for name in names], np.float32)
            goals.append(goal)
            rows: list[tuple[np.ndarray, np.ndarray, float]] = []
            done, first = False, True
            while not done:
                action = rng.uniform(-1.0, 1.0, spec.action_dim).astype(np.float32)
                next_obs, reward, terminated, truncated, _ = env.step(
                    to_env_action(action, env.action_space))
                rows.append((obs, action, float(reward)))
                if replay is not None:
                    replay.add(obs, action, float(reward), is_first=first,
                               terminated=terminated, truncated=truncated, change_point=first,
                               theta_true=goal)
                done, first, obs = terminated or truncated, False, next_obs
            if replay is not None:
                replay.add_final(obs, theta_true=goal)
            obs_all.append(np.stack([r[0] for r in rows]))
            act_all.append(np.stack([r[1] for r in rows]))
            rew_all.append(np.array([r[2] for r in rows], np.float32))
    finally:
        env.close()
    data = Episodes(np.stack(obs_all), np.stack(act_all), np.stack(rew_all),
                    np.asarray(goals, np.float32), tuple(names))
    return data, spec


def episode_batch(data: Episodes, index: np.ndarray | slice) -> Batch:
    """Whole episodes as one FN-VAE batch: `is_first` and `change_point` at step 0 only."""
    obs = torch.as_tensor(data.obs[index])
    is_first = torch.zeros(obs.shape[:2], dtype=torch.bool)
    is_first[:, 0] = True
    return {"obs": obs, "action": torch.as_tensor(data.action[index]),
            "reward": torch.as_tensor(data.reward[index]), "is_first": is_first,
            "change_point": is_first.clone()}


@torch.no_grad()
def reconstruction_psnr(model: FNVAE, batch: Mapping[str, torch.Tensor],
                        chunk: int = 4) -> float:
    """PSNR (dB, pixels in [0, 1]) of p_α1's newest decoded frame from the posterior mean state,
    binary masks, eval mode; episodes of `batch` go `chunk` at a time to bound memory."""
    model.eval()
    masks = {key: model.masks.binary(key) for key in model.masks.specs}
    errors, count = 0.0, 0
    for start in range(0, batch["obs"].shape[0], chunk):
        part = {key: value[start:start + chunk] for key, value in batch.items()}
        out, _ = model.observe(part)
        frames = model.decode(out.states.mean, masks)[:, :, -1] + 0.5
        target = part["obs"][:, :, -1].float() / 255.0
        errors += float(((frames.clamp(0.0, 1.0) - target) ** 2).sum())
        count += target.numel()
    mse = errors / count
    return 10.0 * float(np.log10(1.0 / max(mse, 1e-12)))


@torch.no_grad()
def inferred_theta_r(model: FNVAE, batch: Mapping[str, torch.Tensor], chunk: int = 4
                     ) -> np.ndarray:
    """`(E, q)` filtered posterior mean of θ^r at each episode's last step (eval mode)."""
    model.eval()
    rows = []
    for start in range(0, batch["obs"].shape[0], chunk):
        part = {key: value[start:start + chunk] for key, value in batch.items()}
        out, _ = model.observe(part)
        rows.append(out.factors.theta_r_mean[:, -1].float().cpu().numpy())
    return np.concatenate(rows)


def best_correlations(inferred: np.ndarray, truth: np.ndarray) -> list[tuple[float, int]]:
    """Per true coordinate (columns of `truth` `(E, n)`): the Pearson r of the latent dimension
    of `inferred` `(E, q)` with the largest |r|, and that dimension; (NaN, -1) where the truth or
    every latent dimension is constant."""
    result = []
    for j in range(truth.shape[1]):
        best, best_dim = float("nan"), -1
        for i in range(inferred.shape[1]):
            x, y = inferred[:, i], truth[:, j]
            if x.std() < 1e-9 or y.std() < 1e-9:
                continue
            r = float(np.corrcoef(x, y)[0, 1])
            if best_dim < 0 or abs(r) > abs(best):
                best, best_dim = r, i
        result.append((best, best_dim))
    return result


def train(model: FNVAE, replay: ReplayBuffer, updates: int, batch_size: int, length: int,
          rng: np.random.Generator) -> list[float]:
    """`updates` Adam steps on replay windows (Alg. A1's model update); returns the totals."""
    model.fit_normalization(to_model_batch(replay.sample_sequences(64, length, rng),
                                           torch.device("cpu")))
    updater = ModelUpdater(model)
    totals = []
    for step in range(updates):
        model.anneal(step)
        batch = to_model_batch(replay.sample_sequences(batch_size, length, rng),
                               torch.device("cpu"))
        values = updater.update(batch)
        totals.append(values.get("loss/total", float("nan")))
    return totals


def _fwd_bwd(loss_fn: Callable[[Batch], torch.Tensor], model: FNVAE, batch: Batch,
             bf16: bool) -> None:
    model.zero_grad(set_to_none=True)
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        total = loss_fn(batch)
    total.backward()


def time_fwd_bwd(model: FNVAE, batch: Batch, bf16: bool, compiled: bool, warmup: int,
                 iters: int) -> tuple[float, float]:
    """Median seconds of one forward+backward of `fnvae_loss(model, batch).total`, and the
    seconds the first (warm-up / compile) call took. Raises what torch.compile raises when it
    fails."""
    model.train()

    def loss_fn(b: Batch) -> torch.Tensor:
        return fnvae_loss(model, b).total

    fn: Callable[[Batch], torch.Tensor] = torch.compile(loss_fn) if compiled else loss_fn
    start = time.perf_counter()
    _fwd_bwd(fn, model, batch, bf16)
    first = time.perf_counter() - start
    for _ in range(max(warmup - 1, 0)):
        _fwd_bwd(fn, model, batch, bf16)
    times = []
    for _ in range(iters):
        start = time.perf_counter()
        _fwd_bwd(fn, model, batch, bf16)
        times.append(time.perf_counter() - start)
    model.zero_grad(set_to_none=True)
    return statistics.median(times), first


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m pixel_fans.bench.model", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="sawyer_peg")
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--frame-stack", type=int, default=4)
    parser.add_argument("--episodes", type=int, default=20, help="training episodes")
    parser.add_argument("--heldout", type=int, default=6, help="held-out episodes")
    parser.add_argument("--updates", type=int, default=30, help="model updates")
    parser.add_argument("--batch", type=int, default=8, help="sequences per training update")
    parser.add_argument("--length", type=int, default=10, help="steps per training sequence")
    parser.add_argument("--time-batch", type=int, default=32, help="sequences per timed batch")
    parser.add_argument("--time-iters", type=int, default=2, help="timed iterations per mode")
    parser.add_argument("--no-compile", action="store_true", help="skip the torch.compile rows")
    parser.add_argument("--bf16", action="store_true",
                        help="also time bf16 autocast (emulated, far slower, on CPUs without "
                             "avx512_bf16/AMX such as this project's 2-core machine)")
    parser.add_argument("--compile-timeout", type=float, default=45.0,
                        help="seconds allowed per torch.compile row (compile + timing)")
    parser.add_argument("--tiny", action="store_true", help="FNVAEConfig.tiny() (smoke runs)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    run(args)


def run(args: argparse.Namespace) -> dict[str, object]:
    """The whole benchmark; prints the report and returns its figures (for the test)."""
    begin = time.perf_counter()
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    probe, spec = make_env(args.task, pixels=True, image_size=args.image_size,
                           frame_stack=args.frame_stack, seed=args.seed)
    probe.close()
    replay = ReplayBuffer.for_spec(spec, capacity=args.episodes * (spec.episode_length + 1))
    train_data, _ = collect(args.task, args.episodes, args.image_size, args.frame_stack,
                            args.seed, replay)
    held, _ = collect(args.task, args.heldout, args.image_size, args.frame_stack,
                      args.seed + 10_000)
    collected = time.perf_counter() - begin
    config = FNVAEConfig.tiny() if args.tiny else FNVAEConfig()
    model = FNVAE(spec, config)
    held_batch, train_batch = episode_batch(held, slice(None)), episode_batch(train_data,
                                                                              slice(None))
    psnr_before = reconstruction_psnr(model, held_batch)
    start = time.perf_counter()
    totals = train(model, replay, args.updates, args.batch, args.length, rng)
    train_s = time.perf_counter() - start
    psnr_after = reconstruction_psnr(model, held_batch)
    corr_held = best_correlations(inferred_theta_r(model, held_batch), held.goal)
    corr_train = best_correlations(inferred_theta_r(model, train_batch), train_data.goal)

    print(f"pixel_fans.bench.model  task={args.task} {args.image_size}px k={args.frame_stack} "
          f"seed={args.seed} config={'tiny' if args.tiny else 'D.4'}")
    print(f"data: {args.episodes} train + {args.heldout} held-out random episodes of "
          f"{spec.episode_length} steps (collected in {collected:.1f} s); reward mean "
          f"{train_data.reward.mean():.3f}, nonzero {np.mean(train_data.reward != 0):.1%}")
    print(f"model: {sum(p.numel() for p in model.parameters()):,} params; {args.updates} updates "
          f"of {args.batch}x{args.length} in {train_s:.1f} s; loss/total "
          f"{totals[0]:.1f} -> {totals[-1]:.1f}" if totals else "model: no updates")
    print(f"(1) PSNR newest frame, held-out, pixels in [0,1]: before {psnr_before:.2f} dB, "
          f"after {psnr_after:.2f} dB")
    print("(2) Pearson r, inferred theta_r (last-step filtered mean, best dim) vs true goal:")
    for name, (r_h, d_h), (r_t, d_t) in zip(held.goal_names, corr_held, corr_train, strict=True):
        print(f"    {name:<8} held-out n={args.heldout}: r={r_h:+.3f} (dim {d_h})   "
              f"train n={args.episodes}: r={r_t:+.3f} (dim {d_t})"
              + ("   [true value constant]" if held.goal[:, held.goal_names.index(name)].std()
                 < 1e-9 else ""))
    timings = time_modes(model, train_data, args)
    print(f"total benchmark time {time.perf_counter() - begin:.1f} s")
    return {"psnr_before": psnr_before, "psnr_after": psnr_after, "corr_held": corr_held,
            "corr_train": corr_train, "timings": timings, "losses": totals}


def time_modes(model: FNVAE, data: Episodes, args: argparse.Namespace) -> dict[str, float]:
    """(3): forward+backward per batch in each mode; prints one line per mode."""
    gen = np.random.default_rng(args.seed + 1)
    e, t = data.obs.shape[:2]
    length = min(args.length, t)
    ep = gen.integers(0, e, args.time_batch)
    st = gen.integers(0, t - length + 1, args.time_batch)
    idx = st[:, None] + np.arange(length)[None]
    batch = {"obs": torch.as_tensor(data.obs[ep[:, None], idx]),
             "action": torch.as_tensor(data.action[ep[:, None], idx]),
             "reward": torch.as_tensor(data.reward[ep[:, None], idx]),
             "is_first": torch.as_tensor(idx == 0), "change_point": torch.as_tensor(idx == 0)}
    load = os.getloadavg()
    print(f"(3) forward+backward per batch of {args.time_batch}x{length} on the CPU "
          f"(torch threads {torch.get_num_threads()}, loadavg {load[0]:.2f} {load[1]:.2f} "
          f"{load[2]:.2f}; median of {args.time_iters} after warm-up):")
    timings: dict[str, float] = {}
    modes = [("eager fp32", False, False)] + ([("eager bf16 autocast", True, False)]
                                              if args.bf16 else [])
    if not args.no_compile:
        modes += [("compile fp32", False, True)]
        modes += [("compile bf16 autocast", True, True)] if args.bf16 else []
    for name, bf16, compiled in modes:
        outcome = (
            _timed_in_child(model, batch, bf16, compiled, args.time_iters, args.compile_timeout)
            if compiled
            else time_fwd_bwd(model, batch, bf16, compiled, warmup=1, iters=args.time_iters)
        )
        if isinstance(outcome, str):
            print(f"    {name:<22} failed: {outcome}")
            continue
        median, first = outcome
        timings[name] = median
        print(f"    {name:<22} {median * 1000:9.1f} ms  (first call {first:.1f} s)")
    return timings


def _timing_child(model: FNVAE, batch: Batch, bf16: bool, compiled: bool, iters: int,
                  queue: mp.Queue) -> None:
    try:
        queue.put(time_fwd_bwd(model, batch, bf16, compiled, warmup=1, iters=iters))
    except Exception as err:  # any compile / autocast failure is reported, not fatal
        text = str(err).strip()
        queue.put(f"{type(err).__name__}: {text.splitlines()[0][:160] if text else ''}")


def _timed_in_child(model: FNVAE, batch: Batch, bf16: bool, compiled: bool, iters: int,
                    limit: float) -> tuple[float, float] | str:
    """Run `time_fwd_bwd` in a spawned child so that a compile that outruns `limit` seconds can
    be stopped (torch.compile cannot be interrupted in-process). Spawned, not forked: a forked
    child deadlocks in its first OpenMP region once the parent has used torch's thread pool."""
    ctx = mp.get_context("spawn")
    queue: mp.Queue = ctx.Queue()
    child = ctx.Process(target=_timing_child, args=(model, batch, bf16, compiled, iters, queue))
    try:
        child.start()
    except Exception as err:  # e.g. the model does not pickle: report it, time the rest
        return f"could not start the timing process: {type(err).__name__}: {err}"[:200]
    try:
        return queue.get(timeout=limit)
    except queue_module.Empty:
        return f"did not finish within --compile-timeout {limit:.0f} s (compile + timing)"
    finally:
        if child.is_alive():
            child.terminate()
        child.join()


if __name__ == "__main__":
    main()
