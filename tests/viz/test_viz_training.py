"""Real debug training runs (Sawyer-Peg from pixels) and what they leave for people to look at:
the .rrd that rerun's own reader loads, with every entity of issue 5 at the rows the config
implies; no recording with --no-rerun; --rerun-spawn without a display; --replay; --save-video."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from rerun.chunk import RrdReader

from pixel_fans.envs import make_env
from pixel_fans.envs.registry import get_task
from pixel_fans.envs.spec import EnvSpec
from pixel_fans.model import FNVAE
from pixel_fans.run.config import TrainConfig, preset_config, with_values
from pixel_fans.train import run
from pixel_fans.viz import summarize
from pixel_fans.viz.__main__ import main as viz_main
from pixel_fans.viz.replay import replay
from pixel_fans.viz.summary import RecordingSummary

TASK = "sawyer_peg"
FRAMES = [f"frames/main/{kind}" for kind in ("observation", "reconstruction", "prediction")]
POSITIONS = ["positions/goal", "positions/end_effector", "positions/path"]


def debug_config(run_dir: Path, **overrides: Any) -> TrainConfig:
    return with_values(preset_config("debug"), {"task": TASK, "pixels": True,
                                                "run_dir": str(run_dir), **overrides})


def short_config(run_dir: Path, **overrides: Any) -> TrainConfig:
    """One init episode, then policy steps up to the first logged view (mid-episode) and the
    final evaluation: for the runs that only check the sinks."""
    every = preset_config("debug").run.rerun_every
    return debug_config(run_dir, init_episodes=1, total_steps=every, eval_every=0, **overrides)


@dataclass(frozen=True)
class Rows:
    """Expected temporal rows of one entity and its range on the step and episode timelines."""

    count: int
    steps: tuple[int, int]
    episodes: tuple[int, int]

    @classmethod
    def at(cls, points: list[tuple[int, int]]) -> Rows:
        """From `(step, episode)` points (none: no rows)."""
        if not points:
            return cls(0, (0, 0), (0, 0))
        steps, episodes = [p[0] for p in points], [p[1] for p in points]
        return cls(len(points), (min(steps), max(steps)), (min(episodes), max(episodes)))


def expected_rows(config: TrainConfig, length: int) -> dict[str, Rows]:
    """What the training loop's schedule (run/loop.py) logs, derived from the config alone.

    Policy step p (1-based) is global step init + p, in episode init_episodes + (p-1)//length
    while it runs and init_episodes + p//length once it ended. Views every rerun_every steps;
    losses, SAC and steps/s every log_every steps; episode scalars at each episode end; θ with
    the views and at each episode's last step;
    evaluations at the first episode end at or past each eval_every (all of total_steps when 0),
    and at the end unless the last episode end just had one.
    """
    first, total = config.run.init_episodes, config.run.total_steps
    init = first * length

    def running(p: int) -> tuple[int, int]:
        return init + p, first + (p - 1) // length

    def ended(p: int) -> tuple[int, int]:
        return init + p, first + p // length

    logs = range(config.run.log_every, total + 1, config.run.log_every)
    ends = range(length, total + 1, length)
    period = config.run.eval_every or total
    evaluations, next_eval = [], period
    for end in ends:
        if end >= next_eval:
            evaluations.append(end)
            while next_eval <= end:
                next_eval += period
    if not evaluations or evaluations[-1] != total:
        evaluations.append(total)  # the final evaluation, unless the last episode end had one
    eval_points = [ended(p) for p in evaluations]
    updates = config.run.init_updates // max(config.run.init_updates // 5, 1)
    views = [running(p) for p in range(config.run.rerun_every, total + 1, config.run.rerun_every)]
    return {
        "views": Rows.at(views),
        "theta": Rows.at(views + [running(p) for p in ends]),
        "logs": Rows.at([running(p) for p in logs]),
        "episodes": Rows.at([ended(p) for p in ends]),
        "eval": Rows.at(eval_points),
        "graph": Rows.at([(init, first)]),
        "init": Rows.at([(init, first)] * updates),
    }


def check_entity(summary: RecordingSummary, path: str, want: Rows) -> None:
    found = summary.entity(path)
    assert found.rows == want.count, (path, found.rows, want)
    assert found.ranges["step"] == want.steps, (path, found.ranges, want)
    assert found.ranges["episode"] == want.episodes, (path, found.ranges, want)
    assert found.timeline_rows["step"] == found.timeline_rows["episode"] == want.count, path


def image_sizes(path: Path, entity: str) -> set[tuple[int, int]]:
    """(width, height) of every image row of `entity`, read with rerun's RrdReader."""
    sizes = set()
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == f"/{entity}" and not chunk.is_static:
            for fmt in chunk.to_record_batch().column("Image:format").to_pylist():
                sizes.add((fmt[0]["width"], fmt[0]["height"]))
    return sizes


@dataclass(frozen=True)
class Trained:
    """The shared debug run: its config, folder, the task's spec and the model's sizes."""

    config: TrainConfig
    run_dir: Path
    spec: EnvSpec
    theta_s_dim: int
    theta_r_dim: int

    def theta_entities(self) -> list[str]:
        """Every inferred and true θ series the recorder writes for this run."""
        names = [f"theta/s/inferred_{i}" for i in range(self.theta_s_dim)]
        names += [f"theta/r/inferred_{i}" for i in range(self.theta_r_dim)]
        names += [f"theta/s/true_{name}" for name in self.spec.theta_s_names]
        return names + [f"theta/r/true_{name}" for name in self.spec.theta_r_names]


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Trained:
    """One debug run with a recording and evaluation videos, shared by the tests below."""
    run_dir = tmp_path_factory.mktemp("viz_training") / "run"
    config = debug_config(run_dir, save_video=True)
    run(config)
    env, spec = make_env(TASK, pixels=True, image_size=config.env.image_size,
                         frame_stack=config.env.frame_stack)
    env.close()
    dims = FNVAE(spec, config.model).dims
    return Trained(config, run_dir, spec, dims.theta_s_dim, dims.theta_r_dim)


def test_training_recording_holds_every_entity_at_the_configured_rows(trained: Trained) -> None:
    config, run_dir, spec = trained.config, trained.run_dir, trained.spec
    rrd = run_dir / "recording.rrd"
    summary = summarize(rrd)  # rerun.chunk.RrdReader underneath
    assert summary.blueprints == 1
    want = expected_rows(config, spec.episode_length)
    assert {f"theta/r/true_{n}" for n in ("goal_y", "goal_z")} <= set(
        trained.theta_entities())
    for entity in FRAMES + POSITIONS:
        check_entity(summary, entity, want["views"])
    for entity in trained.theta_entities():
        check_entity(summary, entity, want["theta"])
    for entity in FRAMES:
        assert image_sizes(rrd, entity) == {(config.env.image_size, config.env.image_size)}, entity
    logged = {key for line in (run_dir / "metrics.jsonl").read_text().splitlines()
              for key in json.loads(line)}
    losses = sorted(key for key in logged if key.startswith("loss/"))
    assert {"loss/rec_obs", "loss/pred_obs", "loss/kl_s", "loss/total"} <= set(losses)
    recorded = {path.lstrip("/") for path in summary.entities}
    assert {key for key in recorded if key.startswith("loss/")} == set(losses)
    for entity in [*losses, "sac/alpha", "sac/entropy", "perf/steps_per_s"]:
        check_entity(summary, entity, want["logs"])
    for entity in ("train/episode_return", "train/success", "train/peg_to_goal_final",
                   "train/peg_to_goal_min"):
        check_entity(summary, entity, want["episodes"])
    for entity in ("eval/return", "eval/peg_to_goal_final", "eval/peg_to_goal_min"):
        check_entity(summary, entity, want["eval"])
    assert {"train/peg_to_goal_min", "eval/peg_to_goal_min"} <= logged
    graph = json.loads((run_dir / "graph.json").read_text())
    masks = [f"masks/{key.replace('->', '_to_')}" for key in graph["masks"]]
    for entity in ["graph", "masks/heatmaps", *masks]:
        check_entity(summary, entity, want["graph"])
    check_entity(summary, "init/loss/rec_obs", want["init"])
    assert summary.entity("graph").archetypes == {"GraphNodes", "GraphEdges"}


def test_evaluation_video_reads_back(trained: Trained) -> None:
    config, run_dir, spec = trained.config, trained.run_dir, trained.spec
    videos = sorted((run_dir / "videos").glob("eval_step_*.mp4"))
    assert videos, list(run_dir.iterdir())
    capture = cv2.VideoCapture(str(videos[-1]))
    assert capture.isOpened()
    frames = []
    while (read := capture.read())[0]:
        frames.append(read[1])
    capture.release()
    assert len(frames) == spec.episode_length  # the first evaluation episode, every step
    assert frames[0].shape == (config.env.image_size, config.env.image_size, 3)
    assert np.stack(frames).std() > 10, "blank frames"


def inferred_theta(path: Path) -> list[float]:
    """The replay's θ^r[0] per step, read with rerun's RrdReader."""
    values: list[float] = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == "/theta/r/inferred_0" and not chunk.is_static:
            values += [row[0] for row in chunk.to_record_batch().column("Scalars:scalars")
                       .to_pylist()]
    return values


def test_replay_records_frames_reconstructions_predictions_and_theta(
    trained: Trained, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run_dir, spec = trained.run_dir, trained.spec
    before = (run_dir / "recording.rrd").stat().st_mtime_ns
    out = tmp_path / "replay.rrd"
    assert viz_main(["--replay", str(run_dir), "--episodes", "2", "--out", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    summary = summarize(out)
    steps = 2 * spec.episode_length
    every_step = Rows(steps, (0, steps - 1), (0, 1))
    for entity in FRAMES + trained.theta_entities() + POSITIONS:
        check_entity(summary, entity, every_step)
    check_entity(summary, "eval/return", Rows(2, (spec.episode_length, steps), (0, 1)))
    assert summary.entity("graph").rows == 1 and summary.blueprints == 1
    assert (run_dir / "recording.rrd").stat().st_mtime_ns == before  # training's file untouched
    # a second replay keeps the first file and repeats it exactly (fresh env, fresh carry)
    again = replay(run_dir, episodes=1, out=out)
    assert again.path == tmp_path / "replay.1.rrd"
    assert summarize(out).entity(FRAMES[0]).rows == steps
    assert inferred_theta(again.path) == inferred_theta(out)[:spec.episode_length]
    assert viz_main(["--replay", str(tmp_path)]) == 2  # no run there: one line, exit 2
    assert "no config.json" in capsys.readouterr().err
    other = tmp_path / "other"  # the checkpoints with a config whose model has other sizes
    shutil.copytree(run_dir / "checkpoints", other / "checkpoints")
    bigger = with_values(trained.config, {"latent_dim": trained.config.model.latent_dim + 1})
    (other / "config.json").write_text(bigger.to_json())
    assert viz_main(["--replay", str(other)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds no checkpoint of the run its config.json describes" in err[0]
    assert "trained with another config" in err[0], err


def test_no_rerun_writes_no_recording(tmp_path: Path) -> None:
    run(short_config(tmp_path / "run", no_rerun=True))
    written = {path.name for path in (tmp_path / "run").rglob("*")}
    assert {"metrics.jsonl", "config.json"} <= written
    assert not [name for name in written if name.endswith(".rrd")], written


def test_rerun_spawn_without_display_warns_once_and_finishes(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    config = short_config(run_dir, rerun_spawn=True)
    env = {key: value for key, value in os.environ.items()
           if key not in ("DISPLAY", "WAYLAND_DISPLAY")}
    command = [sys.executable, "-m", "pixel_fans.train", "--preset", "debug", "--task", TASK,
               "--pixels", "--rerun-spawn", "--run-dir", str(run_dir),
               "--init-episodes", str(config.run.init_episodes),
               "--total-steps", str(config.run.total_steps), "--eval-every", "0"]
    result = subprocess.run(command, env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stderr.count("RuntimeWarning: rerun: --rerun-spawn needs a display") == 1, \
        result.stderr
    assert "pixel_fans: done" in result.stdout
    assert TrainConfig.from_json((run_dir / "config.json").read_text()) == config
    summary = summarize(run_dir / "recording.rrd")
    want = expected_rows(config, get_task(TASK).episode_length)
    check_entity(summary, "frames/main/observation", want["views"])
    check_entity(summary, "eval/return", want["eval"])


def test_screenshot_of_a_training_runs_recording(trained: Trained, tmp_path: Path) -> None:
    """The real viewer, headless, draws the debug run's recording with all its entities."""
    out = tmp_path / "frames.png"
    result = subprocess.run([sys.executable, "-m", "pixel_fans.viz", str(trained.run_dir),
                             "--screenshot", str(out), "--view", "frames"],
                            capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stderr
    image = cv2.imread(str(out))
    assert image is not None and image.std() > 20, "a blank (one-colour) picture"
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 200
    entities = summarize(trained.run_dir / "recording.rrd").entities
    assert f"{len(entities)} entities loaded" in result.stdout, (result.stdout, list(entities))
