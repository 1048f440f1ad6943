"""`--refresh-theta-every`: the replay's θ re-inferred by the current FN-VAE (real debug runs)."""

from pathlib import Path

import numpy as np
import pytest
import torch
from run_helpers import debug_config, metrics

from pixel_fans.run.config import preset_config, with_values
from pixel_fans.run.loop import Trainer
from pixel_fans.seeding import seed_everything
from pixel_fans.train import run

SYMBOLIC = "half_cheetah_wind_aep"


@pytest.mark.parametrize("task, pixels", [(SYMBOLIC, False), ("sawyer_peg", True)])
def test_a_refresh_by_the_model_that_filled_the_replay_changes_nothing(
        tmp_path: Path, task: str, pixels: bool) -> None:
    config = debug_config(tmp_path, task=task, pixels=pixels)
    seed_everything(config.run.seed)
    (tmp_path / "run").mkdir()
    trainer = Trainer(config, tmp_path / "run", torch.device("cpu"))
    try:
        trainer.initialise()
        keys = ("theta_s", "theta_r", "latent_state") if pixels else ("theta_s", "theta_r")
        before = {key: trainer.replay.stored(key).copy() for key in keys}
        trainer.agent.relabel(trainer.replay)
        for key in keys:
            np.testing.assert_allclose(trainer.replay.stored(key), before[key], atol=1e-5)
    finally:
        trainer.close()


def test_refreshing_runs_resume_exactly_and_train_on_other_theta(tmp_path: Path) -> None:
    refreshing = dict(task=SYMBOLIC, pixels=False, refresh_theta_every=50)
    run(debug_config(tmp_path, "straight", **refreshing))
    run(debug_config(tmp_path, "halves", **refreshing), stop_after=50)
    run(with_values(preset_config("debug"), {"resume": str(tmp_path / "halves")}))
    assert metrics(tmp_path / "halves") == metrics(tmp_path / "straight")
    run(debug_config(tmp_path, "stored_once", task=SYMBOLIC, pixels=False))
    assert metrics(tmp_path / "stored_once") != metrics(tmp_path / "straight")
