"""The anchor for `bench.structure`: mask F1 and a regression-based conditional-independence test.

Proposition 4 of the appendix: when θ is constant within an episode, the episode index is a
surrogate for θ, so "θ^s → s_i" can be tested as "s_i(t+1) depends on the episode index given
s(t), a(t)". The test here is the simplest flexible version of that idea, numpy only:

* regressor: ridge on [raw inputs, random Fourier features of the standardised (s(t), a(t)),
  one-hot episode index]; the episode enters additively (a per-episode offset), which is what a
  fixed-effects regression can afford with one parameter per episode;
* dropping a candidate parent: its input is zeroed (raw column and its contribution to every
  Fourier feature), so the remaining basis is the SAME random basis — a non-parent then costs
  nothing but the refit's noise; dropping θ removes the one-hot block;
* decision: parent j is an edge when the held-out squared error rises both significantly and
  materially: paired t-statistic of (e²_without_j − e²_full) over held-out samples > `T_MIN`
  and relative rise of the held-out MSE > `REL_MIN`. Held-out samples are every other step
  (split within episodes, so each episode's offset is fitted on its own training steps).

Rewards are tested the same way with r(t) regressed on s(t), a(t) and the episode.
"""

from __future__ import annotations

import numpy as np

T_MIN = 5.0
"""Minimum paired t-statistic of the held-out squared-error rise (≈ Bonferroni over ~70 tests)."""
REL_MIN = 0.02
"""Minimum relative rise of the held-out MSE (2 %): weak-but-significant effects are not edges."""
N_FOURIER = 200
LENGTHSCALE = 1.5
RIDGE = 1e-3


def f1_score(pred: np.ndarray, true: np.ndarray) -> float:
    """F1 of a 0/1 prediction against a 0/1 truth of the same shape; 1.0 when both are empty."""
    pred, true = np.asarray(pred).astype(bool), np.asarray(true).astype(bool)
    if pred.shape != true.shape:
        raise ValueError(f"mask shapes differ: predicted {pred.shape}, true {true.shape}")
    tp = int((pred & true).sum())
    fp = int((pred & ~true).sum())
    fn = int((~pred & true).sum())
    return 1.0 if tp + fp + fn == 0 else 2 * tp / (2 * tp + fp + fn)


def mask_f1(key: str, pred: np.ndarray, true: np.ndarray) -> float:
    """F1 of learned mask `key` against the truth. For `theta_s->s` it scores which states any θ^s
    dimension touches: the learned θ has its own number of dimensions, and Proposition 4
    identifies only the affected states, not how θ is split into dimensions."""
    if key == "theta_s->s":
        return f1_score(np.any(pred, axis=1, keepdims=True), np.any(true, axis=1, keepdims=True))
    return f1_score(pred, true)


def _fourier(x: np.ndarray, freqs: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Columns [x, √(2/F)·cos(x W + b)]; x `(n, k)` standardised."""
    return np.concatenate([x, np.sqrt(2.0 / freqs.shape[1]) * np.cos(x @ freqs + phase)], 1)


def _episode_means(values: np.ndarray, episode: np.ndarray, train: np.ndarray) -> np.ndarray:
    """Per-episode means over the training rows, broadcast back to every row: `(n, k)`."""
    n_ep = int(episode.max()) + 1
    onehot = np.zeros((n_ep, int(train.sum())))
    onehot[episode[train], np.arange(onehot.shape[1])] = 1.0
    counts = onehot.sum(1, keepdims=True)
    return (onehot @ values[train] / np.maximum(counts, 1))[episode]


def _ridge_errors(
    features: np.ndarray, y: np.ndarray, train: np.ndarray, episode: np.ndarray | None
) -> np.ndarray:
    """Held-out squared errors `(n_test,)` of ridge on `features` (+ an unpenalised offset per
    episode when `episode` is given, fitted by the within transform: Frisch–Waugh–Lovell)."""
    y = y[:, None]
    if episode is None:
        x_off, y_off = features[train].mean(0), y[train].mean(0)
    else:
        x_off, y_off = _episode_means(features, episode, train), _episode_means(y, episode, train)
    xc, yc = features - x_off, y - y_off
    a = xc[train]
    gram = a.T @ a + RIDGE * len(a) * np.eye(a.shape[1])
    weights = np.linalg.solve(gram, a.T @ yc[train])
    return ((xc[~train] @ weights - yc[~train]) ** 2)[:, 0]


def parent_test(
    x: np.ndarray, y: np.ndarray, episode: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, bool]:
    """Which of x's columns, and whether the episode index, are parents of y.

    x `(n, k)` candidate parents, y `(n,)`, episode `(n,)` int. Returns (bool `(k,)`, bool).
    """
    x = (x - x.mean(0)) / (x.std(0) + 1e-8)
    freqs = rng.normal(0.0, 1.0 / LENGTHSCALE, (x.shape[1], N_FOURIER))
    phase = rng.uniform(0.0, 2 * np.pi, N_FOURIER)
    train = np.arange(len(y)) % 2 == 0
    full = _ridge_errors(_fourier(x, freqs, phase), y, train, episode)

    def is_edge(errors: np.ndarray) -> bool:
        rise = errors - full
        t_stat = rise.mean() / (rise.std(ddof=1) / np.sqrt(len(rise)) + 1e-12)
        return bool(t_stat > T_MIN and rise.mean() > REL_MIN * full.mean())

    edges = np.zeros(x.shape[1], dtype=bool)
    for j in range(x.shape[1]):
        dropped = x.copy()
        dropped[:, j] = 0.0
        edges[j] = is_edge(_ridge_errors(_fourier(dropped, freqs, phase), y, train, episode))
    theta_edge = is_edge(_ridge_errors(_fourier(x, freqs, phase), y, train, None))
    return edges, theta_edge


def ci_baseline(
    obs: np.ndarray, action: np.ndarray, reward: np.ndarray, seed: int = 0,
    segment: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Masks found by the regression CI test: obs `(N, H, d)`, action `(N, H, m)`, reward `(N, H)`.

    Transitions are (s(t), a(t)) → s(t+1) within an episode; the reward r(t) is scored against
    s(t), a(t). segment `(N, H)` int: the surrogate for θ of each step's transition (ids from 0;
    default the episode index, Proposition 4's across-episode case). Returns 0/1 int masks
    "s->s" `(d, d)`, "a->s" `(d, m)`, "theta_s->s" `(d, 1)`, "s->r" `(1, d)`, "a->r" `(1, m)`,
    rows children.
    """
    n_ep, h, d = obs.shape
    m = action.shape[-1]
    rng = np.random.default_rng(seed)
    if segment is None:
        segment = np.repeat(np.arange(n_ep), h).reshape(n_ep, h)
    segment = np.unique(segment, return_inverse=True)[1].reshape(n_ep, h)  # ids 0, 1, ...
    parents = np.concatenate([obs[:, :-1], action[:, :-1]], -1).reshape(-1, d + m)
    children = obs[:, 1:].reshape(-1, d)
    episode = segment[:, :-1].reshape(-1)
    s_s, a_s, th_s = np.zeros((d, d), int), np.zeros((d, m), int), np.zeros((d, 1), int)
    for i in range(d):
        edges, theta_edge = parent_test(parents.astype(np.float64), children[:, i], episode, rng)
        s_s[i], a_s[i], th_s[i, 0] = edges[:d], edges[d:], theta_edge
    r_inputs = np.concatenate([obs, action], -1).reshape(-1, d + m).astype(np.float64)
    r_edges, _ = parent_test(r_inputs, reward.reshape(-1).astype(np.float64),
                             segment.reshape(-1), rng)
    return {"s->s": s_s, "a->s": a_s, "theta_s->s": th_s,
            "s->r": r_edges[None, :d].astype(int), "a->r": r_edges[None, d:].astype(int)}
