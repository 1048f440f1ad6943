"""`bench.structure` and its CI-test baseline: F1 on hand-made masks, the baseline on a linear
system whose graph is known, and the benchmark end to end with a tiny budget (real env, model)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pixel_fans.bench.ci_baseline import ci_baseline, f1_score
from pixel_fans.bench.structure import (
    SCORED_MASKS,
    collect,
    evaluate_model,
    main,
    sequences,
    train_model,
)


def test_f1_on_hand_made_masks() -> None:
    true = np.array([[1, 0, 1], [0, 1, 0]])
    assert f1_score(true, true) == 1.0
    assert f1_score(np.zeros_like(true), true) == 0.0
    assert f1_score(np.zeros((2, 2)), np.zeros((2, 2))) == 1.0
    # 2 true positives, 1 false positive, 1 false negative: 2·2 / (2·2 + 1 + 1)
    pred = np.array([[1, 1, 1], [0, 0, 0]])
    assert f1_score(pred, true) == pytest.approx(4 / 6)
    with pytest.raises(ValueError, match="shapes differ"):
        f1_score(np.zeros((2, 2)), true)


def _linear_system(seed: int) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray]:
    """s' = A s + B a + c θ_episode + noise, r = s1 + 0.5 a0 + noise; d=3, m=2, 60 x 30 steps."""
    rng = np.random.default_rng(seed)
    a_mat = np.array([[0.8, 0.0, 0.0], [0.5, 0.7, 0.0], [0.0, 0.0, 0.6]])
    b_mat = np.array([[0.6, 0.0], [0.0, 0.0], [0.0, 0.7]])
    c_vec = np.array([0.0, 0.0, 0.8])
    n, h = 60, 30
    theta = np.sin(0.5 * np.arange(n))
    obs, act = np.zeros((n, h, 3)), rng.uniform(-1, 1, (n, h, 2))
    reward = np.zeros((n, h))
    for i in range(n):
        s = rng.normal(0, 0.5, 3)
        for t in range(h):
            obs[i, t] = s
            reward[i, t] = s[1] + 0.5 * act[i, t, 0] + 0.05 * rng.standard_normal()
            s = a_mat @ s + b_mat @ act[i, t] + c_vec * theta[i] + 0.05 * rng.standard_normal(3)
    truth = {"s->s": (a_mat != 0).astype(int), "a->s": (b_mat != 0).astype(int),
             "theta_s->s": (c_vec != 0).astype(int)[:, None], "s->r": np.array([[0, 1, 0]]),
             "a->r": np.array([[1, 0]])}
    return truth, obs, act, reward


def test_baseline_recovers_a_linear_graph_exactly() -> None:
    truth, obs, act, reward = _linear_system(seed=3)
    found = ci_baseline(obs, act, reward, seed=0)
    for key, value in truth.items():
        np.testing.assert_array_equal(found[key], value, err_msg=key)


def test_training_windows_keep_the_episode_boundary() -> None:
    data = collect(4, seed=1, episode_length=12)
    batch = sequences(data, np.array([0, 2]), window=5)
    assert batch["obs"].shape == (2, 10, data.spec.state_dim)
    assert batch["is_first"][0].nonzero().flatten().tolist() == [0, 5]
    # the second half starts episode start+1 at its first step
    assert torch.equal(batch["obs"][1, 5], torch.from_numpy(data.obs[3, 0]))
    assert torch.equal(batch["obs"][0, :5], torch.from_numpy(data.obs[0, 7:]))


def test_tiny_benchmark_runs_and_prints_the_table(capsys: pytest.CaptureFixture[str]) -> None:
    data = collect(6, seed=0, episode_length=15)
    assert data.obs.shape == (6, 15, 6) and data.theta_s.shape == (6, 1)
    assert data.true_s_min == (0, 1, 3, 4)
    model, updates, _ = train_model(data, updates=3, minutes=1.0, seed=0, window=8, log=False)
    assert updates == 3
    result = evaluate_model(model, data)
    assert set(result.f1) == set(SCORED_MASKS)
    assert all(0.0 <= value <= 1.0 for value in result.f1.values())
    assert 0.0 <= result.r_theta_s <= 1.0 and 0.0 <= result.r_theta_r <= 1.0
    assert set(result.s_min) <= set(range(6))

    report = main(["--updates", "3", "--episodes", "6", "--episode-length", "15", "--window", "8"])
    assert capsys.readouterr().out.strip() == report.strip()
    lines = report.splitlines()
    assert lines[0].startswith("synthetic_fnmdp: 6 episodes x 15 steps") and "3 updates" in lines[0]
    assert lines[1].split() == ["mask", "FN-VAE", "F1", "CI-test", "F1", "goal"]
    for line, key in zip(lines[2:7], SCORED_MASKS, strict=True):
        fields = line.split()
        assert fields[0] == key and all(0.0 <= float(v) <= 1.0 for v in fields[1:3])
    assert lines[7].startswith("|r| theta_s") and lines[8].startswith("|r| theta_r")
    assert lines[9].startswith("s_min learned") and "true [0, 1, 3, 4]" in lines[9]
    assert len(lines) == 10
