"""Train as you act: θ sizes from config, the θ chain and history a training window starts from,
and the replay's θ relabelled by the model (real debug trainers on Half-Cheetah, real FN-VAE)."""

from pathlib import Path

import numpy as np
import pytest
import torch
from run_helpers import debug_config, write_flat_config

from pixel_fans.agent.perception import Perception
from pixel_fans.agent.relabel import relabel_replay
from pixel_fans.envs import make_env
from pixel_fans.model import FNVAE
from pixel_fans.model.training import burn_in_carry, chain_carry, to_model_batch
from pixel_fans.run.config import preset_config, with_values
from pixel_fans.run.loop import Trainer
from pixel_fans.seeding import seed_everything
from pixel_fans.train import main, run

CPU = torch.device("cpu")
CHEETAHS = ("half_cheetah_wind_aep", "half_cheetah_speed_aep", "half_cheetah_wind_speed_aep")


@pytest.mark.parametrize("preset", ["debug", "cpu", "paper"])
def test_theta_sizes_are_config_never_the_tasks_factor_count(preset: str) -> None:
    sizes = {}
    for task in CHEETAHS:
        env, spec = make_env(task, seed=0)
        env.close()
        config = with_values(preset_config(preset), {"task": task, "pixels": False})
        dims = FNVAE(spec, config.model).dims
        sizes[task] = (dims.theta_s_dim, dims.theta_r_dim)
        assert sizes[task] != (len(spec.theta_s_names), len(spec.theta_r_names)), task
    assert len(set(sizes.values())) == 1, sizes
    assert min(next(iter(sizes.values()))) >= 4


@pytest.fixture
def initialised(tmp_path: Path):
    """A debug FANS-RL trainer on symbolic half_cheetah_wind_aep after model initialisation: its
    replay holds 3 random episodes with the θ the fitted model inferred while acting on them."""
    config = debug_config(tmp_path, task="half_cheetah_wind_aep", pixels=False, init_episodes=3)
    seed_everything(config.run.seed)
    (tmp_path / "run").mkdir()
    trainer = Trainer(config, tmp_path / "run", CPU)
    trainer.initialise()
    yield trainer
    trainer.close()


def test_the_posterior_trains_with_a_previous_theta_as_often_as_it_acts_with_one(
        initialised: Trainer) -> None:
    trainer, model = initialised, initialised.model
    assert model is not None
    replay = trainer.replay
    # acting: one θ chain through every slot in write order; how often it had a θ_{m-1}
    perception, acted = Perception(model, trainer.spec, CPU), []
    step, change = replay.stored("step"), replay.stored("change_point")
    action, reward = replay.stored("action"), replay.stored("reward")
    for slot in range(len(replay)):
        first = bool(step[slot] == 0)
        perception.observe(replay.observation(slot), np.zeros(6) if first else action[slot - 1],
                           0.0 if first else float(reward[slot - 1]), first, bool(change[slot]))
        assert perception.carry is not None
        acted.append(bool(perception.carry.has_prev[0]))
    sample = replay.sample_sequences(512, trainer.config.run.sequence_length, trainer.rng)
    with torch.no_grad():
        out, _ = model.observe(to_model_batch(sample, CPU), chain_carry(model, sample, CPU))
    trained = out.factors.tracks["s"].has_prev.float().mean().item()
    assert np.mean(acted) == pytest.approx(2 / 3, abs=0.02)  # all but the first episode
    assert trained == pytest.approx(np.mean(acted), abs=0.08)


def test_a_burnt_in_window_infers_what_acting_inferred(initialised: Trainer) -> None:
    """With a burn-in of an episode, a window's steps see the history acting saw: the θ the
    frozen model infers there is the θ it stored while acting. Without, the history starts at
    the window and the θ differs."""
    trainer, model = initialised, initialised.model
    assert model is not None
    model.eval()

    def largest_gap(burn: int) -> float:
        sample = trainer.replay.sample_sequences(64, trainer.config.run.sequence_length,
                                                 trainer.rng, burn)
        window, carry = burn_in_carry(model, to_model_batch(sample, CPU),
                                      chain_carry(model, sample, CPU), burn)
        with torch.no_grad():
            out, _ = model.observe(window, carry)
        stored = torch.as_tensor(sample["theta_r"][:, burn:])
        return (out.factors.theta_r_mean - stored).abs().max().item()

    assert largest_gap(trainer.spec.episode_length + 1) < 1e-4
    assert largest_gap(0) > 1e-3


def test_relabelling_with_the_acting_model_reproduces_the_stored_theta(
        initialised: Trainer) -> None:
    trainer, replay = initialised, initialised.replay
    assert trainer.model is not None
    before = {key: replay.stored(key).copy() for key in ("theta_s", "theta_r")}
    replay.overwrite("theta_s", np.zeros_like(before["theta_s"]))
    relabel_replay(trainer.model, replay, CPU, chunk=7)  # chunks join through the carry
    for key, values in before.items():
        np.testing.assert_allclose(replay.stored(key), values, atol=1e-5)


def test_relabelling_a_pixel_replay_by_the_model_that_filled_it_changes_nothing(
        tmp_path: Path) -> None:
    config = debug_config(tmp_path, task="sawyer_peg", pixels=True)
    seed_everything(config.run.seed)
    (tmp_path / "run").mkdir()
    trainer = Trainer(config, tmp_path / "run", CPU)
    try:
        trainer.initialise()
        keys = ("theta_s", "theta_r", "latent_state")
        before = {key: trainer.replay.stored(key).copy() for key in keys}
        trainer.agent.relabel(trainer.replay)
        for key in keys:
            np.testing.assert_allclose(trainer.replay.stored(key), before[key], atol=1e-5)
    finally:
        trainer.close()


def test_a_run_saved_before_theta_sizes_were_config_is_refused_in_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = debug_config(tmp_path, task="half_cheetah_wind_aep", pixels=False, total_steps=60)
    run(config)
    write_flat_config(tmp_path / "run", "theta_s_dim", "theta_r_dim")  # as such runs wrote it
    before = sorted(p.name for p in (tmp_path / "run").iterdir())
    capsys.readouterr()
    assert main(["--resume", str(tmp_path / "run"), "--total-steps", "120"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "saved before θ sizes were configuration" in lines[0]
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == before
