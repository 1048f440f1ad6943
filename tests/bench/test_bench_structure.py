"""`bench.structure` and its CI-test baseline: F1 on hand-made masks, the baseline on a linear
system whose graph is known, and the benchmark end to end with a tiny budget (real env, model)."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from pixel_fans.bench.ci_baseline import ci_baseline, f1_score, mask_f1
from pixel_fans.bench.structure import SHOWN_MASKS, ProcessScore, main, score_process
from pixel_fans.envs import make_env
from pixel_fans.envs.generated import CHANGES, GeneratedFNMDP, uncontrollable_states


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
    # C^{θs→s} is scored by the states any θ^s dimension touches, whatever θ's size
    assert mask_f1("theta_s->s", np.array([[0, 1, 0], [0, 0, 0]]), np.array([[1], [0]])) == 1.0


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


def test_generated_processes_differ_keep_distractors_out_and_change_as_told() -> None:
    graphs = []
    for seed in range(3):
        env, spec = make_env("generated_fnmdp", seed=0, size="large", process_seed=seed,
                             change=CHANGES[seed])
        process = env.unwrapped
        assert isinstance(process, GeneratedFNMDP) and spec.change_kind == CHANGES[seed]
        graph = process.true_graph()
        core = spec.state_dim - process.distractors
        assert not graph["s->s"][:core, core:].any() and not graph["s->r"][0, core:].any()
        assert set(process.true_s_min()) <= set(range(core))
        assert graph["theta_s->s"].any(0).all() and graph["s->r"].any()
        graphs.append(graph["s->s"])
        env.close()
    assert not np.array_equal(graphs[0], graphs[1])
    env, _ = make_env("generated_fnmdp", seed=0, change="within_episode")
    env.reset()
    winds = [env.step(np.zeros(2))[-1]["theta"]["theta_s0"] for _ in range(25)]
    assert len(set(winds)) == 3  # blocks of 10 global steps: 0-9, 10-19, 20-24
    env.close()


def test_tiny_benchmark_scores_every_process_and_prints_the_table(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "structure"
    report = main(["--processes", "2", "--sizes", "small", "--workers", "1", "--out", str(out),
                   "--", "--preset", "debug"])
    assert capsys.readouterr().out.strip() == report.strip()
    assert (out / "report.txt").read_text() == report + "\n"
    summary = (out / "summary.md").read_text().splitlines()
    assert "2 generated processes" in summary[0] and "`--preset debug`" in summary[0]
    assert summary[2] == "| processes | s→s | a→s | θ^s→s | s→r | s^min exact |"
    assert len(summary) == 5 and summary[4].startswith("| 2 small | ")
    assert summary[4].count("(") == 4  # each goal mask with the CI test's F1 beside it
    written = {name: (out / name).read_bytes() for name in ("report.txt", "summary.md")}
    for name in written:
        (out / name).unlink()
    assert main(["--rewrite", str(out)]) == report + "\n"  # from scores.json alone
    assert {name: (out / name).read_bytes() for name in written} == written
    with pytest.raises(SystemExit) as failure:
        main(["--rewrite", str(tmp_path)])
    assert failure.value.code == 2
    assert "no scores.json there" in capsys.readouterr().err
    lines = report.splitlines()
    assert lines[0].startswith("generated_fnmdp: 2 processes") and "--preset debug" in lines[0]
    rows = [line.split() for line in lines[2:4]]
    assert [row[:3] for row in rows] == [["small", "across_episode", "0"],
                                         ["small", "within_episode", "1"]]
    for row in rows:
        for pair in row[3:8]:
            assert all(0.0 <= float(v) <= 1.0 for v in pair.split("/"))
    assert lines[4] == "small (2 processes): mean / worst, FN-VAE | CI test"
    assert [line.split()[0] for line in lines[5:10]] == list(SHOWN_MASKS)
    assert lines[-1].startswith("  s_min exact")


def test_a_bench_goes_on_from_the_scores_its_out_folder_holds(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """A stopped bench keeps its rows: run again, it scores only the processes not yet scored
    (a kept row, recognisable by its seconds, is not recomputed), and refuses other flags."""
    flags = ["--", "--preset", "debug"]
    kept = ProcessScore("small", "within_episode", 1, dict.fromkeys(SHOWN_MASKS, 0.5),
                        dict.fromkeys(SHOWN_MASKS, 1.0), 0.1, 0.2, 0.3, False, 4321.0)
    (tmp_path / "scores.json").write_text(json.dumps(
        {"train_flags": flags[1:], "scores": [asdict(kept)]}))
    report = main(["--processes", "2", "--sizes", "small", "--workers", "1",
                   "--out", str(tmp_path), *flags])
    saved = json.loads((tmp_path / "scores.json").read_text())["scores"]
    assert [(score["process_seed"], score["seconds"] == 4321.0) for score in saved] == [
        (0, False), (1, True)]  # process 0 scored now, its row before the kept one
    assert report.splitlines()[0].startswith("generated_fnmdp: 2 processes")
    assert (tmp_path / "report.txt").read_text() == report + "\n"
    capsys.readouterr()
    with pytest.raises(SystemExit) as failure:
        main(["--processes", "3", "--sizes", "small", "--out", str(tmp_path), "--",
              "--preset", "cpu"])
    assert failure.value.code == 2
    assert "made with the train flags '--preset debug'" in capsys.readouterr().err
    assert len(json.loads((tmp_path / "scores.json").read_text())["scores"]) == 2


def test_scores_come_from_the_trainers_initialisation() -> None:
    score = score_process("small", 2, ("--preset", "debug"))
    assert score.change == "continuous" and set(score.f1) == set(SHOWN_MASKS)
    assert 0.0 <= score.r_theta_s <= 1.0 and 0.0 <= score.r_theta_r <= 1.0
    assert 0.0 <= score.r_theta_r_last_reward <= 1.0


def test_every_core_state_of_a_generated_process_is_controllable() -> None:
    """An action reaches every core state along the graph; before the rule, `large` 1's reward
    parent s3 had no parent at all and `small` 0's s0 only itself."""
    for size, seed in [("small", 0), ("large", 1), ("large", 9)]:
        process = GeneratedFNMDP(size=size, process_seed=seed, change=CHANGES[seed % 3])
        graph = process.true_graph()
        core = graph["s->s"].shape[0] - process.distractors
        assert uncontrollable_states(graph["s->s"], graph["a->s"], core).size == 0
    # a chain a0 → s0 → s1 is controlled; s2 (only itself) and s3 (only θ) are not
    s_to_s = np.array([[0, 0, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 0]])
    a_to_s = np.array([[1], [0], [0], [0]])
    assert uncontrollable_states(s_to_s, a_to_s, core=4).tolist() == [2, 3]
    assert uncontrollable_states(s_to_s, a_to_s, core=2).tolist() == []
