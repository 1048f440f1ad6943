"""End-to-end training runs with the debug preset: every method, pixels and symbolic, gym tasks,
determinism and resume."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from run_helpers import debug_config, metrics, write_flat_config

from pixel_fans.run.cli import parse_config
from pixel_fans.run.config import REMOVED, TrainConfig, preset_config, with_values
from pixel_fans.run.loop import restore_trainer
from pixel_fans.run.restore import DEFAULT_THREADS, threads_for
from pixel_fans.train import main, run

SYMBOLIC = "half_cheetah_wind_aep"


def test_pixel_sawyer_peg_writes_everything(tmp_path: Path) -> None:
    config = debug_config(tmp_path, task="sawyer_peg", pixels=True, no_rerun=False)
    summary = run(config)
    run_dir = tmp_path / "run"
    assert {"config.json", "metrics.jsonl", "graph.json", "recording.rrd"} <= {
        p.name for p in run_dir.iterdir()}
    assert list((run_dir / "checkpoints").glob("step_*.pt"))
    graph = json.loads((run_dir / "graph.json").read_text())
    assert "s->o" in graph["masks"] and isinstance(graph["s_min"], list)
    assert set(summary) >= {"eval/return", "eval/success"}
    keys = {key for row in metrics(run_dir) for key in row}
    assert {"train/episode_return", "train/success", "eval/return", "loss/rec_obs",
            "sac/alpha"} <= keys
    assert TrainConfig.from_json((run_dir / "config.json").read_text()).env.pixels is True


@pytest.mark.parametrize("method", ["fans", "sac", "oracle"])
def test_each_method_trains_on_a_symbolic_task(tmp_path: Path, method: str) -> None:
    summary = run(debug_config(tmp_path, task=SYMBOLIC, pixels=False, method=method,
                               eval_episodes=2))  # two winds: θ's correlation is defined
    assert summary["eval/return"] < 0  # velocity tracking: always negative
    assert ("eval/theta_corr/wind" in summary) == (method == "fans")
    assert 0.0 <= summary.get("eval/theta_corr/wind", 0.0) <= 1.0
    keys = {key for row in metrics(tmp_path / "run") for key in row}
    assert ("loss/rec_dyn" in keys) == (method == "fans")
    assert (tmp_path / "run" / "graph.json").exists() == (method == "fans")


def test_any_gymnasium_box_env(tmp_path: Path) -> None:
    summary = run(debug_config(tmp_path, task="gym:Pendulum-v1", total_steps=200,
                               eval_every=0, init_episodes=1, start_steps=100))
    assert summary["eval/return"] < 0


def test_task_options_reach_the_env_and_the_saved_config(tmp_path: Path) -> None:
    run(debug_config(tmp_path, task=SYMBOLIC, method="sac", task_options="wind_scale=0.5",
                     total_steps=60, eval_every=0))
    trainer, _ = restore_trainer(tmp_path / "run", "cpu")  # built from config.json
    assert trainer.config.env.task_options == "wind_scale=0.5"
    assert trainer.env.unwrapped.wind_scale == trainer.eval_env.unwrapped.wind_scale == 0.5
    trainer.close()
    assert parse_config(["--task-options", "degree=0.3"]).env.task_options == "degree=0.3"


def test_critic_grad_clip_reaches_sac_and_the_saved_config(tmp_path: Path) -> None:
    run(debug_config(tmp_path, task=SYMBOLIC, method="sac", critic_grad_clip=10.0,
                     total_steps=60, eval_every=0))
    trainer, _ = restore_trainer(tmp_path / "run", "cpu")
    assert trainer.agent.sac.config.critic_grad_clip == 10.0
    trainer.close()
    assert any("sac/critic_grad_norm" in row for row in metrics(tmp_path / "run"))
    assert parse_config([]).sac.critic_grad_clip == 0.0  # unclipped unless asked


def test_input_clip_bounds_the_policy_inputs_and_older_runs_stay_unclipped(tmp_path: Path) -> None:
    run(debug_config(tmp_path, task=SYMBOLIC, method="oracle", total_steps=60, eval_every=0))

    def inputs_far_out() -> np.ndarray:
        """The Oracle's inputs for a state 50 s.d. above and a θ 50 s.d. below the init data."""
        trainer, _ = restore_trainer(tmp_path / "run", "cpu")
        inputs = trainer.agent.inputs
        trainer.close()
        state = inputs.state_norm.loc + 50 * inputs.state_norm.scale
        theta = inputs.theta_norm.loc - 50 * inputs.theta_norm.scale
        return inputs(state[None], None, None, theta[None])[0]

    clipped = inputs_far_out()
    assert parse_config([]).policy.input_clip == 10.0
    assert np.allclose(clipped[:-1], 10.0) and np.isclose(clipped[-1], -10.0)
    # a run saved before the clip existed has no `input_clip` in its config: it resumes unclipped
    write_flat_config(tmp_path / "run", "input_clip")
    unclipped = inputs_far_out()
    assert np.allclose(unclipped[:-1], 50.0, rtol=1e-4) and np.isclose(unclipped[-1], -50.0,
                                                                       rtol=1e-4)


@pytest.mark.parametrize("path, value", [("policy.standardize_theta", True),
                                         ("policy.critic_theta", "held"),
                                         ("run.refresh_theta_every", 50)])
def test_a_run_saved_with_a_removed_setting_resumes_at_its_kept_value_and_is_refused_else(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], path: str, value: object) -> None:
    run(debug_config(tmp_path, task=SYMBOLIC, pixels=False, total_steps=60, eval_every=0))
    saved = tmp_path / "run" / "config.json"
    section, name = path.split(".")

    def rewrite(to: object) -> None:  # as the version that had the setting wrote it
        values = json.loads(saved.read_text())
        values[section][name] = to
        saved.write_text(json.dumps(values, indent=2))

    rewrite(REMOVED[path])  # its kept value: the run is what this version trains
    assert main(["--resume", str(tmp_path / "run"), "--total-steps", "90"]) == 0
    rewrite(value)
    def written() -> dict[str, int]:  # the folder lock is taken before the config is read
        return {p.name: p.stat().st_mtime_ns for p in (tmp_path / "run").rglob("*")
                if p.name != ".lock"}

    before = written()
    capsys.readouterr()
    assert main(["--resume", str(tmp_path / "run"), "--total-steps", "120"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and f"{path} = {value!r}" in lines[0] and "version" in lines[0]
    assert written() == before


@pytest.mark.parametrize("switch", ["no_smoothness", "no_masks", "no_compact", "no_sparsity",
                                    "mixed_theta"])
def test_ablation_switches(tmp_path: Path, switch: str) -> None:
    run(debug_config(tmp_path, task=SYMBOLIC, pixels=False, total_steps=50, eval_every=0,
                     **{switch: True}))
    graph = json.loads((tmp_path / "run" / "graph.json").read_text())
    if switch == "no_masks":
        assert all(v == 1 for mask in graph["masks"].values() for row in mask["values"]
                   for v in row)


@pytest.mark.parametrize("mask_gradient", ["straight_through", "contrast"])
def test_graph_learning_options_reach_the_model(tmp_path: Path, mask_gradient: str) -> None:
    config = debug_config(tmp_path, task=SYMBOLIC, pixels=False, total_steps=50, eval_every=0,
                          sparsity_weight=1.0, mask_warmup_updates=1, mask_gradient=mask_gradient)
    model = config.model
    assert (model.k_sparse, model.mask_warmup_steps, model.mask_gradient) == (
        1.0, 1, mask_gradient)
    assert model.mask_anneal_steps == config.run.init_updates - 1  # the anneal follows the warm-up
    run(config)
    sparse = [row["init/loss/sparse"] for row in metrics(tmp_path / "run")
              if "init/loss/sparse" in row]
    assert len(sparse) == config.run.init_updates
    assert sparse[0] == 0.0 and all(value > 0 for value in sparse[1:])  # none in the warm-up
    assert (tmp_path / "run" / "graph.json").exists()


def test_same_seed_same_metrics(tmp_path: Path) -> None:
    run(debug_config(tmp_path, "a", task=SYMBOLIC, pixels=False))
    run(debug_config(tmp_path, "b", task=SYMBOLIC, pixels=False))
    assert metrics(tmp_path / "a") == metrics(tmp_path / "b")


@pytest.mark.parametrize("pixels", [False, True])
def test_an_initialisation_on_two_threads_repeats_and_policy_learning_gets_its_own_threads(
        tmp_path: Path, pixels: bool) -> None:
    torch.set_num_threads(1)
    for name in ("a", "b"):
        run(debug_config(tmp_path, name, task=SYMBOLIC, pixels=pixels, init_threads=2,
                         threads=1, total_steps=60))
        assert torch.get_num_threads() == 1
    assert metrics(tmp_path / "a") == metrics(tmp_path / "b")


def test_threads_for_sets_torch_threads_in_its_block_and_restores_them() -> None:
    torch.set_num_threads(1)
    with pytest.raises(RuntimeError), threads_for(2):
        assert torch.get_num_threads() == 2
        raise RuntimeError("inside")
    assert torch.get_num_threads() == 1
    with threads_for(0):
        assert torch.get_num_threads() == DEFAULT_THREADS
    assert torch.get_num_threads() == 1


@pytest.mark.parametrize("overlap", [False, True])
def test_resume_gives_the_same_metrics_as_a_straight_run(tmp_path: Path, overlap: bool) -> None:
    straight = debug_config(tmp_path, "straight", task=SYMBOLIC, pixels=False,
                            overlap_model_updates=overlap)
    run(straight)
    halves = debug_config(tmp_path, "halves", task=SYMBOLIC, pixels=False,
                          overlap_model_updates=overlap)
    run(halves, stop_after=50)
    assert len(metrics(tmp_path / "halves")) < len(metrics(tmp_path / "straight"))
    run(with_values(preset_config("debug"), {"resume": str(tmp_path / "halves")}))
    assert metrics(tmp_path / "halves") == metrics(tmp_path / "straight")


def test_a_finished_run_trains_on_with_a_larger_budget(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # budgets and evaluations at episode ends (50 steps), where a straight run passes too
    aligned = dict(task=SYMBOLIC, pixels=False, eval_every=50)
    run(debug_config(tmp_path, "longer", total_steps=200, **aligned))
    run(debug_config(tmp_path, "extended", total_steps=100, **aligned))
    extended = tmp_path / "extended"
    before = metrics(extended)
    capsys.readouterr()
    assert main(["--resume", str(extended)]) == 2
    assert "has finished its 100 policy steps; to train it on, resume with --total-steps N" in (
        capsys.readouterr().err)
    assert main(["--resume", str(extended), "--total-steps", "200", "--seed", "3"]) == 2
    assert "--seed: a resumed run keeps its saved config" in capsys.readouterr().err
    assert metrics(extended) == before  # refused: nothing appended

    assert main(["--resume", str(extended), "--total-steps", "200"]) == 0
    assert TrainConfig.from_json((extended / "config.json").read_text()).run.total_steps == 200
    rows = metrics(extended)
    assert rows[:len(before)] == before and "final/return" in before[-1]
    # but for the first final row, the same metrics as a run given 200 steps from the start
    assert before[:-1] + rows[len(before):] == metrics(tmp_path / "longer")


def test_cli_presets_and_flags() -> None:
    config = parse_config(["--preset", "debug", "--task", "sawyer_reach", "--symbolic",
                           "--total-steps", "7", "--no-rerun"])
    assert (config.preset, config.env.task, config.env.pixels, config.run.total_steps) == (
        "debug", "sawyer_reach", False, 7)
    assert config.env.image_size == preset_config("debug").env.image_size
    assert parse_config(["--pixels"]).env.pixels is True
