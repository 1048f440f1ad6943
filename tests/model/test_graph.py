"""The learned graph as data: compact selection by full ancestry, and graph.json's shape."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from fnvae_helpers import make_model

from pixel_fans.model import LearnedGraph, MaskData, reward_ancestors, theta_ancestors


def _names(prefix: str, n: int) -> tuple[str, ...]:
    return tuple(f"{prefix}{i}" for i in range(n))


def _graph(s_to_s, theta_s_to_s, s_to_r, theta_to_theta, q: int = 1) -> LearnedGraph:
    s_to_s, theta_s_to_s = np.asarray(s_to_s), np.asarray(theta_s_to_s)
    d, p = theta_s_to_s.shape
    s, ts, tr, a = _names("s", d), _names("theta_s", p), _names("theta_r", q), _names("a", 1)
    def mask(rows, cols, values):
        values = np.asarray(values, dtype=int).reshape(len(rows), len(cols))
        return MaskData(rows, cols, values, values.astype(float))
    return LearnedGraph({
        "s->s": mask(s, s, s_to_s), "a->s": mask(s, a, np.ones((d, 1))),
        "theta_s->s": mask(s, ts, theta_s_to_s), "s->r": mask(("r",), s, s_to_r),
        "a->r": mask(("r",), a, [[1]]), "theta_s->theta_s": mask(ts, ts, theta_to_theta),
        "theta_r->theta_r": mask(tr, tr, np.eye(q)),
    })


def test_chain_of_state_edges_is_followed_to_the_end() -> None:
    # s3 → s2 → s1 → r; s0 only feeds itself. One hop from r would find s1 alone.
    s_to_s = np.zeros((4, 4), int)
    s_to_s[1, 2] = s_to_s[2, 3] = s_to_s[0, 0] = 1
    graph = _graph(s_to_s, np.zeros((4, 1)), [[0, 1, 0, 0]], [[0]])
    assert graph.s_min == ["s1", "s2", "s3"]
    assert graph.theta_min == ["theta_r0"]  # θ^s touches nothing: only θ^r (always) remains


def test_cycles_and_self_loops_terminate() -> None:
    s_to_s = np.array([[1, 1, 0], [1, 1, 0], [0, 0, 1]])
    assert reward_ancestors(s_to_s, np.array([1, 0, 0])) == [0, 1]
    assert reward_ancestors(s_to_s, np.array([0, 0, 0])) == []


def test_theta_reaches_the_reward_directly_or_through_the_theta_chain() -> None:
    # s0 → r; s1 → s0; θ0 → s1 (in), θ1 → s2 (s2 is not an ancestor: out),
    # θ2 → θ0 across change points (in, through the chain), θ3 isolated (out).
    s_to_s = np.zeros((3, 3), int)
    s_to_s[0, 1] = 1
    theta_s_to_s = np.zeros((3, 4), int)
    theta_s_to_s[1, 0] = theta_s_to_s[2, 1] = 1
    chain = np.zeros((4, 4), int)
    chain[0, 2] = 1
    graph = _graph(s_to_s, theta_s_to_s, [[1, 0, 0]], chain, q=2)
    assert graph.s_min_indices == [0, 1]
    assert graph.theta_s_min_indices == [0, 2]
    assert graph.theta_min == ["theta_s0", "theta_s2", "theta_r0", "theta_r1"]
    assert theta_ancestors(theta_s_to_s, chain, []) == []


def test_model_graph_follows_its_masks() -> None:
    model = make_model(False, theta_s_dim=1, theta_r_dim=2)  # d = 4
    with torch.no_grad():
        for key in ("s_to_s", "s_to_r", "theta_s_to_s"):
            model.masks.logits[key].fill_(-5.0)
        model.masks.logits["s_to_r"][0, 3] = 5.0
        model.masks.logits["s_to_s"][3, 0] = 5.0  # s0 → s3 → r
        model.masks.logits["theta_s_to_s"][0, 0] = 5.0  # θ0 → s0
    graph = model.graph()
    assert graph.s_min == ["s0", "s3"] and graph.theta_min == ["theta_s0", "theta_r0", "theta_r1"]


@pytest.mark.parametrize("pixels", [False, True])
def test_graph_json_has_the_issue_shape(pixels: bool, tmp_path: Path) -> None:
    model = make_model(pixels, theta_s_dim=1, theta_r_dim=2)
    data = json.loads(json.dumps(model.graph().to_json()))
    assert set(data) == {"masks", "s_min", "theta_min"}
    expected = ["s->s", "a->s", "theta_s->s", "s->r", "a->r", "theta_s->theta_s",
                "theta_r->theta_r"] + (["s->o"] if pixels else [])
    assert list(data["masks"]) == expected
    d = model.dims.state_dim
    s = [f"s{i}" for i in range(d)]
    shapes = {"s->s": (s, s), "a->s": (s, ["a0", "a1"]), "theta_s->s": (s, ["theta_s0"]),
              "s->r": (["r"], s), "a->r": (["r"], ["a0", "a1"]),
              "theta_s->theta_s": (["theta_s0"], ["theta_s0"]),
              "theta_r->theta_r": (["theta_r0", "theta_r1"], ["theta_r0", "theta_r1"]),
              "s->o": (["o"], s)}
    for name, mask in data["masks"].items():
        assert set(mask) == {"rows", "cols", "values", "probs"}
        assert (mask["rows"], mask["cols"]) == shapes[name]
        values, probs = np.array(mask["values"]), np.array(mask["probs"])
        assert values.shape == probs.shape == (len(mask["rows"]), len(mask["cols"]))
        assert set(values.ravel().tolist()) <= {0, 1} and values.dtype.kind == "i"
        assert np.all((probs >= 0) & (probs <= 1))
        assert np.array_equal(values, (probs > model.config.mask_threshold).astype(int))
    assert data["s_min"] == s  # dense start: every state reaches r
    assert data["theta_min"] == ["theta_s0", "theta_r0", "theta_r1"]
    path = model.graph().save(tmp_path / "graph.json")
    assert LearnedGraph.load(path).to_json() == data
