"""`pixel_fans.bench.theta_use` on debug Half-Cheetah runs: real critics and actors read θ."""

import math
from pathlib import Path

import pytest

from pixel_fans.bench.theta_use import main, theta_use
from pixel_fans.run.loop import restore_trainer
from pixel_fans.run.restore import RunDirError


def test_theta_use_measures_fans_and_oracle_policies_and_refuses_sac(
        cheetah_runs: Path, capsys: pytest.CaptureFixture[str]) -> None:
    runs = cheetah_runs
    capsys.readouterr()  # the training runs' own output

    for method in ("fans", "oracle"):
        result = theta_use(runs / f"cheetah-{method}", samples=256, seed=0)
        trainer, _ = restore_trainer(runs / f"cheetah-{method}", "cpu")
        inputs = trainer.agent.inputs
        trainer.close()
        assert inputs is not None
        assert result.theta_inputs == inputs.input_dim - len(inputs.state_index) > 0
        assert result.q_std > 0 and result.q_shift > 0 and result.action_shift > 0
        assert all(math.isfinite(v) for v in (result.q_std, result.q_shift, result.action_shift))
        assert theta_use(runs / f"cheetah-{method}", samples=256, seed=0) == result
        assert theta_use(runs / f"cheetah-{method}", samples=256, seed=1) != result

    assert main([str(runs), "--samples", "64"]) == 0  # the folder's SAC run is skipped
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:2] == ["run", "method"]
    assert [line.split()[:2] for line in lines[1:]] == [["cheetah-fans", "fans"],
                                                        ["cheetah-oracle", "oracle"]]

    with pytest.raises(RunDirError, match="sac run, whose policy has no θ input"):
        theta_use(runs / "cheetah-sac", samples=64, seed=0)
    assert main([str(runs / "cheetah-sac")]) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("pixel_fans.bench.theta_use: error:") and "\n" not in error
    with pytest.raises(SystemExit):
        main([str(runs), "--samples", "1"])
    assert "--samples must be >= 2" in capsys.readouterr().err
