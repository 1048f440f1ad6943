"""Slow: on a linear-Gaussian factored process the FN-VAE finds θ and moves its masks to the truth.

The process (generated here, not an env): 4 state dims, 2 actions, s' = A s + B a + c θ^s + ε with a
sparse A, B and c (θ^s reaches s1 only), r = s1 + 0.5 a0 + θ^r + ε; θ^s = sin(0.5 i) and
θ^r = sin(0.2 i + 1) change across episodes i. Sequences span two episodes, so the CF dynamics
sees θ change. Run with `pytest -m slow tests/model/test_model_learning.py` (about 3 CPU minutes
on an idle 2-core machine).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pixel_fans.envs.spec import EnvSpec
from pixel_fans.model import FNVAE, FNVAEConfig
from pixel_fans.model.objective import fnvae_loss

D, M, H, EPISODES, PER_SEQ = 4, 2, 20, 240, 2
A = np.array([[0.9, 0, 0, 0], [0.3, 0.8, 0, 0], [0, 0, 0.9, 0], [0, 0, 0.4, 0.7]])
B = np.array([[0.5, 0], [0, 0], [0, 0.5], [0, 0]])
C = np.array([[0.0], [1.0], [0.0], [0.0]])
TRUE = {"s->s": A != 0, "a->s": B != 0, "theta_s->s": C != 0,
        "s->r": np.array([[0, 1, 0, 0]]) != 0, "a->r": np.array([[1, 0]]) != 0}


def _process(rng: np.random.Generator) -> dict[str, np.ndarray]:
    theta_s, theta_r = np.sin(0.5 * np.arange(EPISODES)), np.sin(0.2 * np.arange(EPISODES) + 1)
    obs = np.zeros((EPISODES, H, D), np.float32)
    act = rng.uniform(-1, 1, (EPISODES, H, M)).astype(np.float32)
    rew = np.zeros((EPISODES, H), np.float32)
    for i in range(EPISODES):
        s = rng.normal(0, 0.5, D)
        for t in range(H):
            obs[i, t] = s
            rew[i, t] = s[1] + 0.5 * act[i, t, 0] + theta_r[i] + rng.normal(0, 0.05)
            s = A @ s + B @ act[i, t] + C[:, 0] * theta_s[i] + rng.normal(0, 0.1, D)
    return {"obs": obs, "action": act, "reward": rew, "theta_s": theta_s, "theta_r": theta_r}


def _sequences(data: dict[str, np.ndarray], starts: np.ndarray) -> dict[str, torch.Tensor]:
    def cat(key: str) -> torch.Tensor:
        return torch.as_tensor(np.concatenate([data[key][starts + k] for k in range(PER_SEQ)], 1))
    first = torch.zeros(len(starts), PER_SEQ * H, dtype=torch.bool)
    first[:, ::H] = True
    return {"obs": cat("obs"), "action": cat("action"), "reward": cat("reward"),
            "is_first": first, "change_point": first.clone()}


def _f1(pred: np.ndarray, true: np.ndarray) -> float:
    tp, fp, fn = (pred & true).sum(), (pred & ~true).sum(), (~pred & true).sum()
    return float(2 * tp / max(2 * tp + fp + fn, 1))


@pytest.mark.slow
def test_linear_gaussian_process_theta_tracks_and_masks_move_to_the_truth() -> None:
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    data = _process(rng)
    spec = EnvSpec("linear", False, (D,), D, tuple(f"x{i}" for i in range(D)), M, -1.0, 1.0, H,
                   ("w",), ("g",), "across_episode", H)
    config = FNVAEConfig.tiny(inference_hidden=64, lstm_hidden=64, cf_dynamics_hidden=32,
                              dynamics_hidden=32, decoder_hidden=64, mask_anneal_steps=1000,
                              theta_s_dim=1, theta_r_dim=1)  # one of each, chosen here
    model = FNVAE(spec, config)
    everything = np.arange(EPISODES - PER_SEQ + 1)
    model.fit_normalization(_sequences(data, everything))
    optimizer = torch.optim.Adam(model.param_groups())  # type: ignore[arg-type]
    start = model.graph()
    for update in range(1000):
        model.anneal(update)
        loss = fnvae_loss(model, _sequences(data, rng.integers(0, len(everything), 32))).total
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip_norm)
        optimizer.step()
    model.eval()
    with torch.no_grad():
        factors = model.observe(_sequences(data, everything))[0].factors
    end_of_first = H - 1  # the first episode's posterior after seeing all of it
    r_s = np.corrcoef(factors.theta_s_mean[:, end_of_first, 0], data["theta_s"][everything])[0, 1]
    r_r = np.corrcoef(factors.theta_r_mean[:, end_of_first, 0], data["theta_r"][everything])[0, 1]
    assert abs(r_s) >= 0.9 and abs(r_r) >= 0.9, (r_s, r_r)  # θ did not collapse
    graph = model.graph()
    for name, truth in TRUE.items():  # the goal for the structure benchmark: F1 >= 0.9
        assert _f1(graph.masks[name].values > 0, truth) >= 0.9, (name, graph.masks[name].probs)
        assert _f1(start.masks[name].values > 0, truth) < 0.9  # the dense start was not there yet
    assert graph.s_min == ["s0", "s1"] and graph.theta_min == ["theta_s0", "theta_r0"]
