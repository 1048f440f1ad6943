"""Soft actor-critic (Haarnoja et al. 2018, "SAC: algorithms and applications") on a vector input.

The agent sees one vector per step and nothing else: FANS-RL feeds concat(s^min, θ^min), the SAC
baseline the observation features, the Oracle the observation and the true θ. Actions are in
[-1, 1] (a tanh-squashed Gaussian); the trainer rescales them to the env's bounds.

What D.4.2 fixes: 2 hidden layers of 256 for the actor and each critic, lr 3e-4, batch 256 (the
buffer of 50,000 is `replay.py`'s). The rest is the paper's SAC: twin Q critics whose smaller value
is used, Polyak-averaged target critics (τ = 0.005), γ = 0.99, and automatic entropy tuning
towards a target entropy of −|A|. D.4.2's "standard Gaussian to initialize the parameters of
policy networks" is read as the Gaussian policy: N(0, 1) weights on 256-wide layers would
saturate the tanh, so layers keep PyTorch's default initialisation.

Randomness: parameters are initialised from `seed` (on the CPU, so every device starts equal) and
every sampled action draws from the agent's own `torch.Generator`, saved in `state_dict()`, so a
resumed run draws the same actions as one that never stopped (on the same device).
"""

from __future__ import annotations

import copy
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

STATE_VERSION = 1


@dataclass(frozen=True)
class SACConfig:
    """Hyper-parameters of SAC (defaults: appendix D.4.2 and Haarnoja et al. 2018)."""

    hidden_dim: int = 256
    """Units in each hidden layer of the actor and of each critic (D.4.2: 256)."""
    hidden_layers: int = 2
    """Hidden layers of the actor and of each critic (D.4.2: 2)."""
    actor_lr: float = 3e-4
    """Adam learning rate of the actor (D.4.2: 3e-4)."""
    critic_lr: float = 3e-4
    """Adam learning rate of the twin critics (D.4.2: 3e-4)."""
    alpha_lr: float = 3e-4
    """Adam learning rate of log α, the entropy temperature."""
    batch_size: int = 256
    """Transitions per update, sampled by the trainer (D.4.2: 256)."""
    gamma: float = 0.99
    """Discount factor."""
    tau: float = 0.005
    """Polyak step of the target critics: target ← (1 − τ) target + τ critic, each update."""
    init_alpha: float = 1.0
    """Entropy temperature α at the start."""
    autotune_alpha: bool = True
    """Learn α so that the policy's entropy tracks `target_entropy` (else α stays fixed)."""
    target_entropy: float | None = None
    """Entropy α is tuned towards; None means −|A| (minus the action dimension)."""
    log_std_min: float = -5.0
    """Smallest log standard deviation of the Gaussian before the tanh."""
    log_std_max: float = 2.0
    """Largest log standard deviation of the Gaussian before the tanh."""
    critic_grad_clip: float = 0.0
    """Clip each critic step to this global gradient norm (0: unclipped, the paper's SAC); 10
    held a FANS-RL critic that diverged unclipped (docs/learning_check.md)."""


@dataclass(frozen=True)
class SACBatch:
    """Transitions for one update; tensors or arrays, moved to the agent's device in `update`."""

    inputs: torch.Tensor | np.ndarray
    """`(B, input_dim)` agent inputs at o_t."""
    action: torch.Tensor | np.ndarray
    """`(B, action_dim)` actions in [-1, 1] (as `act` returned them, before rescaling)."""
    reward: torch.Tensor | np.ndarray
    """`(B,)` rewards."""
    next_inputs: torch.Tensor | np.ndarray
    """`(B, input_dim)` agent inputs at o_{t+1}."""
    terminated: torch.Tensor | np.ndarray
    """`(B,)` 1 where the step truly terminated (no bootstrap), 0 otherwise (truncation too)."""


def mlp(in_dim: int, out_dim: int, hidden_dim: int, hidden_layers: int) -> nn.Sequential:
    """`hidden_layers` ReLU layers of `hidden_dim` units, then a linear output."""
    layers: list[nn.Module] = []
    for i in range(hidden_layers):
        layers += [nn.Linear(in_dim if i == 0 else hidden_dim, hidden_dim), nn.ReLU()]
    layers.append(nn.Linear(hidden_dim if hidden_layers else in_dim, out_dim))
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """Tanh-squashed Gaussian policy π(a | x)."""

    def __init__(self, input_dim: int, action_dim: int, config: SACConfig) -> None:
        super().__init__()
        self.net = mlp(input_dim, 2 * action_dim, config.hidden_dim, config.hidden_layers)
        self.log_std_min, self.log_std_max = config.log_std_min, config.log_std_max

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and log std `(B, m)` of the Gaussian before the tanh."""
        mean, raw = self.net(x).chunk(2, dim=-1)
        span = self.log_std_max - self.log_std_min
        return mean, self.log_std_min + 0.5 * span * (torch.tanh(raw) + 1.0)

    def sample(
        self, x: torch.Tensor, generator: torch.Generator
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """A reparameterised action `(B, m)` in (-1, 1) and its log-probability `(B,)`."""
        mean, log_std = self(x)
        noise = torch.randn(mean.shape, generator=generator, device=mean.device, dtype=mean.dtype)
        u = mean + log_std.exp() * noise
        log_prob = (-0.5 * noise.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        # log |d tanh(u)/du| = 2 (log 2 − u − softplus(−2u)), stable for large |u|.
        log_prob = log_prob - (2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))).sum(-1)
        return torch.tanh(u), log_prob


class TwinQ(nn.Module):
    """Two independent critics Q_1, Q_2(x, a); the smaller value fights over-estimation."""

    def __init__(self, input_dim: int, action_dim: int, config: SACConfig) -> None:
        super().__init__()
        self.q1 = mlp(input_dim + action_dim, 1, config.hidden_dim, config.hidden_layers)
        self.q2 = mlp(input_dim + action_dim, 1, config.hidden_dim, config.hidden_layers)

    def forward(self, x: torch.Tensor, a: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Q_1 and Q_2, each `(B,)`."""
        xa = torch.cat([x, a], dim=-1)
        return self.q1(xa).squeeze(-1), self.q2(xa).squeeze(-1)


class SAC:
    """The agent: actor, twin critics and their targets, log α, their optimisers and its RNG."""

    def __init__(
        self,
        input_dim: int,
        action_dim: int,
        config: SACConfig | None = None,
        device: str | torch.device = "cpu",
        *,
        seed: int = 0,
    ) -> None:
        self.config = config = config or SACConfig()
        self.input_dim, self.action_dim = input_dim, action_dim
        self.device = torch.device(device)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.actor = Actor(input_dim, action_dim, config).to(self.device)
            self.critic = TwinQ(input_dim, action_dim, config).to(self.device)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.log_alpha = torch.tensor(math.log(config.init_alpha), device=self.device,
                                      requires_grad=config.autotune_alpha)
        self.target_entropy = (float(-action_dim) if config.target_entropy is None
                               else config.target_entropy)
        # fused: one kernel over every tensor instead of a Python loop over them
        self.actor_optim = torch.optim.Adam(self.actor.parameters(), lr=config.actor_lr,
                                            fused=True)
        self.critic_optim = torch.optim.Adam(self.critic.parameters(), lr=config.critic_lr,
                                             fused=True)
        self.alpha_optim = torch.optim.Adam([self.log_alpha], lr=config.alpha_lr, fused=True)
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(seed)
        self.updates = 0
        self.skipped_in_row = 0
        self.skipped_total = 0

    def __repr__(self) -> str:
        def count(module: nn.Module) -> int:
            return sum(p.numel() for p in module.parameters())

        return (f"SAC(input_dim={self.input_dim}, action_dim={self.action_dim}, "
                f"actor={count(self.actor):,} params, critics={count(self.critic):,} params, "
                f"device={self.device})")

    @property
    def alpha(self) -> float:
        """The current entropy temperature α."""
        return float(self.log_alpha.detach().exp())

    def _tensor(self, value: torch.Tensor | np.ndarray, shape: tuple[int, ...], name: str
                ) -> torch.Tensor:
        tensor = torch.as_tensor(value, dtype=torch.float32, device=self.device)
        if tensor.shape != shape:
            raise ValueError(f"{name} has shape {tuple(tensor.shape)}, expected {shape}")
        return tensor

    @torch.no_grad()
    def act(self, inputs: torch.Tensor | np.ndarray, deterministic: bool = False) -> torch.Tensor:
        """Actions `(B, action_dim)` in [-1, 1] for inputs `(B, input_dim)`, on the agent's device.

        deterministic: tanh of the Gaussian's mean (evaluation); otherwise a sample.
        """
        x = torch.as_tensor(inputs, dtype=torch.float32, device=self.device)
        if x.ndim != 2 or x.shape[1] != self.input_dim:
            raise ValueError(f"inputs have shape {tuple(x.shape)}, expected (B, {self.input_dim})")
        if deterministic:
            return torch.tanh(self.actor(x)[0])
        return self.actor.sample(x, self.generator)[0]

    def update(self, batch: SACBatch) -> dict[str, float]:
        """One gradient step of the critics, then the actor, then α; Polyak-update the targets.

        Returns `sac/critic_loss`, `sac/actor_loss`, `sac/alpha_loss`, `sac/alpha` (after the
        step), `sac/entropy` (−mean log π of the batch's sampled actions), `sac/q` (mean Q_1 of
        the batch's actions), `sac/q_target` (mean TD target) and `sac/critic_grad_norm` (the
        critics' global gradient norm before any clipping).
        """
        cfg = self.config
        x = self._tensor(batch.inputs, (len(batch.inputs), self.input_dim), "inputs")
        n = x.shape[0]
        action = self._tensor(batch.action, (n, self.action_dim), "action")
        reward = self._tensor(batch.reward, (n,), "reward")
        next_x = self._tensor(batch.next_inputs, (n, self.input_dim), "next_inputs")
        terminated = self._tensor(batch.terminated, (n,), "terminated")
        alpha = self.log_alpha.detach().exp()

        with torch.no_grad():
            next_action, next_log_prob = self.actor.sample(next_x, self.generator)
            next_q = torch.min(*self.critic_target(next_x, next_action))
            target = reward + cfg.gamma * (1.0 - terminated) * (next_q - alpha * next_log_prob)
        q1, q2 = self.critic(x, action)
        critic_loss = 0.5 * (F.mse_loss(q1, target) + F.mse_loss(q2, target))
        self.critic_optim.zero_grad(set_to_none=True)
        critic_loss.backward()
        critic_grad_norm = _grad_norm(self.critic)
        if not _finite(critic_loss, critic_grad_norm):
            return self._skip()
        if cfg.critic_grad_clip > 0:
            nn.utils.clip_grads_with_norm_(self.critic.parameters(), cfg.critic_grad_clip,
                                           critic_grad_norm)
        self.critic_optim.step()

        self.critic.requires_grad_(False)  # the actor's loss moves only the actor
        new_action, log_prob = self.actor.sample(x, self.generator)
        actor_loss = (alpha * log_prob - torch.min(*self.critic(x, new_action))).mean()
        self.actor_optim.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.critic.requires_grad_(True)
        if not _finite(actor_loss, _grad_norm(self.actor)):
            return self._skip()
        self.actor_optim.step()

        log_prob = log_prob.detach()
        alpha_loss = -(self.log_alpha * (log_prob + self.target_entropy)).mean()
        if cfg.autotune_alpha:
            self.alpha_optim.zero_grad(set_to_none=True)
            alpha_loss.backward()
            self.alpha_optim.step()

        with torch.no_grad():
            for target_p, p in zip(self.critic_target.parameters(), self.critic.parameters(),
                                   strict=True):
                target_p.lerp_(p, cfg.tau)
        self.updates += 1
        self.skipped_in_row = 0
        values = torch.stack([critic_loss.detach(), actor_loss.detach(), alpha_loss.detach(),
                              self.log_alpha.detach().exp(), -log_prob.mean(),
                              q1.detach().mean(), target.mean(),
                              critic_grad_norm]).tolist()  # one device sync
        names = ("critic_loss", "actor_loss", "alpha_loss", "alpha", "entropy", "q", "q_target",
                 "critic_grad_norm")
        return {f"sac/{name}": float(v) for name, v in zip(names, values, strict=True)}

    def _skip(self) -> dict[str, float]:
        """Drop a non-finite update (its gradients) and count it; the networks stay as they were
        (a critic step already taken in this update stays: it was finite)."""
        self.critic_optim.zero_grad(set_to_none=True)
        self.actor_optim.zero_grad(set_to_none=True)
        self.skipped_in_row += 1
        self.skipped_total += 1
        return {"sac/skipped_updates": float(self.skipped_total)}

    def state_dict(self) -> dict[str, Any]:
        """Networks, targets, log α, the three optimisers, the action RNG and the update count."""
        return {
            "version": STATE_VERSION,
            "input_dim": self.input_dim,
            "action_dim": self.action_dim,
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "actor_optim": self.actor_optim.state_dict(),
            "critic_optim": self.critic_optim.state_dict(),
            "alpha_optim": self.alpha_optim.state_dict(),
            "generator": self.generator.get_state(),
            "generator_device": self.device.type,
            "updates": self.updates,
            "skipped_total": self.skipped_total,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore `state_dict()` (load it with `torch.load(..., weights_only=True)`)."""
        if state.get("version") != STATE_VERSION:
            raise ValueError(f"SAC state version {state.get('version')}, expected {STATE_VERSION}")
        if (state["input_dim"], state["action_dim"]) != (self.input_dim, self.action_dim):
            raise ValueError(f"SAC state is for input/action dims {state['input_dim']}/"
                             f"{state['action_dim']}, this agent has {self.input_dim}/"
                             f"{self.action_dim}")
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.actor_optim.load_state_dict(state["actor_optim"])
        self.critic_optim.load_state_dict(state["critic_optim"])
        self.alpha_optim.load_state_dict(state["alpha_optim"])
        if state["generator_device"] == self.device.type:
            self.generator.set_state(state["generator"])
        else:
            warnings.warn(f"SAC's action RNG was saved on {state['generator_device']} and cannot "
                          f"be restored on {self.device.type}; it keeps its current state",
                          stacklevel=2)
        self.updates = int(state["updates"])
        self.skipped_total = int(state.get("skipped_total", 0))


def _grad_norm(module: nn.Module) -> torch.Tensor:
    """The global norm of the gradients on `module` (0 when it has none)."""
    return torch.nn.utils.get_total_norm([p.grad for p in module.parameters()
                                          if p.grad is not None])


def _finite(loss: torch.Tensor, grad_norm: torch.Tensor) -> bool:
    """Whether `loss` and the gradients behind `grad_norm` are all finite (one device sync)."""
    return bool(torch.isfinite(loss) & torch.isfinite(grad_norm))
