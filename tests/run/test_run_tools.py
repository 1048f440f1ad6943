"""The tools around a finished run, on real debug runs: `python -m pixel_fans.evaluate`,
`python -m pixel_fans.plot`, the TensorBoard sink and RUN_DIR/provenance.jsonl."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from run_helpers import debug_config
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from pixel_fans.evaluate import main as evaluate_main
from pixel_fans.evaluate import merged_options
from pixel_fans.plot import main as plot_main
from pixel_fans.run.provenance import read_provenance
from pixel_fans.train import main as train_main
from pixel_fans.train import run
from pixel_fans.viz import summarize

TASK = "half_cheetah_wind_aep"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two debug runs of the symbolic wind task: FANS-RL (by the command line, recorded in Rerun
    and TensorBoard both) and SAC (by `run()`, no recording)."""
    root = tmp_path_factory.mktemp("runs")
    assert train_main(["--preset", "debug", "--task", TASK, "--symbolic", "--tensorboard",
                       "--run-dir", str(root / "fans")]) == 0
    run(debug_config(root, "sac", task=TASK, pixels=False, method="sac"))
    return root


def test_provenance_records_the_command_commit_and_versions(runs: Path) -> None:
    (record,) = read_provenance(runs / "fans")
    assert record["command"][:3] == ["python", "-m", "pixel_fans.train"]
    assert "--tensorboard" in record["command"] and record["resumed"] is False
    assert {"torch", "numpy", "gymnasium", "mujoco", "pixel_fans"} <= set(record["packages"])
    git = record["git"]
    assert git is None or (len(git["commit"]) == 40 and isinstance(git["dirty"], bool))
    (from_python,) = read_provenance(runs / "sac")
    assert from_python["command"] is None


def test_evaluate_prints_returns_success_and_theta_correlations(
        runs: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert evaluate_main([str(runs / "fans"), "--episodes", "2"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert first["method"] == "fans" and first["episodes"] == 2
    assert len(first["returns"]) == 2
    assert first["return_mean"] == pytest.approx(sum(first["returns"]) / 2)
    assert first["successes"] is None and first["success_rate"] is None  # no success on cheetah
    assert set(first["theta_corr"]) == {"wind"}
    assert evaluate_main([str(runs / "fans"), "--episodes", "2"]) == 0
    assert json.loads(capsys.readouterr().out)["returns"] == first["returns"]  # repeatable


def test_evaluate_lays_task_options_over_the_runs_own(
        runs: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert evaluate_main([str(runs / "sac"), "--episodes", "1",
                          "--task-options", "wind_scale=3"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["task_options"] == "wind_scale=3" and result["theta_corr"] == {}
    assert merged_options("wind_scale=2,degree=0.1", "wind_scale=3") == "wind_scale=3,degree=0.1"


@pytest.mark.parametrize("argv", [["missing"], ["fans", "--episodes", "0"],
                                  ["fans", "--task-options", "no_such_option=1"]])
def test_evaluate_refuses_bad_input_in_one_line(
        runs: Path, capsys: pytest.CaptureFixture[str], argv: list[str]) -> None:
    assert evaluate_main([str(runs / argv[0]), *argv[1:]]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pixel_fans.evaluate: error: ")


def test_plot_draws_curves_by_method(runs: Path, tmp_path: Path) -> None:
    out = tmp_path / "curves.png"
    command = [sys.executable, "-m", "pixel_fans.plot", str(runs), "--metric",
               "train/episode_return", "--out", str(out)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "(fans 1, sac 1)" in done.stdout
    assert out.read_bytes().startswith(PNG_SIGNATURE)


@pytest.mark.parametrize(("argv", "message"), [
    (["--metric", "eval/no_such_metric"], "no run logged 'eval/no_such_metric'"),
    (["--out", "curves.svg"], "the figure is written as PNG"),
])
def test_plot_refuses_bad_input_in_one_line(runs: Path, capsys: pytest.CaptureFixture[str],
                                            argv: list[str], message: str) -> None:
    assert plot_main([str(runs), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_plot_refuses_a_folder_without_runs(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    assert plot_main([str(tmp_path)]) == 2
    assert "no run folders" in capsys.readouterr().err


def test_the_tensorboard_sink_holds_the_metric_rows(runs: Path) -> None:
    events = EventAccumulator(str(runs / "fans" / "tensorboard"))
    events.Reload()
    scalars = set(events.Tags()["scalars"])
    assert {"eval/return", "train/episode_return", "loss/rec_dyn", "sac/critic_loss"} <= scalars
    rows = [json.loads(line) for line in (runs / "fans" / "metrics.jsonl").read_text()
            .splitlines()]
    logged = [row["eval/return"] for row in rows if "eval/return" in row]
    assert [event.value for event in events.Scalars("eval/return")] == pytest.approx(logged)
    assert not (runs / "sac" / "tensorboard").exists()
    assert "/eval/return" in summarize(runs / "fans" / "recording.rrd").entities  # both sinks
