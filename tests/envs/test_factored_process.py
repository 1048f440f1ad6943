"""The example factored process (`pixel_fans.examples.factored_process`): its documented true
graph is the one its step function has, and `bench.own_process` scores graph.json against it."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np

from pixel_fans.bench.own_process import MODULE, TASK, score, true_graph
from pixel_fans.examples.factored_process import ACTIONS, STATES, FactoredProcess


def _effects(env: FactoredProcess, nudge=None, action_delta: np.ndarray | None = None
             ) -> tuple[np.ndarray, float]:
    """|Δ next state| and |Δ reward| of one step after `nudge(env)` or with the action moved by
    `action_delta`, under the same noise."""
    action = np.array([0.3, -0.6])
    base, nudged = copy.deepcopy(env), copy.deepcopy(env)
    if nudge is not None:
        nudge(nudged)
    obs, reward, *_ = base.step(action)
    moved = action if action_delta is None else action + action_delta
    obs_nudged, reward_nudged, *_ = nudged.step(moved)
    return np.abs(obs_nudged - obs), abs(reward_nudged - reward)


def test_the_documented_graph_is_the_processs_own() -> None:
    env = FactoredProcess()
    env.reset(seed=3)
    truth = FactoredProcess.true_graph()
    found = {key: np.zeros_like(value) for key, value in truth.items()}
    for j in range(STATES):
        def nudge_state(e: FactoredProcess, j: int = j) -> None:
            e.s = e.s.copy()
            e.s[j] += 0.3
        children, reward = _effects(env, nudge_state)
        found["s->s"][:, j] = children > 1e-6
        found["s->r"][0, j] = reward > 1e-6
    for k in range(ACTIONS):
        children, reward = _effects(env, action_delta=np.eye(ACTIONS)[k] * 0.3)
        found["a->s"][:, k] = children > 1e-6
        found["a->r"][0, k] = reward > 1e-6

    def nudge_theta(e: FactoredProcess) -> None:
        e.theta = {**e.theta, "theta_s": e.theta["theta_s"] + 0.3}
    children, reward = _effects(env, nudge_theta)
    found["theta_s->s"][:, 0] = children > 1e-6
    assert reward == 0.0
    for key, value in truth.items():
        np.testing.assert_array_equal(found[key], value, err_msg=key)


def test_own_process_scores_graph_json_against_the_truth(tmp_path: Path) -> None:
    truth = true_graph(MODULE, TASK)  # through the gym registry, as the benchmark reads it
    np.testing.assert_equal(truth, FactoredProcess.true_graph())
    learned = {**truth, "s->r": np.array([[0, 1, 0, 0, 0, 1]]),  # s3 missed, s5 taken instead
               "theta_s->s": np.repeat(truth["theta_s->s"], 4, 1)}  # 4 θ^s dimensions
    masks = {key: {"rows": [f"r{i}" for i in range(value.shape[0])],
                   "cols": [f"c{j}" for j in range(value.shape[1])],
                   "values": value.tolist()} for key, value in learned.items()}
    masks["theta_s->theta_s"] = {"rows": ["t0"], "cols": ["t0"], "values": [[1]]}
    masks["theta_r->theta_r"] = {"rows": ["u0"], "cols": ["u0"], "values": [[1]]}
    (tmp_path / "graph.json").write_text(json.dumps({"masks": masks}))
    f1 = score(tmp_path, truth)
    assert f1["s->s"] == f1["a->s"] == f1["theta_s->s"] == 1.0
    assert f1["s->r"] == 0.5
