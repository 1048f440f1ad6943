"""`--model-lr-decay`: the FN-VAE's learning rates shrink per policy episode (real runs)."""

from pathlib import Path

import pytest
from run_helpers import debug_config, metrics

from pixel_fans.run.config import preset_config, with_values
from pixel_fans.run.loop import restore_trainer
from pixel_fans.run.setup import UsageError, check_values
from pixel_fans.train import run

SYMBOLIC = dict(task="half_cheetah_wind_aep", pixels=False)


def test_learning_rates_fall_by_the_factor_per_episode_and_resume_exactly(
        tmp_path: Path) -> None:
    run(debug_config(tmp_path, "straight", model_lr_decay=0.5, **SYMBOLIC))
    trainer, _ = restore_trainer(tmp_path / "straight", device="cpu")
    try:
        assert trainer.agent.updater is not None
        episodes = trainer.episodes - trainer.config.run.init_episodes
        assert episodes >= 2
        groups = trainer.agent.updater.optimizer.param_groups
        for group in groups:
            assert group["lr"] == pytest.approx(group["initial_lr"] * 0.5 ** episodes)
        assert groups[0]["initial_lr"] == trainer.model.config.learning_rate
    finally:
        trainer.close()
    run(debug_config(tmp_path, "halves", model_lr_decay=0.5, **SYMBOLIC), stop_after=50)
    run(with_values(preset_config("debug"), {"resume": str(tmp_path / "halves")}))
    assert metrics(tmp_path / "halves") == metrics(tmp_path / "straight")
    run(debug_config(tmp_path, "constant", **SYMBOLIC))
    assert metrics(tmp_path / "constant") != metrics(tmp_path / "straight")


@pytest.mark.parametrize("decay", [0.0, -0.5, 1.01])
def test_a_decay_outside_zero_to_one_is_refused(tmp_path: Path, decay: float) -> None:
    with pytest.raises(UsageError, match="--model-lr-decay must be in"):
        check_values(debug_config(tmp_path, model_lr_decay=decay), pixels=False)
