"""The parts of a sweep and a report that need no training: planning and its one-line errors,
the adaptation latency on traces of known lag, the Wilcoxon test and the normalised score."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from run_helpers import debug_run

from pixel_fans.report.__main__ import main as report_main
from pixel_fans.report.latency import factor_latency, trace_latencies
from pixel_fans.report.stats import TaskRow, probability_of_improvement, wilcoxon_greater
from pixel_fans.run.results import read_result_files, write_result_files
from pixel_fans.sweep.__main__ import main as sweep_main
from pixel_fans.sweep.__main__ import parse_sweep
from pixel_fans.sweep.plan import PlannedRun, SweepError, is_done, plan


def trace_text(episode: np.ndarray, truth: np.ndarray, fit: np.ndarray) -> str:
    lines = ["episode,global_step,true/f,fit/f"]
    lines += [f"{e},{t},{a},{b}" for t, (e, a, b) in enumerate(zip(episode, truth, fit,
                                                                   strict=True))]
    return "\n".join(lines) + "\n"


def test_across_episode_latency_counts_steps_and_episodes() -> None:
    episode = np.repeat(np.arange(4), 10)
    truth = np.repeat([0.0, 0.0, 1.0, 1.0], 10)
    fit = truth.copy()
    fit[20:25] = 0.0  # the new value is reached 5 steps into episode 2
    (latency,) = trace_latencies(trace_text(episode, truth, fit))
    assert latency.kind == "across_episode" and latency.changes == 1 and latency.reached == 1
    assert latency.steps == 5
    assert latency.episodes == 1  # episode 2's mean fit is 0.5 off; episode 3's is exact


def test_within_episode_and_continuous_latency() -> None:
    episode = np.zeros(60, int)
    truth = np.repeat([0.0, 1.0, 0.0, 1.0, 0.0, 1.0], 10)
    fit = np.concatenate([truth[:2], truth[:-2]])  # two steps behind
    latency = factor_latency("f", episode, truth, fit)
    assert latency.kind == "within_episode" and latency.changes == 5
    assert latency.steps == 2 and latency.episodes is None

    steps = np.arange(400)
    truth = np.sin(0.05 * steps)
    fit = 3.0 * np.sin(0.05 * (steps - 4)) + 1.0  # any affine map; four steps behind
    latency = factor_latency("f", np.zeros(400, int), truth, fit)
    assert latency.kind == "continuous" and latency.steps == 4


def test_a_change_never_reached_is_counted_as_such() -> None:
    episode = np.repeat(np.arange(2), 10)
    truth = np.repeat([0.0, 1.0], 10)
    latency = factor_latency("f", episode, truth, np.zeros(20))
    assert latency.reached == 0 and math.isnan(latency.steps) and math.isnan(latency.episodes)


def test_the_probability_of_improvement_ignores_numpys_global_generator() -> None:
    rows = []
    for task, shift in (("half_cheetah_wind_aep", 1.0), ("half_cheetah_speed_aep", -2.0)):
        row = TaskRow(task, False)
        row.returns["sac"] = {seed: -30.0 + 3.0 * math.sin(seed) for seed in range(5)}
        row.returns["fans"] = {seed: -30.0 + shift + 3.0 * math.cos(seed) for seed in range(5)}
        rows.append(row)
    estimates = []
    for draws in (0, 7):  # rliable 1.2 draws from the global generator: leave it elsewhere
        np.random.seed(123)
        np.random.random(draws)
        before = np.random.get_state()[1].copy()
        estimates.append(probability_of_improvement(rows, "fans", "sac"))
        np.testing.assert_array_equal(np.random.get_state()[1], before)  # and restored
    assert estimates[0] == estimates[1]
    assert estimates[0] is not None and estimates[0].low < estimates[0].value < estimates[0].high


def test_wilcoxon_and_the_normalised_score() -> None:
    row = TaskRow("half_cheetah_wind_aep", False)
    row.returns["sac"] = {seed: -100.0 - seed for seed in range(5)}
    row.returns["fans"] = {seed: -50.0 + seed for seed in range(5)}
    row.returns["oracle"] = {seed: -20.0 for seed in range(5)}
    assert wilcoxon_greater(row, "fans", "sac") == pytest.approx(1 / 32)  # 5 of 5 better
    assert wilcoxon_greater(row, "fans", "oracle") > 0.9
    assert row.normalised("fans") == pytest.approx((-48 + 102) / (-20 + 102))
    row.returns["sac"] = {0: -100.0}
    assert math.isnan(wilcoxon_greater(row, "fans", "sac"))  # one pair decides nothing
    assert math.isnan(row.normalised("fans"))  # one SAC seed: no standard error, no scale
    row.returns["oracle"] = {seed: -101.0 - seed for seed in range(5)}
    row.returns["sac"] = {seed: -100.0 - seed for seed in range(5)}  # no better than SAC
    assert math.isnan(row.normalised("fans"))
    row.returns["sac"] = {seed: -100.0 - 5 * seed for seed in range(5)}  # mean −110, s.e. 3.5
    row.returns["oracle"] = {seed: -107.0 for seed in range(5)}  # ahead by 3: within noise
    assert math.isnan(row.normalised("fans"))  # the score has no scale
    row.returns["oracle"] = {seed: -106.0 for seed in range(5)}  # ahead by 4: past one s.e.
    assert row.normalised("fans") == pytest.approx((-48 + 110) / (-106 + 110))


def test_a_grid_point_is_a_run_named_by_its_values(tmp_path: Path) -> None:
    sweep = parse_sweep(["--tasks", "half_cheetah_wind_aep", "--methods", "fans", "--seeds", "2",
                         "--preset", "debug", "--out", str(tmp_path / "out"),
                         "--grid", "model.k-kl=0.05,0.5", "--", "--symbolic"])
    runs = plan(sweep)
    assert [run.name for run in runs] == [
        "half_cheetah_wind_aep-fans-s0-model.k_kl=0.05",
        "half_cheetah_wind_aep-fans-s1-model.k_kl=0.05",
        "half_cheetah_wind_aep-fans-s0-model.k_kl=0.5",
        "half_cheetah_wind_aep-fans-s1-model.k_kl=0.5"]
    assert [run.config.model.k_kl for run in runs] == [0.05, 0.05, 0.5, 0.5]
    assert runs[1].config.run.seed == 1 and runs[0].config.env.pixels is False
    assert runs[0].run_dir == Path("runs/sweeps/out") / runs[0].name

    switched = plan(parse_sweep(["--tasks", "synthetic_fnmdp", "--methods", "fans", "--seeds", "1",
                                 "--preset", "debug", "--out", str(tmp_path / "out"),
                                 "--grid", "model.learn-masks=true,false"]))
    assert [run.config.model.learn_masks for run in switched] == [True, False]
    assert "--model.no-learn-masks" in switched[1].argv


@pytest.mark.parametrize(("argv", "message"), [
    (["--tasks", "half_cheetah_wnd_aep"], "unknown task 'half_cheetah_wnd_aep'; did you mean"),
    (["--tasks", "synthetic_fnmdp", "--methods", "fans,ppo"], "--methods fans,ppo: use some"),
    (["--tasks", "synthetic_fnmdp", "--grid", "model.k-kll=1"], "--grid model.k-kll: not a"),
    (["--tasks", "synthetic_fnmdp", "--grid", "model.k-kl"], "give KEY=V1,V2"),
    (["--tasks", "synthetic_fnmdp", "--grid", "no-masks=1"], "--grid no-masks: not a train"),
    (["--tasks", "synthetic_fnmdp", "--grid", "model.learn-masks=no"], "takes true or false"),
    (["--tasks", "synthetic_fnmdp", "--", "--total-steps", "many"], "invalid int value"),
    (["--tasks", "synthetic_fnmdp", "--gpus-per-run", "-1"], "--gpus-per-run >= 0"),
])
def test_bad_sweep_input_is_one_line_and_exit_2(argv: list[str], message: str, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    try:
        code = sweep_main(["--out", str(tmp_path / "out"), *argv])
    except SystemExit as exit_:  # argparse's own errors
        code = int(exit_.code or 0)
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_a_report_of_no_runs_says_so(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "empty").mkdir()
    assert report_main([str(tmp_path / "empty"), "--out", str(tmp_path / "report")]) == 2
    assert "no finished runs in" in capsys.readouterr().err
    assert not (tmp_path / "report").exists()


def test_a_result_is_done_only_for_its_own_config(tmp_path: Path) -> None:
    run_dir = debug_run(tmp_path, "sac")
    out = tmp_path / "out"
    write_result_files(out / "half_cheetah_wind_aep-sac-s0", read_result_files(run_dir))

    def planned(*extra: str) -> PlannedRun:
        (run,) = plan(parse_sweep(["--tasks", "half_cheetah_wind_aep", "--methods", "sac",
                                   "--seeds", "1", "--preset", "debug", "--out", str(out),
                                   "--", "--symbolic", *extra]))
        return run

    assert is_done(planned())
    assert not is_done(planned("--total-steps", "240"))  # fewer steps: the run trains on
    with pytest.raises(SweepError, match="holds a run of 120 steps, more than the 60"):
        is_done(planned("--total-steps", "60"))
    with pytest.raises(SweepError, match=r"another config \(it differs in sac.tau\)"):
        is_done(planned("--sac.tau", "0.01"))
    # a result saved before a config field existed ran that field's default: still done
    saved = out / "half_cheetah_wind_aep-sac-s0" / "config.json"
    older = json.loads(saved.read_text())
    del older["model"]["mate_radius"]
    saved.write_text(json.dumps(older))
    assert is_done(planned())
    with pytest.raises(SweepError, match=r"differs in model\.mate_radius"):
        is_done(planned("--model.mate-radius", "4"))
    # ... but one the structure recipe changed ran the value of before it (PAPER_VALUES)
    del older["model"]["segment_mates"]
    saved.write_text(json.dumps(older))
    assert is_done(planned("--model.segment-mates", "0"))
    with pytest.raises(SweepError, match=r"differs in model\.segment_mates"):
        is_done(planned())
