"""SAC on real gymnasium Pendulum-v1 transitions: the update, α's tuning, checkpoints, learning."""

from __future__ import annotations

import io
from collections.abc import Callable, Iterator

import gymnasium as gym
import numpy as np
import pytest
import torch

from pixel_fans.agent import SAC, ReplayBuffer, SACBatch, SACConfig

KEYS = {"sac/critic_loss", "sac/actor_loss", "sac/alpha_loss", "sac/alpha", "sac/entropy",
        "sac/q", "sac/q_target", "sac/critic_grad_norm"}


@pytest.fixture(autouse=True)
def one_thread() -> Iterator[None]:
    """Small matmuls on 2 shared cores run several times faster on one thread."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def collect(env: gym.Env, buffer: ReplayBuffer, steps: int, rng: np.random.Generator,
            policy: Callable[[np.ndarray], np.ndarray] | None = None,
            on_step: Callable[[], None] | None = None) -> None:
    """Step `env` as the trainer does, storing into `buffer`; actions in [-1, 1] scaled by 2."""
    obs, _ = env.reset(seed=int(rng.integers(1 << 31)))
    first = True
    for _ in range(steps):
        action = rng.uniform(-1, 1, 1).astype(np.float32) if policy is None else policy(obs)
        next_obs, reward, terminated, truncated, _ = env.step(2.0 * action)
        buffer.add(obs, action, float(reward), is_first=first, terminated=terminated,
                   truncated=truncated)
        first, obs = False, next_obs
        if terminated or truncated:
            buffer.add_final(obs)
            obs, _ = env.reset()
            first = True
        if on_step is not None:
            on_step()


def to_batch(sample: dict[str, np.ndarray]) -> SACBatch:
    return SACBatch(sample["obs"], sample["action"], sample["reward"], sample["next_obs"],
                    sample["terminated"])


@pytest.fixture(scope="module")
def pendulum_batch() -> SACBatch:
    """256 random-policy transitions of the real Pendulum-v1."""
    buffer = ReplayBuffer((3,), 1, 0, capacity=2000)
    collect(gym.make("Pendulum-v1"), buffer, 600, np.random.default_rng(0))
    return to_batch(buffer.sample_transitions(256, np.random.default_rng(1)))


def params(module: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in module.parameters()]


def test_update_moves_every_network_and_polyak_averages_the_target(pendulum_batch) -> None:
    sac = SAC(3, 1, SACConfig(), "cpu", seed=0)
    actor, critic, target = params(sac.actor), params(sac.critic), params(sac.critic_target)
    assert all(torch.equal(c, t) for c, t in zip(critic, target, strict=True))
    metrics = sac.update(pendulum_batch)
    assert set(metrics) == KEYS and all(np.isfinite(v) for v in metrics.values())
    assert all(not torch.equal(a, b) for a, b in zip(actor, params(sac.actor), strict=True))
    assert all(not torch.equal(a, b) for a, b in zip(critic, params(sac.critic), strict=True))
    for old, new_target, new_critic in zip(target, sac.critic_target.parameters(),
                                           sac.critic.parameters(), strict=True):
        torch.testing.assert_close(new_target, old + 0.005 * (new_critic - old))
    assert sac.updates == 1 and not any(p.requires_grad for p in sac.critic_target.parameters())


@pytest.mark.parametrize("clip", [0.0, 0.5])
def test_critic_grad_clip_bounds_the_critic_step(pendulum_batch, clip) -> None:
    """Adam's first moment after one step is (1 − β1) g: its norm shows the gradient it got."""
    sac = SAC(3, 1, SACConfig(critic_grad_clip=clip), "cpu", seed=0)
    norm = sac.update(pendulum_batch)["sac/critic_grad_norm"]
    assert norm > 0.5  # the clip below is active
    moments = [sac.critic_optim.state[p]["exp_avg"] for p in sac.critic.parameters()]
    seen = float(torch.nn.utils.get_total_norm(moments)) / 0.1
    assert seen == pytest.approx(norm if clip == 0 else clip, rel=1e-4)


@pytest.mark.parametrize("target_entropy", [None, 5.0])
def test_alpha_moves_towards_the_target_entropy(pendulum_batch, target_entropy) -> None:
    """Above the target entropy α shrinks; below it (5 nats is out of reach in 1-D) α grows."""
    sac = SAC(3, 1, SACConfig(target_entropy=target_entropy), "cpu", seed=0)
    entropies = [sac.update(pendulum_batch)["sac/entropy"] for _ in range(20)]
    goal = -1.0 if target_entropy is None else target_entropy
    above = np.mean(entropies) > goal
    assert (sac.alpha < 1.0) == above and sac.alpha != 1.0


def test_fixed_alpha_stays(pendulum_batch) -> None:
    sac = SAC(3, 1, SACConfig(autotune_alpha=False, init_alpha=0.2), "cpu")
    for _ in range(3):
        metrics = sac.update(pendulum_batch)
    assert metrics["sac/alpha"] == pytest.approx(0.2) and sac.alpha == pytest.approx(0.2)


def test_act_bounds_and_modes(pendulum_batch) -> None:
    sac = SAC(3, 1, SACConfig(), "cpu", seed=3)
    inputs = torch.as_tensor(pendulum_batch.inputs)
    sampled = sac.act(inputs, deterministic=False)
    assert sampled.shape == (256, 1) and sampled.abs().max() <= 1.0
    assert torch.equal(sac.act(inputs, deterministic=True), sac.act(inputs, deterministic=True))
    assert not torch.equal(sampled, sac.act(inputs, deterministic=False))
    with pytest.raises(ValueError, match=r"expected \(B, 3\)"):
        sac.act(inputs[0])


def test_state_dict_round_trip_continues_identically(pendulum_batch) -> None:
    sac = SAC(3, 1, SACConfig(), "cpu", seed=0)
    for _ in range(3):
        sac.update(pendulum_batch)
    data = io.BytesIO()
    torch.save(sac.state_dict(), data)
    data.seek(0)
    restored = SAC(3, 1, SACConfig(), "cpu", seed=99)
    restored.load_state_dict(torch.load(data, weights_only=True))
    assert restored.alpha == sac.alpha and restored.updates == 3
    inputs = torch.as_tensor(pendulum_batch.inputs)
    assert torch.equal(sac.act(inputs), restored.act(inputs))  # same action RNG state
    assert sac.update(pendulum_batch) == restored.update(pendulum_batch)  # optimisers restored
    for a, b in zip(sac.critic_target.parameters(), restored.critic_target.parameters(),
                    strict=True):
        assert torch.equal(a, b)


def test_same_seed_same_agent(pendulum_batch) -> None:
    one, two = SAC(3, 1, seed=4), SAC(3, 1, seed=4)
    assert one.update(pendulum_batch) == two.update(pendulum_batch)


def mean_return(policy: Callable[[np.ndarray], np.ndarray], episodes: int = 5) -> float:
    env = gym.make("Pendulum-v1")
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=1000 + episode)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(2.0 * policy(obs))
            total, done = total + float(reward), terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


def learn_pendulum(config: SACConfig, steps: int, warmup: int = 500) -> tuple[float, float]:
    """Mean return of a random policy and of SAC after `steps` env steps (one update each)."""
    rng = np.random.default_rng(0)
    random_return = mean_return(lambda obs: rng.uniform(-1, 1, 1))
    sac = SAC(3, 1, config, "cpu", seed=0)
    buffer = ReplayBuffer((3,), 1, 0, capacity=steps + steps // 200 + 1)
    collect(gym.make("Pendulum-v1"), buffer, warmup, rng)

    def update() -> None:
        sac.update(to_batch(buffer.sample_transitions(config.batch_size, rng)))

    def policy(obs: np.ndarray) -> np.ndarray:
        return sac.act(obs[None])[0].numpy()

    collect(gym.make("Pendulum-v1"), buffer, steps - warmup, rng, policy, update)
    return random_return, mean_return(lambda obs: sac.act(obs[None], deterministic=True)[0].numpy())


def test_learns_pendulum_quickly() -> None:
    """A narrow, faster-learning SAC (64 units, batch 128, lr 1e-3): ~30 s on one busy core."""
    config = SACConfig(hidden_dim=64, batch_size=128, actor_lr=1e-3, critic_lr=1e-3,
                       alpha_lr=1e-3)
    random_return, learned = learn_pendulum(config, steps=4000)
    assert learned > random_return + 400, (random_return, learned)


@pytest.mark.slow
def test_learns_pendulum_with_the_papers_config() -> None:
    """D.4.2's SAC (2 × 256, lr 3e-4, batch 256) on 6000 steps: 3–4 minutes on 2 busy cores."""
    random_return, learned = learn_pendulum(SACConfig(), steps=6000)
    assert learned > random_return + 400, (random_return, learned)
