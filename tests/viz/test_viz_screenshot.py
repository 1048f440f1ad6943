"""Screenshots of a recording in the real Rerun viewer, headless (CPU Vulkan through Mesa).

Needs `mesa-vulkan-drivers` (scripts/setup.sh installs it); without it the viewer cannot start
and these tests fail with a ViewerError that says so.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from pixel_fans.envs import make_env
from pixel_fans.viz import RerunRecorder, summarize, take_screenshot
from pixel_fans.viz.screenshot import headless_viewer

EVERY = 5


def small_graph(names: tuple[str, ...]) -> dict:
    """A graph.json-shaped dict over a few state dims: s0 ← s1, s0 ← a0, θ^s → s1, s0 → r."""
    states = list(names[:4])
    s_s = np.eye(4)
    s_s[0, 1] = 1
    a_s = np.zeros((4, 2))
    a_s[0, 0] = 1
    theta = np.array([[0.0], [1.0], [0.0], [0.0]])
    s_r = np.array([[1.0, 0, 0, 0]])

    def mask(rows: list[str], cols: list[str], values: np.ndarray) -> dict:
        return {"rows": rows, "cols": cols, "values": values.astype(int).tolist(),
                "probs": (0.1 + 0.8 * values).tolist()}

    return {"masks": {"s->s": mask(states, states, s_s), "a->s": mask(states, ["a0", "a1"], a_s),
                      "theta_s->s": mask(states, ["theta_s0"], theta),
                      "s->r": mask(["r"], states, s_r)},
            "s_min": states[:2], "theta_min": ["theta_s0"]}


@pytest.fixture(scope="module")
def cheetah_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[int, np.ndarray]]:
    """One real Half-Cheetah episode at 32 px in RUN_DIR/recording.rrd; the frames by step."""
    run_dir = tmp_path_factory.mktemp("shot") / "run"
    env, spec = make_env("half_cheetah_wind_aep", pixels=True, image_size=32, frame_stack=1,
                         seed=0)
    recorder = RerunRecorder(save_path=run_dir / "recording.rrd", state_names=spec.state_names,
                             theta_s_names=spec.theta_s_names, latent_theta_s=1)
    rng = np.random.default_rng(0)
    env.reset()
    frames: dict[int, np.ndarray] = {}
    for step in range(1, spec.episode_length + 1):
        obs, reward, _, _, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
        recorder.set_time(step, info["episode"])
        if step % EVERY == 0:
            frames[step] = obs[-1]
            recorder.log_frames(obs[-1], cv2.GaussianBlur(obs[-1], (5, 5), 1.0), obs[-1])
            recorder.log_theta(np.array([step / 50]), np.zeros(0), info["theta"])
            recorder.log_scalars({"loss/rec_obs": 1 / step, "sac/alpha": 0.2,
                                  "train/episode_return": float(reward)})
    recorder.log_graph(small_graph(spec.state_names))
    recorder.close()
    env.close()
    return run_dir, frames


def _content_box(image: np.ndarray) -> np.ndarray:
    """The part of a view screenshot that is not flat background (the letterboxed image)."""
    grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(float)
    rows, cols = np.flatnonzero(grey.std(axis=1) > 1), np.flatnonzero(grey.std(axis=0) > 1)
    return image[rows.min():rows.max() + 1, cols.min():cols.max() + 1]


def test_cli_screenshot_of_the_whole_viewer(cheetah_run: tuple[Path, dict], tmp_path: Path) -> None:
    run_dir, _ = cheetah_run
    out = tmp_path / "whole.png"
    result = subprocess.run([sys.executable, "-m", "pixel_fans.viz", str(run_dir),
                             "--screenshot", str(out)], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    image = cv2.imread(str(out))
    assert image is not None and image.shape[:2] == (900, 1400)
    assert image.std() > 20, "a blank (one-colour) picture"
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 500
    entities = summarize(run_dir / "recording.rrd").entities  # what rerun's reader finds
    assert f"{len(entities)} entities loaded" in result.stdout, (result.stdout, list(entities))


def test_view_screenshot_shows_the_observation_at_the_chosen_step(
    cheetah_run: tuple[Path, dict], tmp_path: Path
) -> None:
    run_dir, frames = cheetah_run
    rrd = run_dir / "recording.rrd"
    step = sorted(frames)[2]  # not the last step, which is the default
    shot = take_screenshot(rrd, tmp_path / "obs.png", view="observation", step=step)
    assert shot.step == step
    assert {"observation", "reconstruction", "prediction", "theta_s", "masks", "graph"} <= set(
        shot.view_names)
    assert set(summarize(rrd).entities) <= set(shot.entities)  # the viewer loaded all of them
    picture = cv2.cvtColor(cv2.imread(str(shot.path)), cv2.COLOR_BGR2RGB)
    box = _content_box(picture)
    assert abs(box.shape[0] / box.shape[1] - 1) < 0.05, box.shape  # the square frame, scaled
    cells = cv2.resize(box, (32, 32), interpolation=cv2.INTER_AREA).astype(float)
    errors = {s: np.abs(cells - frame).mean() for s, frame in frames.items()}
    assert errors[step] < 8.0, errors
    assert min(errors, key=errors.__getitem__) == step, errors  # this step's frame, no other


def test_unknown_view_is_one_line_and_exit_2(cheetah_run: tuple[Path, dict],
                                             tmp_path: Path) -> None:
    run_dir, _ = cheetah_run
    result = subprocess.run([sys.executable, "-m", "pixel_fans.viz", str(run_dir),
                             "--screenshot", str(tmp_path / "x.png"), "--view", "nope"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "no view named 'nope'" in lines[0] and "graph" in lines[0]
    assert not (tmp_path / "x.png").exists()


def test_recorder_streams_to_a_live_viewer(cheetah_run: tuple[Path, dict],
                                           tmp_path: Path) -> None:
    run_dir, _ = cheetah_run
    with headless_viewer(run_dir / "recording.rrd") as client:
        path = tmp_path / "tee.rrd"
        with RerunRecorder(save_path=path, connect=client.url) as recorder:
            assert recorder.viewer_urls == [client.url] and not recorder.warnings
            for step in range(5):
                recorder.set_time(step, 0)
                recorder.log_scalars({"live/x": float(step)})
        deadline = time.monotonic() + 15
        live = []
        while time.monotonic() < deadline and not live:
            live = [r for r in client.get_state().recordings
                    if any(t.name == "step" and t.end == 4 for t in r.timelines)
                    and r.store_id.endswith(summarize(path).recording_id)]
            time.sleep(0.2)
        assert live, "the viewer never received the streamed recording"
        schema = client.get_recording_schema(live[0].store_id, paths_only=True)
        assert "/live/x" in [e.entity_path for e in schema.entities]
    assert summarize(path).entity("live/x").rows == 5  # the file got it too
